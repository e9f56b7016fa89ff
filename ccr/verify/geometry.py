"""Geometric verification: robot-robot collisions, forbidden areas and stage edges.

Method (see ``docs/verification.md``, section "Geometry"):

1. **Motion bound** (:class:`~ccr.verify.motion.RobotMotion`).  Between two show times
   ``ta < tb`` no point of a robot's footprint moves further than ``delta(ta, tb)``, from the
   distance travelled along the planned paths and the largest curvature in force.
2. **Broad phase (python-fcl).**  Each robot's motion is cut into blocks of samples; each block's
   swept area is bounded by the axis-aligned box of its sampled footprints grown by the block's
   motion bound and half the clearance.  Boxes are stacked in time along z, so boxes that meet
   are near each other *at the same time*; forbidden areas are boxes spanning all of z.  One
   ``DynamicAABBTreeCollisionManager`` holds a box per robot per slice of blocks (their union);
   for the pairs it returns, the blocks' boxes are compared in numpy.  Pairs not reported are
   provably apart by at least the clearance.
3. **Narrow phase.**  On candidate blocks the exact signed distance of the two rectangles is
   computed at every sample where the search can need it (closed-form, :mod:`ccr.verify.footprint`,
   cross-checked against fcl's distance in the tests); elsewhere its lower bound, the
   separating-axis gap, decides the same (:func:`_sample_distances`).  Between two samples the distance cannot dip below
   ``(f(ta) + f(tb) - delta) / 2`` (both robots' bounds added); intervals where that lower
   bound is under the clearance are bisected with ``state_at`` until a contact is found or the
   bound proves the interval clear (down to ``episodes.LENGTH_TOLERANCE``).  The searches of a
   unit of work run in lockstep (:func:`_solve`): each round evaluates all robots for all of
   them in one call (:class:`~ccr.verify.motion.MotionFleet`).  Units run in ``jobs`` processes.
4. **Episodes** (:mod:`ccr.verify.episodes`, shared with timing verification).  Maximal runs of
   contact become one diagnostic each; both ends are refined by repeated 16-section on
   ``state_at`` to a few microseconds.

Stage edges are checked the same way without a broad phase: a rectangle leaves a half-plane
exactly when one of its corners does, so the margin ``min over corners and edges`` is exact.
"""

from __future__ import annotations

import itertools
import multiprocessing
import threading
from collections import defaultdict
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ccr.diagnostics import Diagnostic, SrcLoc, error, warning
from ccr.ir import ForbiddenArea
from ccr.schedule import Plan
from ccr.verify.episodes import Episode, Query, Search, exact_needed, search_episodes, search_threshold
from ccr.verify.footprint import (
    FloatArray,
    footprint_extent,
    rect_distance_apart,
    rect_separation,
    rect_signed_distance,
)
from ccr.verify.motion import MotionFleet, RobotMotion, plan_grid

__all__ = ["BLOCK_SAMPLES", "SLICE_BLOCKS", "check_geometry"]

#: Samples per broad-phase block (0.5 s at the default 20 ms step).
BLOCK_SAMPLES = 25
#: Blocks per box in the fcl tree (4 s at the default step); see :func:`_broad_phase`.
SLICE_BLOCKS = 8

#: Robot-pair and robot-area candidates of the broad phase: the blocks in which they are near.
BlockMap = dict[tuple[int, int], list[int]]


# --- Broad phase --------------------------------------------------------------------------


def _block_boxes(motion: RobotMotion, block: int, grow: float) -> FloatArray:
    """Per block: (xmin, ymin, xmax, ymax) of the swept footprint, grown by ``grow`` (m)."""
    e = motion.extent
    n = e.shape[0]
    lo, hi = e[:, :2], e[:, 2:]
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


def _activity(m: RobotMotion, t: float) -> tuple[str, SrcLoc | None]:
    """What robot ``m`` is doing at ``t``: ``"moveTo at show.py:31"`` and the location."""
    rp = m.plan
    ps = m.segment_at(t)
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
    act_a, src_a = _activity(a, ep.t_start)
    act_b, src_b = _activity(b, ep.t_start)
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
    act, src = _activity(m, ep.t_start)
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
    act, src = _activity(m, ep.t_start)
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


def _extent_margin(extent: FloatArray, width: float, depth: float) -> FloatArray:
    """:func:`_edge_margin` from the footprints' extents (n, 4), equal to it: each term is
    monotone in the corner coordinate, so its minimum over the corners is at the extreme one."""
    m: FloatArray = np.minimum(
        np.minimum(extent[:, 0] + width / 2.0, width / 2.0 - extent[:, 2]),
        np.minimum(extent[:, 1], depth - extent[:, 3]),
    )
    return m


def _overlap(a: FloatArray, b: FloatArray) -> npt.NDArray[np.bool_]:
    """Whether boxes (xmin, ymin, xmax, ymax) overlap or touch, row by row (as fcl decides it)."""
    out: npt.NDArray[np.bool_] = (
        (a[..., 0] <= b[..., 2]) & (b[..., 0] <= a[..., 2]) & (a[..., 1] <= b[..., 3]) & (b[..., 1] <= a[..., 3])
    )
    return out


def _slice_hits(
    slices: FloatArray, area_boxes: FloatArray
) -> tuple[list[tuple[int, int, int]], list[tuple[int, int, int]]]:
    """One fcl manager over per-robot slice boxes (robots, slices, 4) stacked in time along z
    and area boxes spanning every z: (robot, robot, slice) and (robot, area, slice) near pairs."""
    objects: list[tuple[Any, Any]] = []
    owner: list[tuple[int, int]] = []  # (robot, slice), or (-1 - area index, 0)
    for r in range(slices.shape[0]):
        for k, box in enumerate(slices[r]):
            objects.append(_box_object(box, k + 0.25, k + 0.75))
            owner.append((r, k))
    for i, box in enumerate(area_boxes):
        objects.append(_box_object(box, -1.0, slices.shape[1] + 1.0))
        owner.append((-1 - i, 0))
    robot_hits: list[tuple[int, int, int]] = []
    area_hits: list[tuple[int, int, int]] = []
    for i, j in _broadphase_pairs(objects) if len(objects) > 1 else []:
        (ri, ki), (rj, kj) = sorted((owner[i], owner[j]), reverse=True)
        if rj >= 0:
            if ri != rj and ki == kj:
                robot_hits.append((rj, ri, ki))
        elif ri >= 0:
            area_hits.append((ri, -1 - rj, ki))
    return robot_hits, area_hits


def _block_hits(hits: list[tuple[int, int, int]], boxes: FloatArray, others: FloatArray | None) -> BlockMap:
    """The blocks of the slices in ``hits`` whose own boxes meet: robot pairs (``others`` None)
    or a robot and an area (``others`` the area boxes)."""
    out: BlockMap = defaultdict(list)
    if not hits:
        return out
    h = np.array(hits)
    blk = (h[:, 2:3] * SLICE_BLOCKS + np.arange(SLICE_BLOCKS)[None, :]).ravel()
    a_idx = np.repeat(h[:, 0], SLICE_BLOCKS)
    b_idx = np.repeat(h[:, 1], SLICE_BLOCKS)
    real = blk < boxes.shape[1]  # the last slice may be short
    blk, a_idx, b_idx = blk[real], a_idx[real], b_idx[real]
    near = _overlap(boxes[a_idx, blk], boxes[b_idx, blk] if others is None else others[b_idx])
    for a, b, k in zip(a_idx[near].tolist(), b_idx[near].tolist(), blk[near].tolist(), strict=True):
        out[(a, b)].append(k)
    return out


def _broad_phase(
    motions: list[RobotMotion], areas: Sequence[ForbiddenArea], clearance: float
) -> tuple[BlockMap, BlockMap]:
    """The blocks in which two robots, or a robot and an area, are near each other.

    Two levels: one fcl manager holds a box per robot per slice of :data:`SLICE_BLOCKS` blocks
    (the union of its blocks' boxes, stacked in time along z) and the forbidden areas (spanning
    every z); for the pairs it returns, the blocks' own boxes are compared directly.  The
    result is that of one manager holding every block's box, with a tree a slice's length smaller.
    """
    if not motions:
        return {}, {}
    g = clearance / 2.0 + 1e-9
    boxes = np.stack([_block_boxes(m, BLOCK_SAMPLES, g) for m in motions])  # (robots, blocks, 4)
    first = np.arange(0, boxes.shape[1], SLICE_BLOCKS)
    slices = np.concatenate(
        [np.minimum.reduceat(boxes[:, :, :2], first, axis=1), np.maximum.reduceat(boxes[:, :, 2:], first, axis=1)],
        axis=2,
    )
    area_boxes = np.array([[a.bounds[0] - g, a.bounds[1] - g, a.bounds[2] + g, a.bounds[3] + g] for a in areas])
    robot_hits, area_hits = _slice_hits(slices, area_boxes.reshape(-1, 4))
    return _block_hits(robot_hits, boxes, None), _block_hits(area_hits, boxes, area_boxes)


def _sample_range(k0: int, k1: int, n: int) -> tuple[int, int]:
    """First and last sample of the blocks ``k0..k1`` of a grid of ``n`` samples."""
    return k0 * BLOCK_SAMPLES, min((k1 + 1) * BLOCK_SAMPLES, n - 1)


# --- Narrow phase: many episode searches in lockstep ----------------------------------------


@dataclass(frozen=True, slots=True)
class _Problem:
    """One episode search: a robot pair on a run of candidate samples (``kind == "pair"``, ``other``
    the second robot), a robot and a forbidden area (``"area"``, ``other`` the area), or a robot
    and the stage edges over the whole show (``"edge"``)."""

    kind: str
    robot: int
    other: int
    s0: int
    s1: int


@dataclass(frozen=True)
class _Context:
    """What every search reads: the robots' motions, the areas' corners, the stage and clearance."""

    motions: list[RobotMotion]
    fleet: MotionFleet
    area_corners: list[FloatArray]
    width: float
    depth: float
    clearance: float


class _Gather:
    """Arguments to evaluate for many robots, concatenated into one fleet-wide call and split back."""

    def __init__(self) -> None:
        self.robots: list[int] = []
        self.sizes: list[int] = []
        self.parts: list[tuple[npt.NDArray[Any], ...]] = []
        self.results: list[FloatArray] = []

    def add(self, robot: int, *arrays: npt.NDArray[Any]) -> int:
        """Ask for ``robot`` at ``arrays`` (equally long); the handle finds the answer in :meth:`get`."""
        self.robots.append(robot)
        self.sizes.append(arrays[0].shape[0])
        self.parts.append(arrays)
        return len(self.parts) - 1

    def run(self, evaluate: Callable[..., FloatArray]) -> None:
        """Evaluate every ask at once with ``evaluate(robots, *arrays)`` (elementwise: each answer
        is the one a call for its robot alone gives)."""
        if not self.parts:
            return
        columns = [np.concatenate(column) for column in zip(*self.parts, strict=True)]
        robots = np.repeat(np.array(self.robots, dtype=np.intp), self.sizes)
        self.results = _cut(evaluate(robots, *columns), self.sizes)

    def get(self, handle: int) -> FloatArray:
        """The answer to one :meth:`add`."""
        return self.results[handle]


def _cut(values: FloatArray, sizes: list[int]) -> list[FloatArray]:
    """``values`` cut into consecutive pieces of ``sizes`` (views, as ``np.split`` gives them,
    without its per-piece overhead)."""
    ends = list(itertools.accumulate(sizes))
    return [values[a:b] for a, b in zip([0, *ends[:-1]], ends, strict=True)]


def _split(values: FloatArray, parts: Sequence[FloatArray]) -> list[FloatArray]:
    """``values`` cut into pieces as long as ``parts``."""
    return _cut(values, [p.shape[0] for p in parts])


_NO_INTERVAL = np.full(1, -np.inf)


def _sample_distances(ca: list[FloatArray], cb: list[FloatArray], deltas: list[FloatArray], thr: float) -> FloatArray:
    """The distances a search of robot-robot or robot-area samples starts from, every search's
    samples (corners ``ca`` and ``cb``, motion bounds ``deltas``) laid end to end: the exact
    distance where the search at ``thr`` can need it (:func:`~ccr.verify.episodes.exact_needed`),
    else the separating-axis gap.

    Most candidate samples of a crowded stage are apart by centimetres, where a search only
    asks whether the distance clears the threshold, and a gap that clears it answers the same;
    the vertex-to-edge distances (most of an exact distance's cost) are computed only where the
    answer could differ, so every search's episodes are those of the exact distances.
    """
    a, b = np.concatenate(ca), np.concatenate(cb)
    sep = rect_separation(a, b)
    # The interval between two searches' samples is never examined (-inf: never near).
    delta = np.concatenate([part for d in deltas for part in (d, _NO_INTERVAL)][:-1])
    need, _ = exact_needed(sep, delta, thr)
    idx = np.flatnonzero(need)
    out: FloatArray = sep.copy()
    if idx.size:
        out[idx] = rect_distance_apart(a[idx], b[idx])
    return out


def _initial_values(ctx: _Context, problems: Sequence[_Problem]) -> list[tuple[FloatArray, FloatArray, FloatArray]]:
    """Per problem: its sample times, its values there (exact where its search can need it, see
    :func:`_sample_distances`) and the motion bounds between them."""
    out: list[tuple[FloatArray, FloatArray, FloatArray]] = []
    # The corners of every candidate range, one footprint evaluation per robot (elementwise,
    # so the same values as the whole grid's corners sliced).
    corners = _Gather()
    asks: list[tuple[int, int, int | None]] = []
    for i, pb in enumerate(problems):
        m = ctx.motions[pb.robot]
        sl = slice(pb.s0, pb.s1 + 1)
        if pb.kind == "edge":
            # Without a clearance the inflated footprint is the footprint the motion holds.
            extent = (
                m.extent[sl]
                if ctx.clearance == 0.0
                else footprint_extent(m.rtype, m.x[sl], m.y[sl], m.heading[sl], ctx.clearance)
            )
            f = _extent_margin(extent, ctx.width, ctx.depth)
            out.append((m.grid[sl], f, m.delta[pb.s0 : pb.s1]))
            continue
        samples = np.arange(pb.s0, pb.s1 + 1)
        if pb.kind == "pair":
            o = ctx.motions[pb.other]
            asks.append((i, corners.add(pb.robot, samples), corners.add(pb.other, samples)))
            delta = m.delta[pb.s0 : pb.s1] + o.delta[pb.s0 : pb.s1]
        else:
            asks.append((i, corners.add(pb.robot, samples), None))
            delta = m.delta[pb.s0 : pb.s1]
        out.append((m.grid[sl], np.zeros(0), delta))
    if asks:
        corners.run(ctx.fleet.corners_of)
        ca = [corners.get(a) for _, a, _ in asks]
        cb = [
            corners.get(b) if b is not None else np.broadcast_to(ctx.area_corners[problems[i].other], c.shape)
            for (i, _, b), c in zip(asks, ca, strict=True)
        ]
        dist = _sample_distances(ca, cb, [out[i][2] for i, _, _ in asks], search_threshold(ctx.clearance))
        for (i, _, _), f in zip(asks, _split(dist, ca), strict=True):
            t, _, delta = out[i]
            out[i] = (t, f, delta)
    return out


def _answer_round(ctx: _Context, problems: Sequence[_Problem], queries: dict[int, Query]) -> dict[int, FloatArray]:
    """Answer one query of each running search, with one fleet-wide evaluation per kind.

    Each answer is computed elementwise exactly as a search on its own computes it
    (``rect_signed_distance`` of both robots' corners, the sum of their motion bounds, ...), so
    batching changes no result beyond the last bits of the path evaluation of clothoids.
    """
    plain, inflated, bounds = _Gather(), _Gather(), _Gather()
    asks: dict[int, list[int]] = {}
    for i, (ta, tb) in queries.items():
        pb = problems[i]
        robots = (pb.robot, pb.other) if pb.kind == "pair" else (pb.robot,)
        if tb is not None:
            asks[i] = [bounds.add(r, ta, tb) for r in robots]
        elif pb.kind == "edge":
            asks[i] = [inflated.add(pb.robot, ta)]
        else:
            asks[i] = [plain.add(r, ta) for r in robots]
    fleet = ctx.fleet
    plain.run(fleet.corners_at)
    inflated.run(lambda r, t: fleet.corners_at(r, t, ctx.clearance))
    bounds.run(fleet.delta_between)
    answers: dict[int, FloatArray] = {}
    near: list[tuple[int, FloatArray, FloatArray]] = []
    edges: list[tuple[int, FloatArray]] = []
    for i, handles in asks.items():
        pb = problems[i]
        if queries[i][1] is not None:
            # A pair's bound is the sum of both robots' bounds, added in the same order as alone.
            d = bounds.get(handles[0])
            answers[i] = d + bounds.get(handles[1]) if len(handles) == 2 else d
        elif pb.kind == "edge":
            edges.append((i, inflated.get(handles[0])))
        elif pb.kind == "pair":
            near.append((i, plain.get(handles[0]), plain.get(handles[1])))
        else:
            c = plain.get(handles[0])
            near.append((i, c, np.broadcast_to(ctx.area_corners[pb.other], c.shape)))
    if near:
        ca = [c for _, c, _ in near]
        dist = rect_signed_distance(np.concatenate(ca), np.concatenate([c for _, _, c in near]))
        answers.update(zip([i for i, _, _ in near], _split(dist, ca), strict=True))
    if edges:
        cs = [c for _, c in edges]
        margin = _edge_margin(np.concatenate(cs), ctx.width, ctx.depth)
        answers.update(zip([i for i, _ in edges], _split(margin, cs), strict=True))
    return answers


def _solve(ctx: _Context, problems: Sequence[_Problem]) -> list[list[Episode]]:
    """The episodes of every problem: all searches advance together, one round at a time."""
    threshold = {"pair": ctx.clearance, "area": ctx.clearance, "edge": 0.0}
    searches: dict[int, Search] = {}
    queries: dict[int, Query] = {}
    results: list[list[Episode]] = [[] for _ in problems]
    for i, (t, f, delta) in enumerate(_initial_values(ctx, problems)):
        search = search_episodes(t, f, delta, threshold[problems[i].kind])
        try:
            queries[i] = next(search)
            searches[i] = search
        except StopIteration as stop:
            results[i] = stop.value
    while queries:
        answers = _answer_round(ctx, problems, queries)
        queries = {}
        for i, answer in answers.items():
            try:
                queries[i] = searches[i].send(answer)
            except StopIteration as stop:
                results[i] = stop.value
                del searches[i]
    return results


#: A unit of narrow-phase work: about this many candidate samples (or problems) whose searches
#: advance together.  Units depend on the plan only, never on ``jobs``, so a parallel run
#: evaluates exactly what a serial one does, in the same batches.
UNIT_SAMPLES = 100_000
UNIT_PROBLEMS = 400


def _problems(motions: list[RobotMotion], pair_blocks: BlockMap, area_blocks: BlockMap) -> list[_Problem]:
    """Every search, in the order the diagnostics are listed before sorting: stage edges per
    robot, robot pairs, robots and areas."""
    n = motions[0].grid.size if motions else 0
    out = [_Problem("edge", r, -1, 0, n - 1) for r in range(len(motions))]
    for kind, blocks_of in (("pair", pair_blocks), ("area", area_blocks)):
        for (r, other), blocks in sorted(blocks_of.items()):
            for k0, k1 in _runs(blocks):
                s0, s1 = _sample_range(k0, k1, n)
                out.append(_Problem(kind, r, other, s0, s1))
    return out


def _units(problems: Sequence[_Problem]) -> list[list[_Problem]]:
    """``problems`` cut into consecutive units of work (see :data:`UNIT_SAMPLES`)."""
    units: list[list[_Problem]] = []
    size = 0
    for pb in problems:
        if not units or size >= UNIT_SAMPLES or len(units[-1]) >= UNIT_PROBLEMS:
            units.append([])
            size = 0
        units[-1].append(pb)
        # A stage-edge search runs over the whole show but is cheap per sample (one vectorised
        # margin, rarely a bisection): it weighs a sixteenth.
        size += (pb.s1 - pb.s0 + 1) // (16 if pb.kind == "edge" else 1)
    return units


_worker_context: _Context | None = None


def _init_worker(ctx: _Context) -> None:
    global _worker_context
    _worker_context = ctx


def _solve_in_worker(unit: list[_Problem]) -> list[list[Episode]]:
    assert _worker_context is not None, "the pool's initializer sets the context"
    return _solve(_worker_context, unit)


def _solve_units(ctx: _Context, units: list[list[_Problem]], jobs: int) -> list[list[Episode]]:
    """Solve every unit, in ``jobs`` processes when that is more than one and there is work to share."""
    if jobs <= 1 or len(units) <= 1 or multiprocessing.current_process().daemon:
        # A daemonic process (one that may be killed with its parent) cannot start workers.
        return [eps for unit in units for eps in _solve(ctx, unit)]
    # fork shares the motions with the workers without copying them; with other threads
    # running fork is unsafe, so spawn then (the context is pickled once per worker).
    forkable = "fork" in multiprocessing.get_all_start_methods() and threading.active_count() == 1
    mp_context = multiprocessing.get_context("fork" if forkable else "spawn")
    with ProcessPoolExecutor(min(jobs, len(units)), mp_context, _init_worker, (ctx,)) as pool:
        solved = list(pool.map(_solve_in_worker, units))
    return [eps for unit in solved for eps in unit]


def check_geometry(plan: Plan, clearance: float = 0.0, jobs: int = 1) -> list[Diagnostic]:
    """Every collision, forbidden-area entry and stage exit of the plan, one per episode.

    ``clearance`` (m) is the gap that must remain between a robot's footprint and anything else:
    two robots closer than ``clearance`` are a ``collision`` (error); a footprint closer than
    ``clearance`` to a forbidden area is ``forbidden-area`` and one within ``clearance`` of the
    stage edge (or beyond it) is ``outside-scene`` (warnings: robots enter through doors).
    Diagnostics come sorted by start time.  ``jobs`` > 1 examines the candidates in that many
    processes; the result is the same.
    """
    if clearance < 0.0:
        raise ValueError("clearance must be >= 0")
    if jobs < 1:
        raise ValueError("jobs must be >= 1")
    grid = plan_grid(plan)
    # One fleet, so that a round of searches evaluates every robot together.
    fleet = MotionFleet.build(list(plan.robots), grid, clearance)
    motions = fleet.motions
    areas = plan.scene.forbidden_areas
    pair_blocks, area_blocks = _broad_phase(motions, areas, clearance)
    problems = _problems(motions, pair_blocks, area_blocks)
    ctx = _Context(motions, fleet, [_area_corners(a) for a in areas], plan.scene.width, plan.scene.depth, clearance)
    solved = _solve_units(ctx, _units(problems), jobs)
    diags: list[Diagnostic] = []
    for pb, episodes in zip(problems, solved, strict=True):
        m = motions[pb.robot]
        for ep in episodes:
            if pb.kind == "edge":
                diags.append(_edge_diagnostic(m, ep, clearance))
            elif pb.kind == "pair":
                diags.append(_pair_diagnostic(m, motions[pb.other], ep, clearance))
            else:
                diags.append(_area_diagnostic(m, areas[pb.other], ep, clearance))
    diags.sort(key=lambda d: (d.t_start or 0.0, d.code, d.robots))
    return diags
