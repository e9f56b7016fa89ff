"""Timing verification: where drift between barriers can make robots that miss each other meet.

``analyze_timing(plan, timeline, drift, clearance) -> TimingReport``.  The method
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

from ccr.diagnostics import Diagnostic, SrcLoc, error
from ccr.timeline.plan import Plan, RobotPlan
from ccr.timeline.timeline import Timeline
from ccr.verify.footprint import footprint_corners, rect_separation
from ccr.verify.stn import Span, Step, TimingNetwork, Witness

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


def _robot_steps(plan: Plan, timeline: Timeline, rp: RobotPlan) -> _RobotModel:
    """Chain steps of one robot: cells of its moves, exact waits, its barriers in order."""
    name = rp.name
    bars: dict[int, list[int]] = {}
    for bar in timeline.barriers:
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


def build_network(plan: Plan, timeline: Timeline, drift: float = 0.05) -> tuple[TimingNetwork, dict[str, _RobotModel]]:
    """The timing network of a plan (cells, waits, barriers) and the per-robot models."""
    models = {rp.name: _robot_steps(plan, timeline, rp) for rp in plan.robots}
    parts = {pb.barrier.index: tuple(pb.barrier.robots) for pb in plan.barriers}
    for b in timeline.barriers:
        parts.setdefault(b.index, tuple(b.robots))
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
    out = np.empty((len(ranges), 4, 2))
    hd = m.heading
    for idx, (a, b) in enumerate(ranges):
        c = m.corners[a : b + 1]
        h = math.radians(float(hd[(a + b) // 2]))
        u = np.array([math.sin(h), math.cos(h)])
        v = np.array([math.cos(h), -math.sin(h)])
        pu = c @ u
        pv = c @ v
        margin = 0.0
        if b > a:
            disp = np.linalg.norm(np.diff(c, axis=0), axis=-1).max()
            # A point moving along a short arc stays within half its length of an end sample.
            margin = 0.5 * 1.05 * float(disp) + 1e-6
        u0, u1 = pu.min() - margin, pu.max() + margin
        v0, v1 = pv.min() - margin, pv.max() + margin
        corners = [(u1, v0), (u0, v0), (u0, v1), (u1, v1)]
        out[idx] = [[cu * u[0] + cv * v[0], cu * u[1] + cv * v[1]] for cu, cv in corners]
    return out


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


def _splittable(p: Piece) -> bool:
    return p.kind == "move" and p.cells[1] - p.cells[0] > 1


def _split(m: _RobotModel, p: Piece) -> tuple[Piece, Piece]:
    c0, c1 = p.cells
    mid = (c0 + c1) // 2
    sp = int(m.cell_step[mid])
    assert p.span[1] is not None
    s_mid = int(m.bnd_sample[sp])
    t_mid = float(m.sample_t[s_mid])
    left = Piece(
        p.robot, p.index, (p.span[0], sp), (p.samples[0], s_mid), (c0, mid), p.kind, p.segment, None, p.t0, t_mid
    )
    right = Piece(
        p.robot, p.index, (sp, p.span[1]), (s_mid, p.samples[1]), (mid, c1), p.kind, p.segment, None, t_mid, p.t1
    )
    return left, right


def _apart(pa: Piece, pb: Piece) -> bool:
    """Planned occupancies do not overlap (open intervals)."""
    return pa.t1 <= pb.t0 + 1e-9 or pb.t1 <= pa.t0 + 1e-9


def _refine(
    ma: _RobotModel,
    mb: _RobotModel,
    net: TimingNetwork,
    pa: Piece,
    pb: Piece,
    stats: dict[str, float],
) -> list[tuple[Piece, Piece, Witness]]:
    """Split a candidate pair down to cells; keep the parts that meet in space and can in time.

    A part pair is dropped as soon as its boxes are apart or no admissible timing overlaps it;
    parts that overlap in planned time are split until apart, and if both are single cells they
    are a contact in the plan itself (the geometric checker's business).  What is left are
    cell-sized pairs: precise gaps and few false alarms from the boxes.
    """
    out: list[tuple[Piece, Piece, Witness]] = []
    stack = [(pa, pb, True)]
    while stack:
        a, b, tested_space = stack.pop()
        if not tested_space:
            bx = _boxes(ma, [a.samples])
            by = _boxes(mb, [b.samples])
            if float(rect_separation(bx, by)[0]) > 0.0:
                continue
        apart = _apart(a, b)
        w: Witness | None = None
        if apart:
            stats["queries"] += 1
            w = net.can_overlap(a.robot, a.span, b.robot, b.span)
            if w is None:
                continue
        if not _splittable(a) and not _splittable(b):
            if w is not None:
                # One confirmed cell pair proves the candidate; the search visits the parts
                # closest in planned time first, so it is also (nearly) the smallest gap.
                out.append((a, b, w))
                return out
            continue
        split_a = _splittable(a) and (not _splittable(b) or a.t1 - a.t0 >= b.t1 - b.t0)
        kids = (
            [(x, b, False) for x in _split(ma, a)]
            if split_a
            else [(a, y, False) for y in _split(mb, b)]
        )
        kids.sort(key=lambda k: -_planned_gap(k[0], k[1]))
        stack.extend(kids)
    return out


def _planned_gap(a: Piece, b: Piece) -> float:
    """Time between two planned occupancies (<= 0 when they overlap)."""
    return max(b.t0 - a.t1, a.t0 - b.t1)


def _line(src: SrcLoc | None) -> str:
    return str(src) if src is not None else "?"


def analyze_timing(plan: Plan, timeline: Timeline, drift: float = 0.05, clearance: float = 0.0) -> TimingReport:
    """Find every ``drift-collision`` of the plan under ``drift`` and bound the show's times.

    Per-type drift (``RobotType.drift``) overrides ``drift`` for robots of that type.  The
    report's :meth:`~TimingReport.summary_lines` give the show-time bounds for ``--verify``.
    """
    net, models = build_network(plan, timeline, drift)
    for m in models.values():
        _sample_robot(m, net, plan.dt, clearance)
        _cut_pieces(m, net)
    boxes = {r: _boxes(m, [p.samples for p in m.pieces]) for r, m in models.items()}
    names = [rp.name for rp in plan.robots]
    hits: list[_Hit] = []
    stats = {"candidates": 0.0, "queries": 0.0}
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            ma, mb = models[a], models[b]
            for ia, ib in _candidates(ma, mb, net, boxes):
                stats["candidates"] += 1
                for x, y, w in _refine(ma, mb, net, ma.pieces[ia], mb.pieces[ib], stats):
                    hits.append(_Hit(a, b, ia, ib, x.span, y.span, (x.t0, x.t1), (y.t0, y.t1), w))
    conflicts = _episodes(hits, net, models)
    diags = [_diagnostic(c, models, drift) for c in conflicts]
    report = TimingReport(
        network=net,
        drift=drift,
        diagnostics=diags,
        conflicts=tuple(conflicts),
        barrier_lines=_barrier_lines(net, timeline),
        planned_finish=net.nominal.finish,
        stats={
            "pieces": float(sum(len(m.pieces) for m in models.values())),
            **stats,
        },
    )
    return report


def _episodes(hits: list[_Hit], net: TimingNetwork, models: dict[str, _RobotModel]) -> list[Conflict]:
    """Merge conflicting pairs of adjacent pieces into episodes; measure each one."""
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
    return scaled.can_overlap(h.a, h.span_a, h.b, h.span_b, prefilter=shared) is not None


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
        gap=gap,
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


def _barrier_lines(net: TimingNetwork, timeline: Timeline) -> list[str]:
    lines = []
    by_index = {b.index: b for b in timeline.barriers}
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
