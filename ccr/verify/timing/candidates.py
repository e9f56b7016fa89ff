"""Step 3 of the timing analysis: the candidate search for one pair of robots.

Piece pairs whose possible occupancy windows ``[earliest entry, latest exit]`` overlap and whose
boxes intersect are candidates.  Each candidate is examined at its leaves (cells) whose boxes
meet, closest in planned time first, and decided exactly on the temporal network; one confirmed
leaf pair proves the candidate (a :class:`Hit`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ccr.verify.footprint import FloatArray, rect_separation
from ccr.verify.stn import PosSpan, Span, TimingNetwork, Witness
from ccr.verify.timing.near_miss import near_miss
from ccr.verify.timing.network import CELL_TIME
from ccr.verify.timing.nominal import NominalGeometry
from ccr.verify.timing.pieces import Leaves, RobotPieces, Side
from ccr.verify.timing.windows import Windows, partner_ranges

__all__ = ["Hit", "pair_hits"]

IntArray = npt.NDArray[np.int64]

#: Leaf pairs tested with separating axes at once (bounds the temporary arrays).
_SAT_CHUNK = 100_000


@dataclass
class Hit:
    """A confirmed conflict of two robots' pieces ``ia`` and ``ib``: the leaf spans and their
    planned times.

    The admissible timing that puts them at the same place at once (the report's witness) is
    found by :meth:`witness_on` when asked: an episode reports the witness of its closest hit
    only, and finding one costs more than deciding that one exists.
    """

    a: str
    b: str
    ia: int  # piece indices (episode merging)
    ib: int
    span_a: Span
    span_b: Span
    ta: tuple[float, float]
    tb: tuple[float, float]
    # Positions for the drift bisection: the cells' boundaries, or points inside them (near misses).
    pos_a: PosSpan | None = None
    pos_b: PosSpan | None = None
    #: The witness when it came for free (sub-intervals that overlap in the plan itself).
    witness: Witness | None = None

    @property
    def positions(self) -> tuple[PosSpan, PosSpan]:
        """The positions of both robots that were decided: inside the cells or their boundaries."""
        return (
            self.pos_a if self.pos_a is not None else self.span_a,
            self.pos_b if self.pos_b is not None else self.span_b,
        )

    def witness_on(self, net: TimingNetwork) -> Witness:
        """The admissible timing of ``net`` (the network that confirmed the hit) that makes it."""
        if self.witness is not None:
            return self.witness
        pa, pb = self.positions
        found = net.can_overlap_at(self.a, pa, self.b, pb)
        if found is None:  # the network said yes to the very same question
            raise AssertionError(f"drift analysis: the hit of {self.a} and {self.b} has no witness")
        return found


def _candidates(ma: RobotPieces, mb: RobotPieces, wa: Windows, wb: Windows) -> list[tuple[int, int]]:
    """Piece pairs whose possible windows overlap and whose boxes intersect.

    Windows are non-decreasing along a chain, so B's partners of each A piece are a range, for
    the show-time windows and for the epoch keys (:mod:`.windows`) alike: the pair must pass
    both.  The epoch keys keep the range to the pieces near in time since the last all-robot
    barrier; the show-time windows alone would grow with the whole show's drift.  In an epoch
    with barriers of some robots only, the times from each of its releases on either robot's
    chain prune the same way (:func:`~.windows.partner_ranges`).
    """
    jlo, jhi = partner_ranges(ma.name, wa, mb.name, wb)
    cnt = np.maximum(jhi - jlo, 0)
    if cnt.sum() == 0:
        return []
    ia = np.repeat(np.arange(len(wa.early)), cnt)
    offs = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    ib = np.repeat(jlo, cnt) + offs
    ba, bb = ma.boxes, mb.boxes
    mina, maxa = ba.min(axis=1), ba.max(axis=1)
    minb, maxb = bb.min(axis=1), bb.max(axis=1)
    keep = (
        (mina[ia, 0] <= maxb[ib, 0])
        & (minb[ib, 0] <= maxa[ia, 0])
        & (mina[ia, 1] <= maxb[ib, 1])
        & (minb[ib, 1] <= maxa[ia, 1])
    )
    ia, ib = ia[keep], ib[keep]
    if len(ia) == 0:
        return []
    sep = rect_separation(ba[ia], bb[ib])
    hit = sep <= 0.0
    return list(zip(ia[hit].tolist(), ib[hit].tolist(), strict=True))


def _leaf_pairs(la: Leaves, lb: Leaves, ia: IntArray, ib: IntArray) -> tuple[IntArray, IntArray, IntArray]:
    """Leaf pairs of the candidate piece pairs whose boxes meet: (candidate, leaf of a, leaf of b)."""
    na = la.piece_hi[ia] - la.piece_lo[ia]
    nb = lb.piece_hi[ib] - lb.piece_lo[ib]
    cnt = na * nb
    total = int(cnt.sum())
    cand = np.repeat(np.arange(len(ia)), cnt)
    off = np.arange(total) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    xa = la.piece_lo[ia][cand] + off // nb[cand]
    xb = lb.piece_lo[ib][cand] + off % nb[cand]
    keep = (
        (la.lo[xa, 0] <= lb.hi[xb, 0])
        & (lb.lo[xb, 0] <= la.hi[xa, 0])
        & (la.lo[xa, 1] <= lb.hi[xb, 1])
        & (lb.lo[xb, 1] <= la.hi[xa, 1])
    )
    cand, xa, xb = cand[keep], xa[keep], xb[keep]
    hit = np.zeros(len(cand), dtype=np.bool_)
    for k in range(0, len(cand), _SAT_CHUNK):
        sl = slice(k, k + _SAT_CHUNK)
        hit[sl] = rect_separation(la.boxes[xa[sl]], lb.boxes[xb[sl]]) <= 0.0
    return cand[hit], xa[hit], xb[hit]


@dataclass(frozen=True)
class _Pair:
    """The two robots under examination and the leaf pairs of their candidates, sorted by
    candidate and then by planned gap (closest first)."""

    a: RobotPieces
    b: RobotPieces
    net: TimingNetwork
    geo: NominalGeometry
    stats: dict[str, float]
    xa: IntArray
    xb: IntArray
    gap: FloatArray
    a_first: npt.NDArray[np.bool_]

    def sides(self, r: int) -> tuple[Side, Side]:
        """Both robots' sides of leaf pair ``r``."""
        net = self.net
        sa = Side(self.a.name, self.a.leaves, int(self.xa[r]), net.nominal.boundary[self.a.name])
        sb = Side(self.b.name, self.b.leaves, int(self.xb[r]), net.nominal.boundary[self.b.name])
        return sa, sb


def _near_hit(pair: _Pair, lo: int, hi: int, pia: int, pib: int) -> Hit | None:
    """Leaf pairs ``lo:hi`` (closer in planned time than a cell): below the cell model's
    resolution, decided inside the cells (closest first), unless the robots touch there in the
    plan."""
    a, b = pair.a.name, pair.b.name
    for r in range(lo, hi):
        sa, sb = pair.sides(r)
        if not sa.moving and not sb.moving:
            continue  # both standing where their boxes meet: a contact of the plan, if any
        ta, tb = sa.times(), sb.times()
        t_lo = max(ta[0], tb[0])
        t_hi = min(ta[1], tb[1])
        if t_hi > t_lo + 1e-9 and pair.geo.touch(a, b, t_lo, t_hi):
            continue  # they touch in the plan: geometry's ``collision``
        pair.stats["near_misses"] += 1
        got = near_miss(pair.net, pair.geo, sa, sb, pair.stats)
        if got is not None:
            return Hit(a, b, pia, pib, sa.span(), sb.span(), got.ta, got.tb, got.pos_a, got.pos_b, got.witness)
    return None


def _apart_hit(pair: _Pair, lo: int, hi: int, pia: int, pib: int) -> Hit | None:
    """Leaf pairs ``lo:hi`` (at least a cell apart in planned time), decided exactly on the
    network, closest first.

    When one pair cannot overlap, no pair further apart in the same order can (the first robot's
    earlier cells end earlier, the second's later cells start later), so those are skipped.  The
    first question usually settles the candidate, so the masks are made only after it.
    """
    alive: npt.NDArray[np.bool_] | None = None
    k = lo
    while True:
        sa, sb = pair.sides(k)
        pair.stats["queries"] += 1
        # Yes or no only (the witness hunt along shifted whole-show timings is for the reported
        # hit, later: :meth:`Hit.witness_on`).
        if pair.net.can_overlap(sa.robot, sa.span(), sb.robot, sb.span(), prefilter=False) is not None:
            return Hit(sa.robot, sb.robot, pia, pib, sa.span(), sb.span(), sa.times(), sb.times())
        fa, ja, jb = pair.a_first[lo:hi], pair.xa[lo:hi], pair.xb[lo:hi]
        if alive is None:
            alive = np.ones(hi - lo, dtype=np.bool_)
        i = k - lo
        if fa[i]:
            alive &= ~(fa & (ja <= ja[i]) & (jb >= jb[i]))
        else:
            alive &= ~(~fa & (ja >= ja[i]) & (jb <= jb[i]))
        alive[i] = False
        live = np.flatnonzero(alive)
        if live.size == 0:
            return None
        k = lo + int(live[0])


def pair_hits(
    ma: RobotPieces,
    mb: RobotPieces,
    windows: tuple[Windows, Windows],
    net: TimingNetwork,
    geo: NominalGeometry,
    stats: dict[str, float],
) -> list[Hit]:
    """The confirmed conflicts of two robots: one per candidate piece pair at most.

    ``windows`` are the two robots' piece windows (:func:`~.windows.piece_windows`).  Cells
    that overlap in planned time are near misses (:func:`~.near_miss.near_miss`) unless the
    robots touch there in the plan (geometry's ``collision``); cells apart in planned time are
    decided exactly.
    """
    cands = _candidates(ma, mb, *windows)
    stats["candidates"] += len(cands)
    if not cands:
        return []
    ia = np.array([c[0] for c in cands], dtype=np.int64)
    ib = np.array([c[1] for c in cands], dtype=np.int64)
    la, lb = ma.leaves, mb.leaves
    cand, xa, xb = _leaf_pairs(la, lb, ia, ib)
    if cand.size == 0:  # the pieces' boxes meet but no two of their cells' boxes do
        return []
    g_ab = lb.t0[xb] - la.t1[xa]
    g_ba = la.t0[xa] - lb.t1[xb]
    gap = np.maximum(g_ab, g_ba)
    a_first = g_ab >= g_ba
    order = np.lexsort((gap, cand))
    cand = cand[order]
    pair = _Pair(ma, mb, net, geo, stats, xa[order], xb[order], gap[order], a_first[order])
    cuts = np.flatnonzero(np.diff(cand)) + 1
    starts = np.concatenate([[0], cuts]).astype(np.int64)
    ends = np.concatenate([cuts, [len(cand)]]).astype(np.int64)
    # Within a candidate the rows go by planned gap, so its near rows (closer than a cell) come
    # first: ``starts[i]:split[i]`` are near, ``split[i]:ends[i]`` apart.
    near = np.concatenate([[0], np.cumsum(pair.gap < CELL_TIME - 1e-9)])
    split = starts + (near[ends] - near[starts])
    hits: list[Hit] = []
    for lo_i, mid_i, hi_i in zip(starts.tolist(), split.tolist(), ends.tolist(), strict=True):
        c = int(cand[lo_i])
        pia, pib = int(ia[c]), int(ib[c])
        found = _near_hit(pair, lo_i, mid_i, pia, pib)
        if found is None and mid_i < hi_i:
            found = _apart_hit(pair, mid_i, hi_i, pia, pib)
        if found is not None:
            hits.append(found)
    return hits
