"""Timing verification: where drift between barriers can make robots that miss each other meet.

``analyze_timing(plan, drift, clearance) -> TimingReport``.  The method
(``docs/verification.md``, "Timing"):

1. Each robot's plan becomes a chain of *cells* (:class:`~ccr.verify.stn.TimingNetwork` steps):
   every move segment is cut into cells of at most :data:`CELL_TIME` seconds, each drifting
   independently within ``[d(1-e), d(1+e)]``; so any stretch of a move takes between ``(1-e)`` and
   ``(1+e)`` of its planned time, however the robot speeds up or slows down inside it.  A ``wait``
   is one exact cell (timed by the robot's clock).  Barriers are AND-joins.
2. The trajectory is cut into *pieces* of whole cells: a new piece starts when the robot has
   travelled half the smaller side of its footprint, turned :data:`PIECE_ROTATION` degrees, or
   driven :data:`PIECE_TIME` seconds.  Standing at a barrier and resting after the last segment
   are pieces of their own.  Each piece's swept footprint is over-approximated by an oriented box
   (aligned with its middle heading, containing every sampled footprint plus half the largest
   corner motion between samples), inflated by ``clearance / 2``.
3. For each pair of robots, pieces whose possible occupancy windows ``[earliest entry, latest
   exit]`` overlap and whose boxes intersect are candidates.  A pair that also overlaps in planned
   time is split cell by cell until its halves are apart in planned time (then it is a candidate)
   or one cell each (a contact in the plan itself: the geometric checker's business).
4. Each candidate is decided exactly on the temporal network (``TimingNetwork.can_overlap``); the
   ones that some admissible timing puts at the same place at once are the conflicts.  Adjacent
   conflicting pieces form one episode and one ``drift-collision`` error, with the planned time gap,
   the smallest drift that closes it (bisection on the exact decision), and where a
   ``synchronize`` rules it out.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt

from ccr.defaults import DEFAULT_CLEARANCE, DEFAULT_DRIFT
from ccr.diagnostics import Diagnostic, SrcLoc, error
from ccr.schedule import Plan, RobotPlan, sample_times
from ccr.verify.footprint import footprint_corners, rect_separation, rect_signed_distance
from ccr.verify.geometry import RobotMotion, find_episodes
from ccr.verify.stn import PosSpan, Span, Step, TimingNetwork, Witness

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

__all__ = [
    "CELL_TIME",
    "PIECE_ROTATION",
    "PIECE_TIME",
    "Conflict",
    "Piece",
    "TimingReport",
    "analyze_timing",
    "build_network",
]

#: Longest cell of a move (s): the resolution at which drift is placed along a trajectory.
CELL_TIME = 0.1
#: Longest piece (s) and largest turn within one piece (degrees).
PIECE_TIME = 1.0
PIECE_ROTATION = 20.0
#: Bisection steps for the smallest drift that closes a gap (resolution drift / 2**steps).
DRIFT_BISECTION_STEPS = 12

PieceKind = Literal["move", "wait", "barrier", "rest"]


@dataclass(frozen=True, slots=True)
class Piece:
    """A stretch of one robot's show: chain boundaries ``span``, geometry samples ``samples``.

    ``segment`` is the plan segment it belongs to (for ``barrier`` and ``rest``: the segment
    before it, ``-1`` if none); ``t0``/``t1`` are planned times (``t1 = inf`` for ``rest``).
    """

    robot: str
    index: int
    span: Span
    samples: tuple[int, int]
    cells: tuple[int, int]
    kind: PieceKind
    segment: int
    barrier: int | None
    t0: float
    t1: float


@dataclass(frozen=True)
class Conflict:
    """A drift collision: ``first`` is planned to leave the place ``gap`` s before ``second``.

    ``span_first``/``span_second`` are chain boundary spans in :attr:`TimingReport.network` (the
    episode's closest pair of pieces); ``segments_*`` the plan segments the episode covers.
    """

    index: int
    first: str
    second: str
    span_first: Span
    span_second: Span
    segments_first: tuple[int, ...]
    segments_second: tuple[int, ...]
    gap: float
    min_drift: float
    witness: Witness
    t_start: float
    t_end: float
    sync_after: tuple[str, int] | None  # (robot, segment): a synchronize after it rules it out
    sync_before: tuple[str, int]  # (robot, segment) that must come after that synchronize


@dataclass
class _RobotModel:
    name: str
    plan: RobotPlan
    steps: list[Step]
    seg_of_step: list[int]  # segment index per chain step (barrier steps: segment before, -1)
    sample_t: FloatArray = field(default_factory=lambda: np.zeros(0))
    bnd_sample: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    corners: FloatArray = field(default_factory=lambda: np.zeros((0, 4, 2)))
    pieces: list[Piece] = field(default_factory=list)
    heading: FloatArray = field(default_factory=lambda: np.zeros(0))
    xy: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    cell_step: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    leaves: _Leaves | None = None


@dataclass
class _Leaves:
    """The finest units of a robot's chain, in chain order: every cell of a move or a wait, and
    each barrier stand and the final rest (whole).  ``piece_lo[i]:piece_hi[i]`` are piece
    ``i``'s leaves.  Boxes are per leaf, so a piece pair meets in space at the leaf level when some
    pair of their leaves' boxes does: the union of the leaf boxes covers the piece's swept area
    more tightly than the piece's own box."""

    span0: IntArray
    span1: IntArray  # -1: for ever (the rest)
    s0: IntArray
    s1: IntArray
    t0: FloatArray
    t1: FloatArray
    move: npt.NDArray[np.bool_]
    boxes: FloatArray
    lo: FloatArray  # axis-aligned bounds of the boxes
    hi: FloatArray
    piece_lo: IntArray
    piece_hi: IntArray


@dataclass
class TimingReport:
    """What the timing analysis found, with the network it worked on."""

    network: TimingNetwork
    drift: float
    diagnostics: list[Diagnostic]
    conflicts: tuple[Conflict, ...]
    barrier_lines: list[str]
    planned_finish: float
    stats: dict[str, float] = field(default_factory=dict)

    def summary_lines(self) -> list[str]:
        """The ``--verify`` summary: show-time bounds and per barrier release bounds and waits."""
        net = self.network
        lines = [
            f"timing (drift {self.drift:.1%}): the show ends between "
            f"{net.earliest.finish:.2f} s and {net.latest.finish:.2f} s "
            f"(planned {self.planned_finish:.2f} s); "
            f"{len(self.conflicts)} drift collision(s)"
        ]
        lines.extend(self.barrier_lines)
        return lines


# --- building the network ----------------------------------------------------------------------


def _drift_of(plan: Plan, drift: float) -> dict[str, float]:
    out = {}
    for rp in plan.robots:
        d = rp.decl.type.drift
        out[rp.name] = float(drift if d is None else d)
    return out


def _robot_steps(plan: Plan, rp: RobotPlan) -> _RobotModel:
    """Chain steps of one robot: cells of its moves, exact waits, its barriers in order."""
    name = rp.name
    bars: dict[int, list[int]] = {}
    for bar in (pb.barrier for pb in plan.barriers):
        if name in bar.robots:
            bars.setdefault(bar.segments_before(name), []).append(bar.index)
    steps: list[Step] = []
    seg_of: list[int] = []
    cell_step: list[int] = []
    for i, ps in enumerate(rp.segments):
        for b in sorted(bars.get(i, ())):
            steps.append(Step(barrier=b, tag=("barrier", b)))
            seg_of.append(i - 1)
        d = max(0.0, ps.t_end - ps.t_start)
        if ps.segment.is_wait:
            cell_step.append(len(steps))
            steps.append(Step(d, drifts=False, tag=("wait", i)))
            seg_of.append(i)
            continue
        n = max(1, math.ceil(d / CELL_TIME - 1e-9))
        for _ in range(n):
            cell_step.append(len(steps))
            steps.append(Step(d / n, tag=("move", i)))
            seg_of.append(i)
    for b in sorted(bars.get(len(rp.segments), ())):
        steps.append(Step(barrier=b, tag=("barrier", b)))
        seg_of.append(len(rp.segments) - 1)
    model = _RobotModel(name, rp, steps, seg_of)
    model.cell_step = np.array(cell_step, dtype=np.int64)
    return model


def build_network(plan: Plan, drift: float = DEFAULT_DRIFT) -> tuple[TimingNetwork, dict[str, _RobotModel]]:
    """The timing network of a plan (cells, waits, barriers) and the per-robot models."""
    models = {rp.name: _robot_steps(plan, rp) for rp in plan.robots}
    parts = {pb.barrier.index: tuple(pb.barrier.robots) for pb in plan.barriers}
    net = TimingNetwork({r: m.steps for r, m in models.items()}, parts, _drift_of(plan, drift))
    return net, models


# --- geometry of pieces ------------------------------------------------------------------------


def _sample_robot(m: _RobotModel, net: TimingNetwork, dt: float, clearance: float) -> None:
    """Geometry samples along the nominal chain: every ``dt`` inside each timed step."""
    tb = net.nominal.boundary[m.name]
    ts: list[float] = [float(tb[0])]
    bnd = np.zeros(len(m.steps) + 1, dtype=np.int64)
    for k, st in enumerate(m.steps):
        t0, t1 = float(tb[k]), float(tb[k + 1])
        moving = not st.is_barrier and st.tag is not None and st.tag[0] == "move"  # type: ignore[index]
        if moving and t1 > t0:
            n = max(1, math.ceil((t1 - t0) / dt - 1e-9))
            ts.extend(np.linspace(t0, t1, n + 1)[1:].tolist())
        elif t1 > t0:
            ts.append(t1)
        bnd[k + 1] = len(ts) - 1
    m.sample_t = np.array(ts)
    m.bnd_sample = bnd
    st_ = m.plan.state_at(m.sample_t)
    m.corners = footprint_corners(m.plan.decl.type, st_.x, st_.y, st_.heading, clearance / 2.0)
    m.heading = np.asarray(st_.heading, dtype=np.float64)
    m.xy = np.stack([st_.x, st_.y], -1)


def _cut_pieces(m: _RobotModel, net: TimingNetwork) -> None:
    """Pieces of whole cells by distance, rotation and time; barrier stands; the final rest."""
    rtype = m.plan.decl.type
    max_dist = 0.5 * min(rtype.footprint.length, rtype.footprint.width)
    tb = net.nominal.boundary[m.name]
    xy = m.xy
    hd = m.heading
    step_len = np.zeros(len(m.sample_t))
    step_len[1:] = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    step_rot = np.zeros(len(m.sample_t))
    step_rot[1:] = np.abs(np.diff(hd))
    cum_len = np.cumsum(step_len)
    cum_rot = np.cumsum(step_rot)
    pieces: list[Piece] = []
    cells = m.cell_step
    cell_of_step = {int(s): c for c, s in enumerate(cells)}

    def add(kind: PieceKind, p1: int, p2: int | None, seg: int, bar: int | None) -> None:
        s1 = int(m.bnd_sample[p1])
        s2 = int(m.bnd_sample[p2]) if p2 is not None else s1
        c1 = cell_of_step.get(p1, -1)
        c2 = c1 + (p2 - p1) if (p2 is not None and c1 >= 0) else c1
        t1 = float(tb[p2]) if p2 is not None else math.inf
        pieces.append(Piece(m.name, len(pieces), (p1, p2), (s1, s2), (c1, c2), kind, seg, bar, float(tb[p1]), t1))

    k = 0
    n = len(m.steps)
    while k < n:
        st = m.steps[k]
        tag = st.tag
        if st.barrier is not None:
            add("barrier", k, k + 1, m.seg_of_step[k], st.barrier)
            k += 1
            continue
        assert isinstance(tag, tuple)
        if tag[0] == "wait":
            add("wait", k, k + 1, int(tag[1]), None)
            k += 1
            continue
        seg = int(tag[1])
        start = k
        while k < n and m.steps[k].tag == tag:
            k += 1
            s0, s1 = int(m.bnd_sample[start]), int(m.bnd_sample[k])
            last = k >= n or m.steps[k].tag != tag
            if (
                last
                or cum_len[s1] - cum_len[s0] >= max_dist
                or cum_rot[s1] - cum_rot[s0] >= PIECE_ROTATION
                or tb[k] - tb[start] >= PIECE_TIME - 1e-9
            ):
                add("move", start, k, seg, None)
                start = k
    add("rest", n, None, len(m.plan.segments) - 1, None)
    m.pieces = pieces


def _boxes(m: _RobotModel, ranges: Sequence[tuple[int, int]]) -> FloatArray:
    """Oriented boxes (k, 4, 2) containing the swept footprint over sample ranges (inclusive)."""
    if not ranges:
        return np.empty((0, 4, 2))
    arr = np.asarray(ranges, dtype=np.int64).reshape(-1, 2)
    return _boxes_of(m.corners, m.heading, arr[:, 0], arr[:, 1])


#: Sample-index rows processed at once by :func:`_boxes_of` (bounds the padded arrays).
_BOX_CHUNK = 200_000


def _boxes_of(corners: FloatArray, heading: FloatArray, a: IntArray, b: IntArray) -> FloatArray:
    """Vectorised :func:`_boxes`: ranges ``a[i]..b[i]`` of ``corners`` (n, 4, 2).

    Ranges are padded to a common length by repeating their last sample, which changes neither
    the extent of the projections nor the largest motion between consecutive samples.  Each box
    is aligned with the range's middle heading; half the largest corner motion between samples
    covers the footprint between them (a point moving along a short arc stays within half its
    length of an end sample).
    """
    out = np.empty((len(a), 4, 2))
    if len(a) == 0:
        return out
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
            disp = np.linalg.norm(np.diff(c, axis=1), axis=-1).max(axis=(1, 2))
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


def _make_leaves(m: _RobotModel, net: TimingNetwork) -> _Leaves:
    """Cells of every piece (a barrier stand and the rest are one leaf each), with their boxes."""
    tb = net.nominal.boundary[m.name]
    sp0: list[int] = []
    sp1: list[int] = []
    mv: list[bool] = []
    plo: list[int] = []
    phi: list[int] = []
    for p in m.pieces:
        plo.append(len(sp0))
        if p.kind in ("move", "wait"):
            assert p.span[1] is not None
            for k in range(p.span[0], p.span[1]):
                sp0.append(k)
                sp1.append(k + 1)
                mv.append(p.kind == "move")
        else:
            sp0.append(p.span[0])
            sp1.append(-1 if p.span[1] is None else p.span[1])
            mv.append(False)
        phi.append(len(sp0))
    span0 = np.array(sp0, dtype=np.int64)
    span1 = np.array(sp1, dtype=np.int64)
    s0 = m.bnd_sample[span0]
    s1 = np.where(span1 >= 0, m.bnd_sample[np.maximum(span1, 0)], s0)
    t0 = tb[span0]
    t1 = np.where(span1 >= 0, tb[np.maximum(span1, 0)], np.inf)
    boxes = _boxes_of(m.corners, m.heading, s0, s1)
    return _Leaves(
        span0, span1, s0, s1, t0, t1, np.array(mv, dtype=np.bool_), boxes, boxes.min(axis=1), boxes.max(axis=1),
        np.array(plo, dtype=np.int64), np.array(phi, dtype=np.int64),
    )


# --- the analysis ------------------------------------------------------------------------------


@dataclass
class _Hit:
    a: str
    b: str
    ia: int  # piece indices (episode merging)
    ib: int
    span_a: Span
    span_b: Span
    ta: tuple[float, float]
    tb: tuple[float, float]
    witness: Witness
    # Positions for the drift bisection: the cells' boundaries, or points inside them (near misses).
    pos_a: PosSpan | None = None
    pos_b: PosSpan | None = None
    near: bool = False


def _candidates(
    ma: _RobotModel, mb: _RobotModel, net: TimingNetwork, boxes: dict[str, FloatArray]
) -> list[tuple[int, int]]:
    """Piece pairs whose possible windows overlap and whose boxes intersect."""
    early, late = net.earliest.boundary, net.latest.boundary

    def windows(m: _RobotModel) -> tuple[FloatArray, FloatArray]:
        e = np.array([early[m.name][p.span[0]] for p in m.pieces])
        lt = np.array([late[m.name][p.span[1]] if p.span[1] is not None else np.inf for p in m.pieces])
        return e, lt

    ea, la = windows(ma)
    eb, lb = windows(mb)
    # Windows are non-decreasing along a chain, so B's partners of each A piece are a range.
    jlo = np.searchsorted(lb, ea, side="right")
    jhi = np.searchsorted(eb, la, side="left")
    cnt = np.maximum(jhi - jlo, 0)
    if cnt.sum() == 0:
        return []
    ia = np.repeat(np.arange(len(ea)), cnt)
    offs = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    ib = np.repeat(jlo, cnt) + offs
    ba, bb = boxes[ma.name], boxes[mb.name]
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


#: Stretch (s) at which a near miss is decided: both robots' sub-intervals at most this long.
#: At zero drift, planned time gaps of more than about twice this are told apart.
NEAR_RESOLUTION = 0.0025
#: Nodes of the near-miss search per cell pair; beyond it the pair is reported (conservative).
_NEAR_BUDGET = 4000
#: Leaf pairs tested with separating axes at once (bounds the temporary arrays).
_SAT_CHUNK = 100_000


def _plan_grid(plan: Plan) -> FloatArray:
    """The sample times the geometric checker uses (the plan's own grid)."""
    if plan.robots:
        t = plan.robots[0].samples.t
        if all(rp.samples.t.shape == t.shape for rp in plan.robots) and t.size:
            return np.asarray(t, dtype=np.float64)
    return sample_times(plan.duration, plan.dt)


class _Geometry:
    """Exact footprints on demand, and the nominal contacts of robot pairs.

    ``touch`` runs the geometric checker's own episode search (:func:`find_episodes` on exact
    footprint distances with its motion bound) on the window asked about: timing leaves out
    exactly the contacts that geometry reports as ``collision``, without checking the whole show
    twice.
    """

    def __init__(self, plan: Plan, clearance: float) -> None:
        self.plan = plan
        self.clearance = clearance
        self.grid = _plan_grid(plan)
        self._motions: dict[str, RobotMotion] = {}

    def motion(self, robot: str) -> RobotMotion:
        """The geometric checker's view of one robot (built once)."""
        m = self._motions.get(robot)
        if m is None:
            m = self._motions[robot] = RobotMotion(self.plan.robot(robot), self.grid, self.clearance)
        return m

    def touch(self, a: str, b: str, t0: float, t1: float) -> bool:
        """Do ``a`` and ``b`` come closer than the clearance at some equal planned time in [t0, t1]?"""
        grid = self.grid
        n = grid.size
        if n < 2:
            return False
        s0 = max(0, int(np.searchsorted(grid, t0, side="right")) - 1)
        s1 = min(n - 1, int(np.searchsorted(grid, min(t1, float(grid[-1])), side="left")))
        s1 = max(s1, min(s0 + 1, n - 1))
        ma, mb = self.motion(a), self.motion(b)
        sl = slice(s0, s1 + 1)

        def dist_at(times: FloatArray) -> FloatArray:
            return rect_signed_distance(ma.corners_at(times), mb.corners_at(times))

        def bound(ta: FloatArray, tb: FloatArray) -> FloatArray:
            return ma.delta_between(ta, tb) + mb.delta_between(ta, tb)

        f = rect_signed_distance(ma.corners[sl], mb.corners[sl])
        delta = ma.delta[s0:s1] + mb.delta[s0:s1]
        return bool(find_episodes(grid[sl], f, delta, dist_at, bound, self.clearance))

    def box(self, robot: str, t0: float, t1: float, moving: bool) -> FloatArray:
        """An oriented box (1, 4, 2) holding the robot's inflated footprint over [t0, t1].

        Sampled at both ends and the middle; the motion bound of the geometric checker between
        samples, halved, covers the poses in between (a point that moves at most ``d`` stays
        within ``d / 2`` of one of the two end points).
        """
        m = self.motion(robot)
        times = np.array([t0, 0.5 * (t0 + t1), t1]) if moving and t1 > t0 else np.array([t0])
        c = m.corners_at(times, self.clearance / 2.0)
        margin = 0.5 * float(m.delta_between(times[:-1], times[1:]).max()) if times.size > 1 else 0.0
        mid = c[c.shape[0] // 2]
        u = mid[0] - mid[1]
        u = u / max(float(np.linalg.norm(u)), 1e-12)
        v = np.array([u[1], -u[0]])
        pu = c.reshape(-1, 2) @ u
        pv = c.reshape(-1, 2) @ v
        u0, u1 = pu.min() - margin, pu.max() + margin
        v0, v1 = pv.min() - margin, pv.max() + margin
        pts = [(u1, v0), (u0, v0), (u0, v1), (u1, v1)]
        return np.array([[[cu * u[0] + cv * v[0], cu * u[1] + cv * v[1]] for cu, cv in pts]])


def _leaf_pairs(
    la: _Leaves, lb: _Leaves, ia: IntArray, ib: IntArray
) -> tuple[IntArray, IntArray, IntArray]:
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


@dataclass
class _Side:
    """One robot's side of a leaf pair: which robot, its leaf, where it is in the chain."""

    robot: str
    leaves: _Leaves
    leaf: int
    bounds: FloatArray  # nominal boundary times of its chain

    @property
    def moving(self) -> bool:
        return bool(self.leaves.move[self.leaf])

    def span(self) -> Span:
        s1 = int(self.leaves.span1[self.leaf])
        return (int(self.leaves.span0[self.leaf]), None if s1 < 0 else s1)

    def times(self) -> tuple[float, float]:
        return float(self.leaves.t0[self.leaf]), float(self.leaves.t1[self.leaf])

    def positions(self, t0: float, t1: float) -> PosSpan:
        """Chain positions of a planned sub-interval of the leaf (a move cell drifts evenly)."""
        p0, p1 = self.span()
        if not self.moving or p1 is None:
            return (float(p0), None if p1 is None else float(p1))
        c0, c1 = float(self.bounds[p0]), float(self.bounds[p1])
        d = c1 - c0
        if d <= 0.0:
            return (float(p0), float(p1))

        def at(t: float) -> float:
            return p0 + min(1.0, max(0.0, (t - c0) / d))

        return (at(t0), at(t1))


def _near_miss(
    net: TimingNetwork, geo: _Geometry, sa: _Side, sb: _Side, stats: dict[str, float]
) -> tuple[tuple[float, float], tuple[float, float], PosSpan, PosSpan, Witness] | None:
    """Can two cells that overlap in planned time, without touching in the plan, touch?

    Bisects both cells' planned intervals (the moving ones) down to :data:`NEAR_RESOLUTION`,
    keeping sub-interval pairs whose boxes meet and that some admissible timing overlaps (exact,
    on positions inside the cells: every stretch of a cell drifts like the cell).  A pair that
    survives to the resolution is a conflict.
    """
    a0, a1 = sa.times()
    b0, b1 = sb.times()
    if not math.isfinite(a1):
        a1 = max(a0, b1)
    if not math.isfinite(b1):
        b1 = max(b0, a1)
    stack = [(a0, a1, b0, b1)]
    nodes = 0
    while stack:
        x0, x1, y0, y1 = stack.pop()
        nodes += 1
        stats["near_nodes"] += 1
        if float(rect_separation(geo.box(sa.robot, x0, x1, sa.moving), geo.box(sb.robot, y0, y1, sb.moving))[0]) > 0.0:
            continue
        pa, pb = sa.positions(x0, x1), sb.positions(y0, y1)
        gap = max(y0 - x1, x0 - y1)
        w: Witness | None = None
        if gap >= -1e-9:
            stats["queries"] += 1
            w = net.can_overlap_at(sa.robot, pa, sb.robot, pb)
            if w is None:
                continue
        fine_a = not sa.moving or x1 - x0 <= NEAR_RESOLUTION
        fine_b = not sb.moving or y1 - y0 <= NEAR_RESOLUTION
        if (fine_a and fine_b) or nodes >= _NEAR_BUDGET:
            if w is None:
                # They overlap in the plan itself: the plan's times are the witness.
                times = {(sa.robot, pa[0]): x0, (sb.robot, pb[0]): y0}
                if pa[1] is not None:
                    times[(sa.robot, pa[1])] = x1
                if pb[1] is not None:
                    times[(sb.robot, pb[1])] = y1
                w = Witness(times)  # type: ignore[arg-type]
            return (x0, x1), (y0, y1), pa, pb, w
        if not fine_a and (fine_b or x1 - x0 >= y1 - y0):
            xm = 0.5 * (x0 + x1)
            kids = [(x0, xm, y0, y1), (xm, x1, y0, y1)]
        else:
            ym = 0.5 * (y0 + y1)
            kids = [(x0, x1, y0, ym), (x0, x1, ym, y1)]
        # Closest in planned time last on the stack: searched first.
        kids.sort(key=lambda k: -max(k[2] - k[1], k[0] - k[3]))
        stack.extend(kids)
    return None


def _pair_hits(
    a: str,
    b: str,
    models: dict[str, _RobotModel],
    net: TimingNetwork,
    boxes: dict[str, FloatArray],
    geo: _Geometry,
    stats: dict[str, float],
) -> list[_Hit]:
    """The confirmed conflicts of two robots: one per candidate piece pair at most.

    Every candidate is examined at its leaves (cells) whose boxes meet, closest in planned time
    first.  Cells that overlap in planned time are near misses (:func:`_near_miss`) unless the
    robots touch there in the plan (geometry's ``collision``).  Cells apart in planned time are
    decided exactly; when one pair cannot overlap, no pair further apart in the same order can
    (the first robot's earlier cells end earlier, the second's later cells start later), so those
    are skipped.
    """
    ma, mb = models[a], models[b]
    la, lb = ma.leaves, mb.leaves
    assert la is not None and lb is not None
    cands = _candidates(ma, mb, net, boxes)
    stats["candidates"] += len(cands)
    if not cands:
        return []
    ia = np.array([c[0] for c in cands], dtype=np.int64)
    ib = np.array([c[1] for c in cands], dtype=np.int64)
    cand, xa, xb = _leaf_pairs(la, lb, ia, ib)
    g_ab = lb.t0[xb] - la.t1[xa]
    g_ba = la.t0[xa] - lb.t1[xb]
    gap = np.maximum(g_ab, g_ba)
    a_first = g_ab >= g_ba
    order = np.lexsort((gap, cand))
    cand, xa, xb, gap, a_first = cand[order], xa[order], xb[order], gap[order], a_first[order]
    cuts = np.flatnonzero(np.diff(cand)) + 1
    tba, tbb = net.nominal.boundary[a], net.nominal.boundary[b]
    hits: list[_Hit] = []
    for lo_i, hi_i in zip(np.concatenate([[0], cuts]), np.concatenate([cuts, [len(cand)]]), strict=True):
        c = int(cand[lo_i])
        pia, pib = int(ia[c]), int(ib[c])
        rows = np.arange(lo_i, hi_i)
        found: _Hit | None = None
        # Cells closer in planned time than a cell: below the cell model's resolution, decided
        # inside the cells (closest first).
        for r in rows[gap[rows] < CELL_TIME - 1e-9]:
            sa = _Side(a, la, int(xa[r]), tba)
            sb = _Side(b, lb, int(xb[r]), tbb)
            if not sa.moving and not sb.moving:
                continue  # both standing where their boxes meet: a contact of the plan, if any
            ta, tb = sa.times(), sb.times()
            t_lo = max(ta[0], tb[0])
            t_hi = min(ta[1], tb[1])
            if t_hi > t_lo + 1e-9 and geo.touch(a, b, t_lo, t_hi):
                continue  # they touch in the plan: geometry's ``collision``
            stats["near_misses"] += 1
            got = _near_miss(net, geo, sa, sb, stats)
            if got is not None:
                ta_, tb_, pa, pb, w = got
                found = _Hit(a, b, pia, pib, sa.span(), sb.span(), ta_, tb_, w, pa, pb, near=True)
                break
        if found is None:
            apart = rows[gap[rows] >= CELL_TIME - 1e-9]
            alive = np.ones(len(apart), dtype=np.bool_)
            fa, ja, jb = a_first[apart], xa[apart], xb[apart]
            while True:
                live = np.flatnonzero(alive)
                if live.size == 0:
                    break
                k = int(live[0])
                r = int(apart[k])
                sa = _Side(a, la, int(xa[r]), tba)
                sb = _Side(b, lb, int(xb[r]), tbb)
                stats["queries"] += 1
                wit = net.can_overlap(a, sa.span(), b, sb.span())
                if wit is not None:
                    found = _Hit(a, b, pia, pib, sa.span(), sb.span(), sa.times(), sb.times(), wit)
                    break
                if fa[k]:
                    alive &= ~(fa & (ja <= ja[k]) & (jb >= jb[k]))
                else:
                    alive &= ~(~fa & (ja >= ja[k]) & (jb <= jb[k]))
                alive[k] = False
        if found is not None:
            hits.append(found)
    return hits


def _line(src: SrcLoc | None) -> str:
    return str(src) if src is not None else "?"


def analyze_timing(plan: Plan, drift: float = DEFAULT_DRIFT, clearance: float = DEFAULT_CLEARANCE) -> TimingReport:
    """Find every ``drift-collision`` of the plan under ``drift`` and bound the show's times.

    Per-type drift (``RobotType.drift``) overrides ``drift`` for robots of that type.  The
    report's :meth:`~TimingReport.summary_lines` give the show-time bounds for ``--verify``.
    """
    net, models = build_network(plan, drift)
    for m in models.values():
        _sample_robot(m, net, plan.dt, clearance)
        _cut_pieces(m, net)
    boxes = {r: _boxes(m, [p.samples for p in m.pieces]) for r, m in models.items()}
    for m in models.values():
        m.leaves = _make_leaves(m, net)
    geo = _Geometry(plan, clearance)
    names = [rp.name for rp in plan.robots]
    hits: list[_Hit] = []
    stats = {"candidates": 0.0, "queries": 0.0, "near_misses": 0.0, "near_nodes": 0.0}
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            hits.extend(_pair_hits(a, b, models, net, boxes, geo, stats))
    conflicts = _episodes(hits, net, models, geo)
    diags = [_diagnostic(c, models, drift) for c in conflicts]
    report = TimingReport(
        network=net,
        drift=drift,
        diagnostics=diags,
        conflicts=tuple(conflicts),
        barrier_lines=_barrier_lines(net, plan),
        planned_finish=net.nominal.finish,
        stats={
            "pieces": float(sum(len(m.pieces) for m in models.values())),
            **stats,
        },
    )
    return report


def _episodes(
    hits: list[_Hit], net: TimingNetwork, models: dict[str, _RobotModel], geo: _Geometry
) -> list[Conflict]:
    """Merge conflicting pairs of adjacent pieces into episodes; measure each one.

    An episode during which the two robots touch in the plan is the geometric checker's
    ``collision`` already (the cells beside a contact can always be pushed into it): it is not
    reported a second time as a ``drift-collision``.
    """
    by_pair: dict[tuple[str, str], list[_Hit]] = {}
    for h in hits:
        by_pair.setdefault((h.a, h.b), []).append(h)
    out: list[Conflict] = []
    cache: dict[float, TimingNetwork] = {}
    for (a, b), hs in sorted(by_pair.items()):
        by_key: dict[tuple[int, int], list[_Hit]] = {}
        for h in hs:
            by_key.setdefault((h.ia, h.ib), []).append(h)
        seen: set[tuple[int, int]] = set()
        for key0 in sorted(by_key):
            if key0 in seen:
                continue
            group: list[_Hit] = []
            todo = [key0]
            seen.add(key0)
            while todo:
                key = todo.pop()
                group.extend(by_key[key])
                for da in (-1, 0, 1):
                    for db in (-1, 0, 1):
                        nb = (key[0] + da, key[1] + db)
                        if nb in by_key and nb not in seen:
                            seen.add(nb)
                            todo.append(nb)
            starts = [t for h in group for t in (h.ta[0], h.tb[0])]
            ends = [t for h in group for t in (h.ta[1], h.tb[1]) if math.isfinite(t)]
            t_lo = min(starts)
            t_hi = max(ends, default=t_lo)
            if geo.touch(a, b, t_lo, max(t_hi, t_lo)):
                continue
            out.append(_measure(len(out), a, b, group, net, models, cache))
    out.sort(key=lambda c: c.t_start)
    return [Conflict(**{**c.__dict__, "index": k}) for k, c in enumerate(out)]


def _gap(h: _Hit) -> tuple[float, bool]:
    """Planned gap of a pair and whether robot ``a`` goes first."""
    g_ab = h.tb[0] - h.ta[1]  # a leaves before b enters
    g_ba = h.ta[0] - h.tb[1]
    return (g_ab, True) if g_ab >= g_ba else (g_ba, False)


#: Bisection scales kept between episodes: dyadic fractions with this denominator or less.
_SHARED_SCALE_DENOMINATOR = 32


def _scaled_overlap(net: TimingNetwork, scale: float, h: _Hit, cache: dict[float, TimingNetwork]) -> bool:
    """Can the pair of ``h`` meet when every robot's drift is ``scale`` times its own?

    Bisections all start from [0, 1] and halve, so their first scales are the same few dyadic
    fractions for every episode: those networks (with their earliest and latest schedules, the
    cheap prefilter) are built once and shared.  Deeper scales are nearly unique to one episode;
    there a fresh network answers without the two whole-show simulations of the prefilter.
    """
    shared = (scale * _SHARED_SCALE_DENOMINATOR).is_integer()
    scaled = cache.get(scale) if shared else None
    if scaled is None:
        scaled = net.with_drift({r: e * scale for r, e in net.drift.items()})
        if shared:
            cache[scale] = scaled
    pa = h.pos_a if h.pos_a is not None else h.span_a
    pb = h.pos_b if h.pos_b is not None else h.span_b
    return scaled.can_overlap_at(h.a, pa, h.b, pb, prefilter=shared) is not None


def _min_drift(net: TimingNetwork, h: _Hit, cache: dict[float, TimingNetwork]) -> float:
    """The smallest common scale of every robot's drift at which the pair can meet (bisection)."""
    lo, hi = 0.0, 1.0
    for _ in range(DRIFT_BISECTION_STEPS):
        mid = (lo + hi) / 2.0
        if _scaled_overlap(net, mid, h, cache):
            hi = mid
        else:
            lo = mid
    return hi


def _measure(
    k: int,
    a: str,
    b: str,
    group: list[_Hit],
    net: TimingNetwork,
    models: dict[str, _RobotModel],
    cache: dict[float, TimingNetwork],
) -> Conflict:
    gaps = sorted(group, key=lambda h: _gap(h)[0])
    closest = gaps[0]
    gap, a_first = _gap(closest)
    # The drift that closes the episode: the least over its closest pairs (the bisection is exact
    # per pair; three pairs with the smallest gaps stand for the episode).
    scale = min(_min_drift(net, h, cache) for h in gaps[:3])
    base = max(net.drift[a], net.drift[b])
    first, second = (a, b) if a_first else (b, a)
    mf, ms = models[first], models[second]
    segs_a = sorted({models[a].pieces[h.ia].segment for h in group})
    segs_b = sorted({models[b].pieces[h.ib].segment for h in group})
    pf = [mf.pieces[h.ia if a_first else h.ib] for h in group]
    psec = [ms.pieces[h.ib if a_first else h.ia] for h in group]
    last_f = max(pf, key=lambda p: p.index)
    first_s = min(psec, key=lambda p: p.index)
    # The first robot must have left: a sync after the segment in which it leaves the place.
    sync_after: tuple[str, int] | None
    if last_f.kind == "rest":
        sync_after = None
    elif last_f.kind == "barrier":
        nxt = last_f.segment + 1
        sync_after = (first, nxt) if nxt < len(mf.plan.segments) else None
    else:
        sync_after = (first, last_f.segment)
    before_seg = first_s.segment + 1 if first_s.kind in ("barrier", "rest") else first_s.segment
    if first_s.kind == "barrier":
        before_seg = max(0, first_s.segment)
    span_f = closest.span_a if a_first else closest.span_b
    span_s = closest.span_b if a_first else closest.span_a
    t_start = min(*(h.ta[0] for h in group), *(h.tb[0] for h in group))
    t_end = max(*(h.ta[1] for h in group), *(h.tb[1] for h in group))
    return Conflict(
        index=k,
        first=first,
        second=second,
        span_first=span_f,
        span_second=span_s,
        segments_first=tuple(segs_a if a_first else segs_b),
        segments_second=tuple(segs_b if a_first else segs_a),
        gap=max(gap, 0.0),
        min_drift=scale * base,
        witness=closest.witness,
        t_start=t_start,
        t_end=t_end if math.isfinite(t_end) else t_start,
        sync_after=sync_after,
        sync_before=(second, before_seg),
    )


def _diagnostic(c: Conflict, models: dict[str, _RobotModel], drift: float) -> Diagnostic:
    mf, ms = models[c.first], models[c.second]
    seg_f = mf.plan.segments[c.segments_first[-1]].segment if c.segments_first[-1] >= 0 else None
    seg_s = ms.plan.segments[c.segments_second[0]].segment if c.segments_second[0] >= 0 else None
    src = [s.src for s in (seg_f, seg_s) if s is not None and s.src is not None]
    what_f = f"{seg_f.kind} at {_line(seg_f.src)}" if seg_f else "its start"
    what_s = f"{seg_s.kind} at {_line(seg_s.src)}" if seg_s else "its start"
    if c.sync_after is not None:
        after = mf.plan.segments[c.sync_after[1]].segment
        before_idx = min(c.sync_before[1], len(ms.plan.segments) - 1)
        before = ms.plan.segments[before_idx].segment
        fix = f"add synchronize({c.first}, {c.second}) after line {after.src.line if after.src else '?'}"
        if (
            after.src is not None
            and before.src is not None
            and before.src.file == after.src.file
            and before.src.line <= after.src.line
        ):
            fix += f" and move {c.second}'s line {before.src.line} after it"
    else:
        fix = f"no synchronize helps: {c.first} stays there after its last instruction"
    msg = (
        f"{c.first} and {c.second} can collide under timing drift: {c.first} ({what_f}) is "
        f"planned to leave the place {c.gap:.2f} s before {c.second} ({what_s}) arrives, and a "
        f"drift of {c.min_drift:.1%} closes that gap (allowed: {drift:.1%}); {fix}"
    )
    return error("drift-collision", msg, src, (c.first, c.second), c.t_start, c.t_end)


def _barrier_lines(net: TimingNetwork, plan: Plan) -> list[str]:
    lines = []
    by_index = {pb.barrier.index: pb.barrier for pb in plan.barriers}
    for b in net.order:
        bar = by_index.get(b)
        waits = [(net.max_wait(b, r), r) for r in net.participants[b]]
        w, who = max(waits)
        where = _line(bar.src) if bar is not None else f"barrier {b}"
        lines.append(
            f"synchronize at {where} ({', '.join(net.participants[b])}): released between "
            f"{net.earliest.release[b]:.2f} s and {net.latest.release[b]:.2f} s "
            f"(planned {net.nominal.release[b]:.2f} s); longest wait {w:.2f} s ({who})"
        )
    return lines
