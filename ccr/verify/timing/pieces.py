"""Step 2 of the timing analysis: each robot's trajectory cut into pieces, with their boxes.

A new piece starts when the robot has travelled half the smaller side of its footprint, turned
:data:`PIECE_ROTATION` degrees, or driven :data:`PIECE_TIME` seconds; a piece is whole cells of
the chain (:mod:`.network`).  Standing at a barrier and resting after the last segment are
pieces of their own.  Each piece's swept footprint is over-approximated by an oriented box
(aligned with its middle heading, containing every sampled footprint plus half the largest
corner motion between samples), inflated by ``clearance / 2``.  The *leaves* of a piece are its
cells (a barrier stand and the rest are one leaf each), each with its own box.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from ccr.schedule import RobotPlan
from ccr.verify.footprint import FloatArray, footprint_corners
from ccr.verify.stn import PosSpan, Span, TimingNetwork
from ccr.verify.timing.network import RobotChain

__all__ = [
    "PIECE_ROTATION",
    "PIECE_TIME",
    "Leaves",
    "Piece",
    "PieceKind",
    "RobotPieces",
    "Side",
    "robot_pieces",
]

IntArray = npt.NDArray[np.int64]

#: Longest piece (s) and largest turn within one piece (degrees).
PIECE_TIME = 1.0
PIECE_ROTATION = 20.0

PieceKind = Literal["move", "wait", "barrier", "rest"]


@dataclass(frozen=True, slots=True)
class Piece:
    """A stretch of one robot's show: chain boundaries ``span``, geometry samples ``samples``.

    ``segment`` is the plan segment it belongs to (for ``barrier`` and ``rest``: the segment
    before it, ``-1`` if none).
    """

    robot: str
    index: int
    span: Span
    samples: tuple[int, int]
    kind: PieceKind
    segment: int


@dataclass(frozen=True)
class Leaves:
    """The finest units of a robot's chain, in chain order: every cell of a move or a wait, and
    each barrier stand and the final rest (whole).  ``piece_lo[i]:piece_hi[i]`` are piece
    ``i``'s leaves.  Boxes are per leaf, so a piece pair meets in space at the leaf level when some
    pair of their leaves' boxes does: the union of the leaf boxes covers the piece's swept area
    more tightly than the piece's own box."""

    span0: IntArray
    span1: IntArray  # -1: for ever (the rest)
    t0: FloatArray
    t1: FloatArray
    move: npt.NDArray[np.bool_]
    boxes: FloatArray
    lo: FloatArray  # axis-aligned bounds of the boxes
    hi: FloatArray
    piece_lo: IntArray
    piece_hi: IntArray


@dataclass(frozen=True)
class _Samples:
    """Geometry samples along a robot's nominal chain."""

    t: FloatArray
    #: The sample index of each chain boundary.
    at_boundary: IntArray
    #: Footprint corners (n, 4, 2), inflated by half the clearance.
    corners: FloatArray
    heading: FloatArray
    xy: FloatArray


@dataclass(frozen=True)
class RobotPieces:
    """One robot's chain cut into pieces and leaves, with their boxes."""

    chain: RobotChain
    pieces: tuple[Piece, ...]
    #: One oriented box (4, 2) per piece.
    boxes: FloatArray
    leaves: Leaves

    @property
    def name(self) -> str:
        """The robot's name."""
        return self.chain.name

    @property
    def plan(self) -> RobotPlan:
        """The robot's part of the plan."""
        return self.chain.plan


def _runs(chain: RobotChain) -> tuple[npt.NDArray[np.bool_], IntArray]:
    """Per step: is it a cell of a move, and the boundary where its run of equal tags ends
    (from the chain's runs, not step by step: a crowded 32 x 200 show has 330,000 steps)."""
    runs = np.array(chain.run_lengths, dtype=np.int64)
    ends = np.cumsum(runs)
    run_move = np.array([chain.tags[k][0] == "move" for k in (ends - runs).tolist()], dtype=np.bool_)
    return np.repeat(run_move, runs), np.repeat(ends, runs)


def _sample(chain: RobotChain, net: TimingNetwork, dt: float, clearance: float) -> _Samples:
    """Geometry samples along the nominal chain: every ``dt`` inside each timed step.

    A move step of ``n`` samples gets ``np.linspace(t0, t1, n + 1)[1:]``, written out for all
    steps at once with linspace's own arithmetic (``k * ((t1 - t0) / n) + t0``, the last one
    ``t1`` itself), so the times are the same to the last bit; any other timed step its end.
    """
    tb = np.asarray(net.nominal.boundary[chain.name], dtype=np.float64)
    t0, t1 = tb[:-1], tb[1:]
    move = _runs(chain)[0]
    timed = t1 > t0
    span = t1 - t0
    cells = np.where(move & timed, np.maximum(1, np.ceil(span / dt - 1e-9)), np.where(timed, 1, 0)).astype(np.int64)
    bnd = np.zeros(len(chain.steps) + 1, dtype=np.int64)
    bnd[1:] = np.cumsum(cells)
    total = int(bnd[-1])
    owner = np.repeat(np.arange(len(cells)), cells)
    k = (np.arange(total) - np.repeat(bnd[:-1], cells) + 1).astype(np.float64)
    step = np.where(move & timed, span / np.maximum(cells, 1), 0.0)
    inner = k * step[owner] + t0[owner]
    # A step's last sample is its end exactly (linspace's endpoint; the only one of a wait).
    last = np.zeros(total, dtype=np.bool_)
    last[bnd[1:][cells > 0] - 1] = True
    inner = np.where(last, t1[owner], inner)
    sample_t = np.concatenate([tb[:1], inner])
    st = chain.plan.state_at(sample_t)
    corners = footprint_corners(chain.plan.decl.type, st.x, st.y, st.heading, clearance / 2.0)
    return _Samples(sample_t, bnd, corners, np.asarray(st.heading, dtype=np.float64), np.stack([st.x, st.y], -1))


def _first_reaching(
    starts: IntArray, cap: IntArray, limits: Sequence[tuple[FloatArray, float]]
) -> IntArray:
    """For each ``s = starts[i]``, the first ``k`` in ``s + 1 .. cap[i]`` with
    ``cum[k] - cum[s] >= limit`` for some ``(cum, limit)`` of ``limits`` (``cap[i]`` if none);
    every ``cum`` is non-decreasing.

    A binary search for all starts at once, on the subtraction itself (not on
    ``cum[k] >= cum[s] + limit``, which can round the other way): rounding is monotone, so
    ``cum[k] - cum[s]`` does not decrease in ``k`` and the test holds from one index on.
    """
    bases = [(cum, cum[starts], limit) for cum, limit in limits]
    lo = starts.copy()  # no answer at or before ``lo``
    hi: IntArray = cap.copy()  # the answer is at or before ``hi``
    while True:
        open_ = np.flatnonzero(hi - lo > 1)
        if open_.size == 0:
            return hi
        mid = (lo[open_] + hi[open_]) // 2
        ok = np.zeros(open_.size, dtype=np.bool_)
        for cum, base, limit in bases:
            ok |= cum[mid] - base[open_] >= limit
        hi[open_[ok]] = mid[ok]
        lo[open_[~ok]] = mid[~ok]


def _cut(chain: RobotChain, smp: _Samples, net: TimingNetwork) -> list[Piece]:
    """Pieces of whole cells by distance, rotation and time; barrier stands; the final rest.

    A move's cells are cut greedily: a piece starting at boundary ``s`` ends at the first later
    boundary where the distance or the rotation travelled since ``s``, or the planned time since
    ``s``, reaches its limit, or where the move ends.  The end of a piece starting at any
    boundary is found for all boundaries at once (:func:`_first_reaching`); only the walk from
    piece to piece is a loop.  ``tests/verify/test_timing_pieces.py`` pins it to the
    step-by-step cut.
    """
    rtype = chain.plan.decl.type
    max_dist = 0.5 * min(rtype.footprint.length, rtype.footprint.width)
    tb = np.asarray(net.nominal.boundary[chain.name], dtype=np.float64)
    step_len = np.zeros(len(smp.t))
    step_len[1:] = np.linalg.norm(np.diff(smp.xy, axis=0), axis=1)
    step_rot = np.zeros(len(smp.t))
    step_rot[1:] = np.abs(np.diff(smp.heading))
    bnd = smp.at_boundary
    # The distance and rotation travelled up to each chain boundary.
    cum_len = np.cumsum(step_len)[bnd]
    cum_rot = np.cumsum(step_rot)[bnd]
    n = len(chain.steps)
    tags = chain.tags
    move, run_end = _runs(chain)
    starts = np.flatnonzero(move)
    end = np.arange(1, n + 1, dtype=np.int64)
    if starts.size:
        limits = [(cum_len, max_dist), (cum_rot, PIECE_ROTATION), (tb, PIECE_TIME - 1e-9)]
        end[starts] = _first_reaching(starts, run_end[starts], limits)
    at = bnd.tolist()
    end_of = end.tolist()
    seg_of = chain.seg_of_step
    name = chain.name
    pieces: list[Piece] = []
    k = 0
    while k < n:
        kind, which = tags[k]
        e = end_of[k]
        if kind == "barrier":
            pieces.append(Piece(name, len(pieces), (k, e), (at[k], at[e]), "barrier", seg_of[k]))
        else:
            pieces.append(Piece(name, len(pieces), (k, e), (at[k], at[e]), kind, which))
        k = e
    pieces.append(Piece(name, len(pieces), (n, None), (at[n], at[n]), "rest", len(chain.plan.segments) - 1))
    return pieces


def _boxes(smp: _Samples, ranges: Sequence[tuple[int, int]]) -> FloatArray:
    """Oriented boxes (k, 4, 2) containing the swept footprint over sample ranges (inclusive)."""
    if not ranges:
        return np.empty((0, 4, 2))
    arr = np.asarray(ranges, dtype=np.int64).reshape(-1, 2)
    return _boxes_of(smp.corners, smp.heading, arr[:, 0], arr[:, 1])


#: Sample-index rows processed at once by :func:`_boxes_of` (bounds the padded arrays).
_BOX_CHUNK = 200_000


def _boxes_of(corners: FloatArray, heading: FloatArray, a: IntArray, b: IntArray) -> FloatArray:
    """Oriented boxes (k, 4, 2) containing the swept footprint over sample ranges ``a[i]..b[i]``
    (inclusive) of ``corners`` (n, 4, 2).

    Ranges are padded to a common length by repeating their last sample, which changes neither
    the extent of the projections nor the largest motion between consecutive samples.  Each box
    is aligned with the range's middle heading; half the largest corner motion between samples
    covers the footprint between them (a point moving along a short arc stays within half its
    length of an end sample).
    """
    out = np.empty((len(a), 4, 2))
    if len(a) == 0:
        return out
    # The largest corner motion from each sample to the next, once for all ranges (the same
    # differences and norms as on each range's own samples: the padding's motion is zero).
    motion = np.zeros(max(len(corners) - 1, 1))
    if len(corners) > 1:
        motion = np.linalg.norm(np.diff(corners, axis=0), axis=-1).max(axis=1)
    length = b - a + 1
    order = np.argsort(length, kind="stable")
    start = 0
    while start < len(order):
        width = int(length[order[min(len(order) - 1, start)]])
        take = max(1, _BOX_CHUNK // max(width, 1))
        # Rows of similar length together, so the padding stays small.
        idx_rows = order[start : start + take]
        width = int(length[idx_rows].max())
        idx = np.minimum(a[idx_rows, None] + np.arange(width)[None, :], b[idx_rows, None])
        c = corners[idx]  # (k, w, 4, 2)
        h = np.radians(heading[(a[idx_rows] + b[idx_rows]) // 2])
        u = np.stack([np.sin(h), np.cos(h)], -1)
        v = np.stack([np.cos(h), -np.sin(h)], -1)
        pu = np.einsum("kwcd,kd->kwc", c, u)
        pv = np.einsum("kwcd,kd->kwc", c, v)
        if width > 1:
            disp = motion[np.minimum(idx[:, :-1], b[idx_rows, None] - 1)].max(axis=1)
            margin = np.where(length[idx_rows] > 1, 0.5 * 1.05 * disp + 1e-6, 0.0)
        else:
            margin = np.zeros(len(idx_rows))
        u0 = pu.min(axis=(1, 2)) - margin
        u1 = pu.max(axis=(1, 2)) + margin
        v0 = pv.min(axis=(1, 2)) - margin
        v1 = pv.max(axis=(1, 2)) + margin
        cu = np.stack([u1, u0, u0, u1], -1)
        cv = np.stack([v0, v0, v1, v1], -1)
        out[idx_rows] = cu[..., None] * u[:, None, :] + cv[..., None] * v[:, None, :]
        start += take
    return out


def _leaves(pieces: Sequence[Piece], smp: _Samples, tb: FloatArray) -> Leaves:
    """Cells of every piece (a barrier stand and the rest are one leaf each), with their boxes."""
    n = len(pieces)
    p0 = np.fromiter((p.span[0] for p in pieces), dtype=np.int64, count=n)
    p1 = np.fromiter((-1 if p.span[1] is None else p.span[1] for p in pieces), dtype=np.int64, count=n)
    kinds = [p.kind for p in pieces]
    cells = np.fromiter((k in ("move", "wait") for k in kinds), dtype=np.bool_, count=n)
    moves = np.fromiter((k == "move" for k in kinds), dtype=np.bool_, count=n)
    # A move or a wait: one leaf per cell, ``(k, k + 1)``; anything else: one leaf, its span.
    count = np.where(cells, p1 - p0, 1)
    phi = np.cumsum(count)
    plo = phi - count
    within = np.arange(int(phi[-1]) if n else 0, dtype=np.int64) - np.repeat(plo, count)
    span0 = np.repeat(p0, count) + within
    span1 = np.where(np.repeat(cells, count), span0 + 1, np.repeat(p1, count))
    mv = np.repeat(moves, count)
    s0 = smp.at_boundary[span0]
    s1 = np.where(span1 >= 0, smp.at_boundary[np.maximum(span1, 0)], s0)
    t0 = tb[span0]
    t1 = np.where(span1 >= 0, tb[np.maximum(span1, 0)], np.inf)
    boxes = _boxes_of(smp.corners, smp.heading, s0, s1)
    return Leaves(span0, span1, t0, t1, mv, boxes, boxes.min(axis=1), boxes.max(axis=1), plo, phi)


def robot_pieces(chain: RobotChain, net: TimingNetwork, dt: float, clearance: float) -> RobotPieces:
    """Sample ``chain`` every ``dt`` along its nominal timing and cut it into pieces and leaves."""
    smp = _sample(chain, net, dt, clearance)
    pieces = _cut(chain, smp, net)
    boxes = _boxes(smp, [p.samples for p in pieces])
    return RobotPieces(chain, tuple(pieces), boxes, _leaves(pieces, smp, net.nominal.boundary[chain.name]))


@dataclass(frozen=True)
class Side:
    """One robot's side of a leaf pair: which robot, its leaf, where it is in the chain."""

    robot: str
    leaves: Leaves
    leaf: int
    bounds: FloatArray  # nominal boundary times of its chain

    @property
    def moving(self) -> bool:
        """True for a cell of a move (it drifts, and its footprint moves)."""
        return bool(self.leaves.move[self.leaf])

    def span(self) -> Span:
        """The leaf's chain boundaries (``None``: for ever)."""
        s1 = int(self.leaves.span1[self.leaf])
        return (int(self.leaves.span0[self.leaf]), None if s1 < 0 else s1)

    def times(self) -> tuple[float, float]:
        """The leaf's planned times (``inf`` at the end of the rest)."""
        return float(self.leaves.t0[self.leaf]), float(self.leaves.t1[self.leaf])

    @functools.cached_property
    def _cell(self) -> tuple[PosSpan | None, float, float, float]:
        """What :meth:`positions` needs, as Python numbers, once per side (the near-miss search
        asks at every node it visits): the answer when it is fixed, else the cell's first
        position, planned start and duration."""
        p0, p1 = self.span()
        if not self.moving or p1 is None:
            return (float(p0), None if p1 is None else float(p1)), 0.0, 0.0, 0.0
        c0, c1 = float(self.bounds[p0]), float(self.bounds[p1])
        d = c1 - c0
        if d <= 0.0:
            return (float(p0), float(p1)), 0.0, 0.0, 0.0
        return None, float(p0), c0, d

    def positions(self, t0: float, t1: float) -> PosSpan:
        """Chain positions of a planned sub-interval of the leaf (a move cell drifts evenly)."""
        fixed, p0, c0, d = self._cell
        if fixed is not None:
            return fixed
        return (p0 + min(1.0, max(0.0, (t0 - c0) / d)), p0 + min(1.0, max(0.0, (t1 - c0) / d)))
