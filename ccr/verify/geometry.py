"""Geometric verification: robot-robot collisions, forbidden areas and stage edges.

Method (see ``docs/verification.md``, section "Geometry"):

1. **Motion bound** (:class:`~ccr.verify.motion.RobotMotion`).  Between two show times
   ``ta < tb`` no point of a robot's footprint moves further than ``delta(ta, tb)``, from the
   distance travelled along the planned paths and the largest curvature in force.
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
   bound proves the interval clear (down to ``episodes.LENGTH_TOLERANCE``).
4. **Episodes** (:mod:`ccr.verify.episodes`, shared with timing verification).  Maximal runs of
   contact become one diagnostic each; both ends are refined by repeated 16-section on
   ``state_at`` to a few microseconds.

Stage edges are checked the same way without a broad phase: a rectangle leaves a half-plane
exactly when one of its corners does, so the margin ``min over corners and edges`` is exact.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence
from typing import Any

import numpy as np

from ccr.diagnostics import Diagnostic, SrcLoc, error, warning
from ccr.ir import ForbiddenArea
from ccr.schedule import Plan, RobotPlan
from ccr.verify.episodes import Episode, find_episodes, pair_episodes
from ccr.verify.footprint import FloatArray, footprint_corners, rect_signed_distance
from ccr.verify.motion import RobotMotion, plan_grid

__all__ = ["BLOCK_SAMPLES", "check_geometry"]

#: Samples per broad-phase block (0.5 s at the default 20 ms step).
BLOCK_SAMPLES = 25

#: Robot-pair and robot-area candidates of the broad phase: the blocks in which they are near.
BlockMap = dict[tuple[int, int], list[int]]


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


def _broadphase_pairs(objects: list[tuple[Any, Any]]) -> list[tuple[int, int]]:
    """Index pairs of overlapping boxes (one fcl manager's self-collision)."""
    import fcl

    ids = {id(geom): i for i, (geom, _) in enumerate(objects)}
    request = fcl.CollisionRequest(num_max_contacts=10**9, enable_contact=False)
    data = fcl.CollisionData(request=request)
    mgr = fcl.DynamicAABBTreeCollisionManager()
    mgr.registerObjects([o for _, o in objects])
    mgr.setup()
    mgr.collide(data, fcl.defaultCollisionCallback)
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


def _edge_diagnostics(plan: Plan, motions: list[RobotMotion], clearance: float) -> list[Diagnostic]:
    """Stage edges: exact corner margins at every sample, refined between them."""
    scene = plan.scene
    out: list[Diagnostic] = []
    for m in motions:

        def margin_at(times: FloatArray, m: RobotMotion = m) -> FloatArray:
            return _edge_margin(m.corners_at(times, clearance), scene.width, scene.depth)

        inflated = footprint_corners(m.rtype, m.x, m.y, m.heading, clearance)
        f = _edge_margin(inflated, scene.width, scene.depth)
        for ep in find_episodes(m.grid, f, m.delta, margin_at, m.delta_between, 0.0):
            out.append(_edge_diagnostic(m, ep, clearance))
    return out


def _broad_phase(
    motions: list[RobotMotion], areas: Sequence[ForbiddenArea], clearance: float
) -> tuple[BlockMap, BlockMap]:
    """Space-time boxes of every robot's blocks and of the forbidden areas, through one fcl
    manager: the blocks in which two robots, or a robot and an area, are near each other."""
    objects: list[tuple[Any, Any]] = []
    owner: list[tuple[str, int, int]] = []  # ("robot", robot index, block) / ("area", index, 0)
    n_blocks = 1
    for r, m in enumerate(motions):
        boxes = _block_boxes(m, BLOCK_SAMPLES, clearance / 2.0 + 1e-9)
        n_blocks = max(n_blocks, boxes.shape[0])
        for k, box in enumerate(boxes):
            objects.append(_box_object(box, k + 0.25, k + 0.75))
            owner.append(("robot", r, k))
    for i, area in enumerate(areas):
        x0, y0, x1, y1 = area.bounds
        g = clearance / 2.0 + 1e-9
        objects.append(_box_object((x0 - g, y0 - g, x1 + g, y1 + g), -1.0, n_blocks + 1.0))
        owner.append(("area", i, 0))
    pair_blocks: BlockMap = defaultdict(list)
    area_blocks: BlockMap = defaultdict(list)
    for i, j in _broadphase_pairs(objects) if len(objects) > 1 else []:
        (ki, ri, bi), (kj, rj, bj) = owner[i], owner[j]
        if ki == "robot" and kj == "robot":
            if ri != rj and bi == bj:
                pair_blocks[(min(ri, rj), max(ri, rj))].append(bi)
        elif ki == "robot" and kj == "area":
            area_blocks[(ri, rj)].append(bi)
        elif ki == "area" and kj == "robot":
            area_blocks[(rj, ri)].append(bj)
    return pair_blocks, area_blocks


def _sample_range(k0: int, k1: int, n: int) -> tuple[int, int]:
    """First and last sample of the blocks ``k0..k1`` of a grid of ``n`` samples."""
    return k0 * BLOCK_SAMPLES, min((k1 + 1) * BLOCK_SAMPLES, n - 1)


def _pair_diagnostics(motions: list[RobotMotion], pair_blocks: BlockMap, clearance: float) -> list[Diagnostic]:
    """Robot-robot contacts on the candidate blocks: one ``collision`` per episode."""
    out: list[Diagnostic] = []
    for (ra, rb), blocks in sorted(pair_blocks.items()):
        a, b = motions[ra], motions[rb]
        for k0, k1 in _runs(blocks):
            s0, s1 = _sample_range(k0, k1, a.grid.size)
            for ep in pair_episodes(a, b, s0, s1, clearance):
                out.append(_pair_diagnostic(a, b, ep, clearance))
    return out


def _area_diagnostics(
    motions: list[RobotMotion], areas: Sequence[ForbiddenArea], area_blocks: BlockMap, clearance: float
) -> list[Diagnostic]:
    """Robot-area contacts on the candidate blocks: one ``forbidden-area`` per episode."""
    out: list[Diagnostic] = []
    for (r, ai), blocks in sorted(area_blocks.items()):
        m = motions[r]
        area = areas[ai]
        ac = _area_corners(area)

        def area_dist(times: FloatArray, m: RobotMotion = m, ac: FloatArray = ac) -> FloatArray:
            c = m.corners_at(times)
            return rect_signed_distance(c, np.broadcast_to(ac, c.shape).copy())

        for k0, k1 in _runs(blocks):
            s0, s1 = _sample_range(k0, k1, m.grid.size)
            sl = slice(s0, s1 + 1)
            c = m.corners[sl]
            f = rect_signed_distance(c, np.broadcast_to(ac, c.shape).copy())
            for ep in find_episodes(m.grid[sl], f, m.delta[s0:s1], area_dist, m.delta_between, clearance):
                out.append(_area_diagnostic(m, area, ep, clearance))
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
    grid = plan_grid(plan)
    motions = [RobotMotion(rp, grid, clearance) for rp in plan.robots]
    areas = plan.scene.forbidden_areas
    pair_blocks, area_blocks = _broad_phase(motions, areas, clearance)
    diags = _edge_diagnostics(plan, motions, clearance)
    diags += _pair_diagnostics(motions, pair_blocks, clearance)
    diags += _area_diagnostics(motions, areas, area_blocks, clearance)
    diags.sort(key=lambda d: (d.t_start or 0.0, d.code, d.robots))
    return diags
