"""Geometric verification: robot-robot collisions, forbidden areas and stage edges.

Method (see ``docs/verification.md``, section "Geometry"):

1. **Motion bound.**  Between two show times ``ta < tb`` no point of a robot's footprint moves
   further than ``delta(ta, tb) = (S(tb) - S(ta)) * (1 + R * K)``, where ``S`` is the distance
   travelled along the robot's planned paths (the exact profile that ``RobotPlan.state_at``
   evaluates), ``R`` the footprint radius about the tracked point and ``K`` the largest path
   curvature in force: the tracked point moves at most the arc length and the heading turns at
   most ``K`` radians per metre.  Any jump between consecutive segments' poses is added to ``S``.
2. **Broad phase (python-fcl).**  Each robot's motion is cut into blocks of samples; each block's
   swept area is bounded by the axis-aligned box of its sampled footprints grown by the block's
   motion bound and half the clearance.  The boxes are stacked in time along z (block ``k``
   occupies z in [k + 1/4, k + 3/4]) so one ``DynamicAABBTreeCollisionManager`` finds exactly
   the pairs that are near each other *at the same time*; forbidden areas are boxes spanning all
   of z.  Pairs the broad phase does not report are provably apart by at least the clearance.
3. **Narrow phase.**  On candidate blocks the exact signed distance of the two rectangles is
   computed at every sample (closed-form, :mod:`ccr.verify.footprint`, cross-checked against
   fcl's distance in the tests).  Between two samples the distance cannot dip below
   ``(f(ta) + f(tb) - delta) / 2`` (both robots' bounds added); intervals where that lower
   bound is under the clearance are bisected with ``state_at`` until a contact is found or the
   bound proves the interval clear (down to :data:`LENGTH_TOLERANCE`).
4. **Episodes.**  Maximal runs of contact become one diagnostic each; both ends are refined by
   repeated 16-section on ``state_at`` to a few microseconds.

Stage edges are checked the same way without a broad phase: a rectangle leaves a half-plane
exactly when one of its corners does, so the margin ``min over corners and edges`` is exact.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ccr.diagnostics import Diagnostic, SrcLoc, error, warning
from ccr.ir import ForbiddenArea, heading_difference
from ccr.schedule import Plan, RobotPlan, evaluate_robot, sample_times
from ccr.verify.footprint import (
    FloatArray,
    footprint_corners,
    footprint_radius,
    rect_signed_distance,
)

__all__ = [
    "BLOCK_SAMPLES",
    "LENGTH_TOLERANCE",
    "Episode",
    "RobotMotion",
    "check_geometry",
    "find_episodes",
    "swept_overlaps",
]

#: Samples per broad-phase block (0.5 s at the default 20 ms step).
BLOCK_SAMPLES = 25
#: Contacts shallower than this (m) may be missed between samples; nothing deeper is.
LENGTH_TOLERANCE = 1e-5
#: Numerical slack (m): exactly touching (distance == clearance) is not a contact.
_EPS = 1e-9
#: Rounds of 16-section when refining an episode boundary: a sample step / 16**3.
_REFINE_ROUNDS = 3
_SECTIONS = 16
#: Upper bound on the bisection frontier, so a pathological exact graze stays bounded.
_MAX_FRONTIER = 200_000

DistanceFn = Callable[[FloatArray], FloatArray]
BoundFn = Callable[[FloatArray, FloatArray], FloatArray]


class RobotMotion:
    """One robot's trajectory prepared for verification: states, footprints and motion bounds.

    ``delta_between(ta, tb)`` bounds how far any point of the footprint (inflated by
    ``clearance``) moves between show times ``ta <= tb``; ``corners_at(times)`` gives the exact
    footprint corners (n, 4, 2) at arbitrary times.  Shared with timing verification.
    """

    def __init__(self, rp: RobotPlan, grid: FloatArray, clearance: float = 0.0) -> None:
        self.plan = rp
        self.name = rp.name
        self.rtype = rp.decl.type
        self.grid = grid
        self.radius = footprint_radius(self.rtype, clearance)
        segs = rp.segments
        self.t_starts = np.array([ps.t_start for ps in segs], dtype=np.float64)
        self._seg_k = np.zeros(len(segs))
        self._s_start = np.zeros(len(segs))
        prev = rp.decl.initial_pose
        travelled = 0.0
        for j, ps in enumerate(segs):
            path = ps.motion.path
            if path is None:
                start = end = ps.segment.end_pose
                length = 0.0
            else:
                start = path.start
                end = path.end_pose()
                length = float(ps.motion.profile.s[-1])
                self._seg_k[j] = max((max(abs(p.k_start), abs(p.k_end)) for p in path.pieces), default=0.0)
            # A pose jump between segments (never expected) still counts as motion, so the
            # bound stays sound whatever lowering produced.
            jump = math.hypot(start.x - prev.x, start.y - prev.y)
            jump += self.radius * math.radians(abs(heading_difference(prev.heading, start.heading)))
            travelled += jump / (1.0 + self.radius * max(self._seg_k[j], 0.0))
            self._s_start[j] = travelled
            travelled += length
            prev = end
        self.k_max = float(self._seg_k.max()) if len(segs) else 0.0
        smp = rp.samples
        if smp.t.shape == grid.shape and np.allclose(smp.t, grid, atol=1e-12):
            x, y, h = smp.x, smp.y, smp.heading
        else:
            st = rp.state_at(grid)
            x, y, h = st.x, st.y, st.heading
        self.x, self.y, self.heading = x, y, h
        self.corners = footprint_corners(self.rtype, x, y, h)
        self.delta = self.delta_between(grid[:-1], grid[1:])

    def state(self, times: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Exact (x, y, heading) at ``times``: ``state_at`` restricted to the segments involved."""
        times = np.asarray(times, dtype=np.float64)
        decl = self.plan.decl
        if times.size == 0:
            return times.copy(), times.copy(), times.copy()
        i0 = int(np.searchsorted(self.t_starts, times.min(), side="right")) - 1
        i1 = int(np.searchsorted(self.t_starts, times.max(), side="right")) - 1
        if i1 < 0:
            p = decl.initial_pose
            n = times.shape[0]
            return np.full(n, p.x), np.full(n, p.y), np.full(n, p.heading)
        st = evaluate_robot(decl, self.plan.segments[max(i0, 0) : i1 + 1], times)
        return st.x, st.y, st.heading

    def corners_at(self, times: FloatArray, clearance: float = 0.0) -> FloatArray:
        """Footprint corners (n, 4, 2) at arbitrary show times."""
        x, y, h = self.state(times)
        return footprint_corners(self.rtype, x, y, h, clearance)

    def arc_at(self, times: FloatArray) -> FloatArray:
        """Distance travelled since the show began (m, non-decreasing) at ``times``."""
        times = np.asarray(times, dtype=np.float64)
        out = np.zeros(times.shape)
        j = np.searchsorted(self.t_starts, times, side="right") - 1
        for seg in np.unique(j):
            if seg < 0:
                continue
            mask = j == seg
            ps = self.plan.segments[int(seg)]
            s_local, _ = ps.motion.profile.at(times[mask] - ps.t_start)
            out[mask] = self._s_start[seg] + (s_local if ps.motion.path is not None else 0.0)
        return out

    def delta_between(self, ta: FloatArray, tb: FloatArray) -> FloatArray:
        """Bound (m) on how far any footprint point moves between ``ta`` and ``tb`` (elementwise)."""
        ta = np.asarray(ta, dtype=np.float64)
        tb = np.asarray(tb, dtype=np.float64)
        ds = self.arc_at(tb) - self.arc_at(ta)
        ja = np.searchsorted(self.t_starts, ta, side="right") - 1
        jb = np.searchsorted(self.t_starts, tb, side="right") - 1
        k = np.where(ja == jb, self._seg_k[np.clip(jb, 0, None)] if len(self._seg_k) else 0.0, self.k_max)
        out: FloatArray = np.abs(ds) * (1.0 + self.radius * k)
        return out


@dataclass(frozen=True, slots=True)
class Episode:
    """A maximal time window where a distance stayed below its threshold.

    ``extreme`` is the smallest distance seen (negative: minus the deepest penetration), at
    ``t_extreme``.
    """

    t_start: float
    t_end: float
    extreme: float
    t_extreme: float


def _refine(
    tl: FloatArray,
    tr: FloatArray,
    left_state: npt.NDArray[np.bool_],
    inside: Callable[[FloatArray], tuple[FloatArray, npt.NDArray[np.bool_]]],
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Narrow brackets [tl, tr] where ``inside`` changes from ``left_state`` (vectorised).

    Returns the new brackets plus every evaluated (time, value) for the episode extremes.
    """
    seen_t: list[FloatArray] = []
    seen_f: list[FloatArray] = []
    frac = np.linspace(0.0, 1.0, _SECTIONS + 1)[1:-1]
    for _ in range(_REFINE_ROUNDS):
        if tl.size == 0:
            break
        pts = tl[:, None] + (tr - tl)[:, None] * frac[None, :]
        vals, states = inside(pts.ravel())
        states = states.reshape(pts.shape)
        seen_t.append(pts.ravel())
        seen_f.append(vals)
        changed = states != left_state[:, None]
        has = changed.any(axis=1)
        first = np.where(has, changed.argmax(axis=1), len(frac))
        ext = np.concatenate([tl[:, None], pts, tr[:, None]], axis=1)
        rows = np.arange(tl.size)
        new_tr = ext[rows, first + 1]
        new_tl = ext[rows, first]
        tl, tr = new_tl, new_tr
    cat_t = np.concatenate(seen_t) if seen_t else np.zeros(0)
    cat_f = np.concatenate(seen_f) if seen_f else np.zeros(0)
    return tl, tr, cat_t, cat_f


def find_episodes(
    t: FloatArray,
    f: FloatArray,
    delta: FloatArray,
    f_at: DistanceFn,
    delta_between: BoundFn,
    threshold: float,
) -> list[Episode]:
    """Maximal windows where ``f < threshold``, for a 1-Lipschitz-in-motion ``f``.

    ``t``/``f``: a contiguous run of sample times and exact values; ``delta[i]`` bounds the
    change of ``f`` over ``[t[i], t[i+1]]``; ``f_at`` evaluates exactly, ``delta_between`` bounds
    the change over arbitrary windows.  No contact deeper than :data:`LENGTH_TOLERANCE` between
    the samples is missed.
    """
    thr = threshold - _EPS
    contact = f < thr
    extra_t: list[FloatArray] = []
    extra_f: list[FloatArray] = []
    # Hidden contacts: both ends clear but the motion bound cannot rule out a dip between them.
    lb = 0.5 * (f[:-1] + f[1:] - delta)
    cand = ~contact[:-1] & ~contact[1:] & (lb < thr)
    ta, tb = t[:-1][cand], t[1:][cand]
    fa, fb = f[:-1][cand], f[1:][cand]
    found_any = False
    while ta.size:
        mid = 0.5 * (ta + tb)
        fm = f_at(mid)
        extra_t.append(mid)
        extra_f.append(fm)
        hit = fm < thr
        found_any = found_any or bool(hit.any())
        keep = ~hit
        ta, tb, fa, fb, mid, fm = ta[keep], tb[keep], fa[keep], fb[keep], mid[keep], fm[keep]
        lt = np.concatenate([ta, mid])
        rt = np.concatenate([mid, tb])
        lf = np.concatenate([fa, fm])
        rf = np.concatenate([fm, fb])
        d = delta_between(lt, rt)
        go = (0.5 * (lf + rf - d) < thr) & (d > LENGTH_TOLERANCE)
        ta, tb, fa, fb = lt[go], rt[go], lf[go], rf[go]
        if ta.size > _MAX_FRONTIER:
            # A graze at exactly the threshold along a long stretch: report it rather than
            # spend unbounded time (conservative).
            extra_t.append(ta)
            extra_f.append(np.full(ta.shape, thr - LENGTH_TOLERANCE))
            break
    if not contact.any() and not found_any:
        return []
    all_t = np.concatenate([t, *extra_t])
    all_f = np.concatenate([f, *extra_f])
    order = np.argsort(all_t, kind="stable")
    all_t, all_f = all_t[order], all_f[order]
    inside = all_f < thr
    if not inside.any():
        return []
    # Runs of consecutive contact points.
    edges = np.diff(np.concatenate([[False], inside, [False]]).astype(np.int8))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1

    def evaluate(times: FloatArray) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
        vals = f_at(times)
        return vals, vals < thr

    # Left boundaries: from the clear point before the run to its first contact point.
    has_left = starts > 0
    l_tl = all_t[starts[has_left] - 1]
    l_tr = all_t[starts[has_left]]
    l_tl, l_tr, lt_seen, lf_seen = _refine(l_tl, l_tr, np.zeros(l_tl.shape, dtype=bool), evaluate)
    has_right = ends < all_t.size - 1
    r_tl = all_t[ends[has_right]]
    r_tr = all_t[ends[has_right] + 1]
    r_tl, r_tr, rt_seen, rf_seen = _refine(r_tl, r_tr, np.ones(r_tl.shape, dtype=bool), evaluate)
    t_start = all_t[starts].copy()
    t_start[has_left] = 0.5 * (l_tl + l_tr)
    t_end = all_t[ends].copy()
    t_end[has_right] = 0.5 * (r_tl + r_tr)
    seen_t = np.concatenate([all_t, lt_seen, rt_seen])
    seen_f = np.concatenate([all_f, lf_seen, rf_seen])
    out: list[Episode] = []
    for a, b in zip(t_start, t_end, strict=True):
        m = (seen_t >= a) & (seen_t <= b) & (seen_f < thr)
        if m.any():
            idx = np.flatnonzero(m)[np.argmin(seen_f[m])]
            out.append(Episode(float(a), float(b), float(seen_f[idx]), float(seen_t[idx])))
        else:
            out.append(Episode(float(a), float(b), float(threshold), float(a)))
    return out


# --- Broad phase --------------------------------------------------------------------------


def _block_boxes(motion: RobotMotion, block: int, grow: float) -> FloatArray:
    """Per block: (xmin, ymin, xmax, ymax) of the swept footprint, grown by ``grow`` (m)."""
    c = motion.corners
    n = c.shape[0]
    lo = c.min(axis=1)
    hi = c.max(axis=1)
    starts = np.arange(0, max(n - 1, 1), block)
    nxt = np.minimum(starts + block, n - 1)
    bmin = np.minimum(np.minimum.reduceat(lo, starts, axis=0), lo[nxt])
    bmax = np.maximum(np.maximum.reduceat(hi, starts, axis=0), hi[nxt])
    dmax = np.maximum.reduceat(motion.delta, starts) if n > 1 else np.zeros(starts.shape)
    g = (dmax + grow)[:, None]
    out: FloatArray = np.concatenate([bmin - g, bmax + g], axis=1)
    return out


def _box_object(box: FloatArray | Sequence[float], z0: float, z1: float) -> tuple[Any, Any]:
    import fcl

    xmin, ymin, xmax, ymax = (float(v) for v in box)
    geom = fcl.Box(max(xmax - xmin, 1e-9), max(ymax - ymin, 1e-9), max(z1 - z0, 1e-9))
    centre = np.array([(xmin + xmax) / 2.0, (ymin + ymax) / 2.0, (z0 + z1) / 2.0])
    return geom, fcl.CollisionObject(geom, fcl.Transform(centre))


def _broadphase_pairs(objects: list[tuple[Any, Any]], managers: int = 1, split: int = 0) -> list[tuple[int, int]]:
    """Index pairs of overlapping boxes: all pairs (one manager) or across two groups."""
    import fcl

    ids = {id(geom): i for i, (geom, _) in enumerate(objects)}
    request = fcl.CollisionRequest(num_max_contacts=10**9, enable_contact=False)
    data = fcl.CollisionData(request=request)
    if managers == 1:
        mgr = fcl.DynamicAABBTreeCollisionManager()
        mgr.registerObjects([o for _, o in objects])
        mgr.setup()
        mgr.collide(data, fcl.defaultCollisionCallback)
    else:
        ma = fcl.DynamicAABBTreeCollisionManager()
        mb = fcl.DynamicAABBTreeCollisionManager()
        ma.registerObjects([o for _, o in objects[:split]])
        mb.registerObjects([o for _, o in objects[split:]])
        ma.setup()
        mb.setup()
        ma.collide(mb, data, fcl.defaultCollisionCallback)
    pairs = set()
    for contact in data.result.contacts:
        i, j = ids[id(contact.o1)], ids[id(contact.o2)]
        pairs.add((min(i, j), max(i, j)))
    return sorted(pairs)


def _runs(blocks: Sequence[int]) -> list[tuple[int, int]]:
    """Contiguous runs (first, last) of sorted block indices."""
    out: list[tuple[int, int]] = []
    for b in sorted(set(blocks)):
        if out and out[-1][1] == b - 1:
            out[-1] = (out[-1][0], b)
        else:
            out.append((b, b))
    return out


# --- Diagnostics --------------------------------------------------------------------------


def _activity(rp: RobotPlan, t: float) -> tuple[str, SrcLoc | None]:
    """What ``rp`` is doing at ``t``: ``"moveTo at show.py:31"`` and the location."""
    ps = rp.segment_at(t)
    if ps is None:
        finished = [p for p in rp.segments if p.t_end <= t]
        if not finished:
            return "at its initial pose", rp.decl.initial_src
        last = finished[-1]
        # Between two segments the robot stands at a barrier, or has ended its part.
        state = "after its last instruction" if last is rp.segments[-1] else "waiting at a synchronize"
        src = last.segment.src
        return (f"{state}, after {last.segment.kind} at {src}" if src else state), src
    src = ps.segment.src
    return (f"{ps.segment.kind} at {src}" if src else ps.segment.kind), src


def _cm(metres: float) -> str:
    return f"{metres * 100.0:.1f} cm"


def _area_corners(area: ForbiddenArea) -> FloatArray:
    x0, y0, x1, y1 = area.bounds
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def _plan_grid(plan: Plan) -> FloatArray:
    if plan.robots:
        t = plan.robots[0].samples.t
        if all(rp.samples.t.shape == t.shape for rp in plan.robots) and t.size:
            return np.asarray(t, dtype=np.float64)
    return sample_times(plan.duration, plan.dt)


def _pair_diagnostic(a: RobotMotion, b: RobotMotion, ep: Episode, clearance: float) -> Diagnostic:
    act_a, src_a = _activity(a.plan, ep.t_start)
    act_b, src_b = _activity(b.plan, ep.t_start)
    window = f"from {ep.t_start:.2f} s to {ep.t_end:.2f} s"
    who = f"({a.name}: {act_a}, {b.name}: {act_b})"
    if ep.extreme < 0.0:
        msg = f"{a.name} and {b.name} touch {window} {who}; deepest overlap {_cm(-ep.extreme)}"
    else:
        msg = (
            f"{a.name} and {b.name} come closer than the {_cm(clearance)} clearance {window} "
            f"{who}; closest {_cm(ep.extreme)}"
        )
    srcs = [s for s in (src_a, src_b) if s is not None]
    return error("collision", msg, srcs, (a.name, b.name), ep.t_start, ep.t_end)


def _area_diagnostic(m: RobotMotion, area: ForbiddenArea, ep: Episode, clearance: float) -> Diagnostic:
    act, src = _activity(m.plan, ep.t_start)
    window = f"from {ep.t_start:.2f} s to {ep.t_end:.2f} s"
    if ep.extreme < 0.0:
        msg = f'{m.name} is inside "{area.name}" {window} ({act}); up to {_cm(-ep.extreme)} deep'
    else:
        msg = (
            f'{m.name} comes closer than the {_cm(clearance)} clearance to "{area.name}" '
            f"{window} ({act}); closest {_cm(ep.extreme)}"
        )
    srcs = [s for s in (src, area.src) if s is not None]
    return warning("forbidden-area", msg, srcs, (m.name,), ep.t_start, ep.t_end)


def _edge_diagnostic(m: RobotMotion, ep: Episode, clearance: float) -> Diagnostic:
    act, src = _activity(m.plan, ep.t_start)
    window = f"from {ep.t_start:.2f} s to {ep.t_end:.2f} s"
    margin = f" (with {_cm(clearance)} clearance)" if clearance > 0.0 else ""
    msg = f"{m.name} is outside the stage{margin} {window} ({act}); up to {_cm(-ep.extreme)} beyond the edge"
    return warning("outside-scene", msg, [src] if src else None, (m.name,), ep.t_start, ep.t_end)


def _edge_margin(corners: FloatArray, width: float, depth: float) -> FloatArray:
    """How far the footprint stays inside the stage (m); negative when a corner is outside."""
    px, py = corners[..., 0], corners[..., 1]
    m = np.minimum(np.minimum(px + width / 2.0, width / 2.0 - px), np.minimum(py, depth - py))
    out: FloatArray = m.min(axis=-1)
    return out


def check_geometry(plan: Plan, clearance: float = 0.0) -> list[Diagnostic]:
    """Every collision, forbidden-area entry and stage exit of the plan, one per episode.

    ``clearance`` (m) is the gap that must remain between a robot's footprint and anything else:
    two robots closer than ``clearance`` are a ``collision`` (error); a footprint closer than
    ``clearance`` to a forbidden area is ``forbidden-area`` and one within ``clearance`` of the
    stage edge (or beyond it) is ``outside-scene`` (warnings: robots enter through doors).
    Diagnostics come sorted by start time.
    """
    if clearance < 0.0:
        raise ValueError("clearance must be >= 0")
    grid = _plan_grid(plan)
    motions = [RobotMotion(rp, grid, clearance) for rp in plan.robots]
    diags: list[Diagnostic] = []
    scene = plan.scene

    # Stage edges: exact corner margins at every sample, refined between them.
    for m in motions:

        def margin_at(times: FloatArray, m: RobotMotion = m) -> FloatArray:
            return _edge_margin(m.corners_at(times, clearance), scene.width, scene.depth)

        inflated = footprint_corners(m.rtype, m.x, m.y, m.heading, clearance)
        f = _edge_margin(inflated, scene.width, scene.depth)
        for ep in find_episodes(grid, f, m.delta, margin_at, m.delta_between, 0.0):
            diags.append(_edge_diagnostic(m, ep, clearance))

    # Broad phase over space-time boxes: robots' blocks and the forbidden areas.
    block = BLOCK_SAMPLES
    objects: list[tuple[Any, Any]] = []
    owner: list[tuple[str, int, int]] = []  # ("robot", robot index, block) / ("area", index, 0)
    n_blocks = 1
    for r, m in enumerate(motions):
        boxes = _block_boxes(m, block, clearance / 2.0 + 1e-9)
        n_blocks = max(n_blocks, boxes.shape[0])
        for k, box in enumerate(boxes):
            objects.append(_box_object(box, k + 0.25, k + 0.75))
            owner.append(("robot", r, k))
    areas = scene.forbidden_areas
    for i, area in enumerate(areas):
        x0, y0, x1, y1 = area.bounds
        g = clearance / 2.0 + 1e-9
        objects.append(_box_object((x0 - g, y0 - g, x1 + g, y1 + g), -1.0, n_blocks + 1.0))
        owner.append(("area", i, 0))
    pair_blocks: dict[tuple[int, int], list[int]] = defaultdict(list)
    area_blocks: dict[tuple[int, int], list[int]] = defaultdict(list)
    for i, j in _broadphase_pairs(objects) if len(objects) > 1 else []:
        (ki, ri, bi), (kj, rj, bj) = owner[i], owner[j]
        if ki == "robot" and kj == "robot":
            if ri != rj and bi == bj:
                pair_blocks[(min(ri, rj), max(ri, rj))].append(bi)
        elif ki == "robot" and kj == "area":
            area_blocks[(ri, rj)].append(bi)
        elif ki == "area" and kj == "robot":
            area_blocks[(rj, ri)].append(bj)

    n = grid.size
    for (ra, rb), blocks in sorted(pair_blocks.items()):
        a, b = motions[ra], motions[rb]

        def dist_at(times: FloatArray, a: RobotMotion = a, b: RobotMotion = b) -> FloatArray:
            return rect_signed_distance(a.corners_at(times), b.corners_at(times))

        def bound(ta: FloatArray, tb: FloatArray, a: RobotMotion = a, b: RobotMotion = b) -> FloatArray:
            return a.delta_between(ta, tb) + b.delta_between(ta, tb)

        for k0, k1 in _runs(blocks):
            s0, s1 = k0 * block, min((k1 + 1) * block, n - 1)
            sl = slice(s0, s1 + 1)
            f = rect_signed_distance(a.corners[sl], b.corners[sl])
            delta = a.delta[s0:s1] + b.delta[s0:s1]
            for ep in find_episodes(grid[sl], f, delta, dist_at, bound, clearance):
                diags.append(_pair_diagnostic(a, b, ep, clearance))

    for (r, ai), blocks in sorted(area_blocks.items()):
        m = motions[r]
        area = areas[ai]
        ac = _area_corners(area)

        def area_dist(times: FloatArray, m: RobotMotion = m, ac: FloatArray = ac) -> FloatArray:
            c = m.corners_at(times)
            return rect_signed_distance(c, np.broadcast_to(ac, c.shape).copy())

        for k0, k1 in _runs(blocks):
            s0, s1 = k0 * block, min((k1 + 1) * block, n - 1)
            sl = slice(s0, s1 + 1)
            c = m.corners[sl]
            f = rect_signed_distance(c, np.broadcast_to(ac, c.shape).copy())
            for ep in find_episodes(grid[sl], f, m.delta[s0:s1], area_dist, m.delta_between, clearance):
                diags.append(_area_diagnostic(m, area, ep, clearance))

    diags.sort(key=lambda d: (d.t_start or 0.0, d.code, d.robots))
    return diags


# --- Swept areas regardless of time (for timing verification) -----------------------------


def swept_overlaps(
    plan: Plan,
    robot_a: str,
    windows_a: Sequence[tuple[float, float]],
    robot_b: str,
    windows_b: Sequence[tuple[float, float]],
    clearance: float = 0.0,
) -> list[tuple[int, int]]:
    """Which windows' swept footprints meet in space, whatever the times.

    ``windows_a`` / ``windows_b`` are lists of show-time windows ``(t0, t1)`` of robots
    ``robot_a`` and ``robot_b``.  The result lists every index pair ``(i, j)`` such that some
    footprint of ``robot_a`` during ``windows_a[i]`` and some footprint of ``robot_b`` during
    ``windows_b[j]`` (at any two times, not necessarily equal) are closer than ``clearance``
    (m; 0 means overlapping), sorted.  It never misses such a pair; it may also report a pair
    whose swept areas come within ``clearance + LENGTH_TOLERANCE`` (1e-5 m) of each other.

    Method: each window is cut into chunks of samples whose swept area is bounded by a box
    (fcl broad phase between the two robots' boxes); candidate chunk pairs are then decided by
    branch and bound on exact footprint distances with the motion bound of
    :class:`RobotMotion`.
    """
    if clearance < 0.0:
        raise ValueError("clearance must be >= 0")
    grid = _plan_grid(plan)
    ma = RobotMotion(plan.robot(robot_a), grid, clearance)
    mb = RobotMotion(plan.robot(robot_b), grid, clearance)
    chunks_a = _window_chunks(ma, windows_a)
    chunks_b = _window_chunks(mb, windows_b)
    if not chunks_a or not chunks_b:
        return []
    objects = [_box_object(ch.box + np.array([-1, -1, 1, 1]) * (clearance / 2.0 + 1e-9), 0, 1) for ch in chunks_a]
    objects += [_box_object(ch.box + np.array([-1, -1, 1, 1]) * (clearance / 2.0 + 1e-9), 0, 1) for ch in chunks_b]
    split = len(chunks_a)
    candidates: dict[tuple[int, int], list[tuple[_Chunk, _Chunk]]] = defaultdict(list)
    for i, j in _broadphase_pairs(objects, managers=2, split=split):
        ca, cb = chunks_a[i], chunks_b[j - split]
        candidates[(ca.window, cb.window)].append((ca, cb))
    found = [key for key, pairs in sorted(candidates.items()) if _chunks_meet(ma, mb, pairs, clearance)]
    return found


@dataclass(frozen=True)
class _Chunk:
    window: int
    times: FloatArray
    corners: FloatArray
    delta: FloatArray
    box: FloatArray


def _window_chunks(m: RobotMotion, windows: Sequence[tuple[float, float]]) -> list[_Chunk]:
    out: list[_Chunk] = []
    step = BLOCK_SAMPLES // 2 or 1
    for w, (wa, wb) in enumerate(windows):
        t0, t1 = float(min(wa, wb)), float(max(wa, wb))
        inner = m.grid[(m.grid > t0) & (m.grid < t1)]
        times = np.concatenate([[t0], inner, [t1]]) if t1 > t0 else np.array([t0])
        corners = m.corners_at(times)
        delta = m.delta_between(times[:-1], times[1:]) if times.size > 1 else np.zeros(0)
        for s0 in range(0, max(times.size - 1, 1), step):
            s1 = min(s0 + step, times.size - 1)
            c = corners[s0 : s1 + 1]
            grow = float(delta[s0:s1].max()) if s1 > s0 else 0.0
            box = np.concatenate([c.min(axis=(0, 1)) - grow, c.max(axis=(0, 1)) + grow])
            out.append(_Chunk(w, times[s0 : s1 + 1], c, delta[s0:s1], box))
    return out


def _chunks_meet(ma: RobotMotion, mb: RobotMotion, pairs: list[tuple[_Chunk, _Chunk]], clearance: float) -> bool:
    """Branch and bound: does any pair of times in some chunk pair bring the footprints close?"""
    thr = clearance - _EPS
    ta0_l: list[FloatArray] = []
    ta1_l: list[FloatArray] = []
    tb0_l: list[FloatArray] = []
    tb1_l: list[FloatArray] = []
    for ca, cb in pairs:
        na, nb = ca.corners.shape[0], cb.corners.shape[0]
        ia, ib = np.meshgrid(np.arange(na), np.arange(nb), indexing="ij")
        d = rect_signed_distance(ca.corners[ia.ravel()], cb.corners[ib.ravel()])
        if (d < thr).any():
            return True
        if na < 2 and nb < 2:
            continue
        # Interval pairs: a's interval p with b's interval q; the bound uses their start points.
        pa = max(na - 1, 1)
        pb = max(nb - 1, 1)
        ga2, gb2 = np.meshgrid(np.arange(pa), np.arange(pb), indexing="ij")
        ga, gb = ga2.ravel(), gb2.ravel()
        ta0 = ca.times[ga]
        ta1 = ca.times[np.minimum(ga + 1, na - 1)]
        tb0 = cb.times[gb]
        tb1 = cb.times[np.minimum(gb + 1, nb - 1)]
        ta0_l.append(ta0)
        ta1_l.append(ta1)
        tb0_l.append(tb0)
        tb1_l.append(tb1)
    if not ta0_l:
        return False
    ta0, ta1 = np.concatenate(ta0_l), np.concatenate(ta1_l)
    tb0, tb1 = np.concatenate(tb0_l), np.concatenate(tb1_l)
    for _ in range(60):
        if ta0.size == 0:
            return False
        # Evaluate at both interval midpoints: the bound from the centre halves the motion term.
        tam, tbm = 0.5 * (ta0 + ta1), 0.5 * (tb0 + tb1)
        d = rect_signed_distance(ma.corners_at(tam), mb.corners_at(tbm))
        if (d < thr).any():
            return True
        da = np.maximum(ma.delta_between(ta0, tam), ma.delta_between(tam, ta1))
        db = np.maximum(mb.delta_between(tb0, tbm), mb.delta_between(tbm, tb1))
        open_ = (d - da - db < thr) & (da + db > LENGTH_TOLERANCE)
        if (~open_ & (d - da - db < thr)).any():
            return True  # tolerance-level: report (conservative)
        ta0, ta1, tb0, tb1, tam, tbm = (v[open_] for v in (ta0, ta1, tb0, tb1, tam, tbm))
        split_a = (ta1 - ta0) > 0.0
        split_b = (tb1 - tb0) > 0.0
        # Four children per open pair (halves of each side that has length).
        na0 = np.concatenate([ta0, np.where(split_a, tam, ta0), ta0, np.where(split_a, tam, ta0)])
        na1 = np.concatenate([np.where(split_a, tam, ta1), ta1, np.where(split_a, tam, ta1), ta1])
        nb0 = np.concatenate([tb0, tb0, np.where(split_b, tbm, tb0), np.where(split_b, tbm, tb0)])
        nb1 = np.concatenate([np.where(split_b, tbm, tb1), np.where(split_b, tbm, tb1), tb1, tb1])
        keys = np.unique(np.stack([na0, na1, nb0, nb1], axis=1), axis=0)
        ta0, ta1, tb0, tb1 = keys[:, 0], keys[:, 1], keys[:, 2], keys[:, 3]
        if ta0.size > _MAX_FRONTIER:
            return True
    return True
