"""Scheduling: ``schedule(timeline, motions) -> Plan``.

Times follow the graph in topological order: a segment starts when its predecessor (the previous
segment or a barrier) is done, and a barrier releases at the latest arrival of its robots, who
hold still until then.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import networkx as nx

from ccr.defaults import DEFAULT_DT, MAX_SAMPLES, MAX_SAMPLES_PER_ROBOT, MAX_SHOW_SECONDS
from ccr.diagnostics import CCRError, Diagnostic, error
from ccr.ir import Motion, RobotDecl
from ccr.schedule.plan import (
    Plan,
    PlannedBarrier,
    PlannedSegment,
    RobotPlan,
    Samples,
    evaluate_robot,
    robot_text,
    sample_times,
)
from ccr.timeline import Timeline

Motions = Mapping[str, Sequence[Motion]]


def event_times(timeline: Timeline, durations: Mapping[tuple[str, int], float]) -> dict[object, float]:
    """Finish time of every node of the graph, for given segment durations.

    A segment node finishes ``duration`` after its predecessor; a barrier finishes (releases)
    at the latest of its predecessors; start nodes finish at 0.
    """
    finish: dict[object, float] = {}
    graph = timeline.graph
    for node in nx.topological_sort(graph):
        preds = [finish[p] for p in graph.predecessors(node)]
        ready = max(preds) if preds else 0.0
        if node[0] == "seg":
            finish[node] = ready + durations[(node[1], node[2])]
        else:
            finish[node] = ready
    return finish


def check_plan_size(duration: float, dt: float, planned: Mapping[str, Sequence[PlannedSegment]]) -> None:
    """Refuse a plan whose sample arrays would exceed the documented limits, before allocating them.

    The frontend already refuses shows that cannot end within :data:`MAX_SHOW_SECONDS`; this
    catches the rest (a show slower than that bound, a small ``dt``), at the line of the last
    segment to end when the show time is at fault.
    """
    samples = math.floor(duration / dt) + 2
    robots = max(1, len(planned))
    if samples <= MAX_SAMPLES_PER_ROBOT and samples * robots <= MAX_SAMPLES and duration <= MAX_SHOW_SECONDS:
        return
    last = max(
        (ps for segs in planned.values() for ps in segs), key=lambda ps: ps.t_end, default=None
    )
    if duration > MAX_SHOW_SECONDS:
        message = (
            f"the show would last {duration:.4g} s; a plan holds at most {MAX_SHOW_SECONDS:g} s "
            f"({MAX_SHOW_SECONDS / 3600:g} h): check this instruction's numbers, or split the show"
        )
        src = last.segment.src if last is not None else None
    elif samples > MAX_SAMPLES_PER_ROBOT:
        message = (
            f"the plan would hold {samples:,} samples per robot ({duration:.4g} s of show at dt = {dt:g} s); "
            f"at most {MAX_SAMPLES_PER_ROBOT:,} are allowed: use a larger --dt "
            f"(at least {duration / (MAX_SAMPLES_PER_ROBOT - 2):.2g} s)"
        )
        src = None
    else:
        message = (
            f"the plan would hold {samples * robots:,} samples ({robots} robots, {duration:.4g} s of show at "
            f"dt = {dt:g} s); at most {MAX_SAMPLES:,} are allowed: use a larger --dt "
            f"(at least {duration * robots / (MAX_SAMPLES - 2 * robots):.2g} s) or a shorter show"
        )
        src = None
    raise CCRError(error("script-error", message, src))


@dataclass(frozen=True)
class Placement:
    """Every motion placed in show time: what sampling needs, and the plan's barriers."""

    planned: dict[str, list[PlannedSegment]]
    barriers: tuple[PlannedBarrier, ...]
    duration: float


def place(timeline: Timeline, motions: Motions, dt: float = DEFAULT_DT) -> Placement:
    """Place every motion in show time (the first half of :func:`schedule`); refuses a plan too
    big to sample at ``dt`` (:func:`check_plan_size`) before anything is sampled."""
    durations = {
        (name, i): motion.duration for name, chain in motions.items() for i, motion in enumerate(chain)
    }
    finish = event_times(timeline, durations)
    graph = timeline.graph
    planned: dict[str, list[PlannedSegment]] = {name: [] for name in timeline.robot_names}
    for name in timeline.robot_names:
        for i, motion in enumerate(motions[name]):
            node = ("seg", name, i)
            (pred,) = graph.predecessors(node)
            t0 = finish[pred]
            planned[name].append(PlannedSegment(motion.segment, motion, t0, finish[node]))
    barriers: list[PlannedBarrier] = []
    # Per robot: when it is ready after its n-th segment (raised by barriers it passes there).
    ready: dict[tuple[str, int], float] = {}
    for barrier in timeline.barriers:
        arrivals = []
        for robot in barrier.robots:
            n = barrier.segments_before(robot)
            default = finish[("seg", robot, n - 1)] if n > 0 else 0.0
            arrivals.append((robot, ready.get((robot, n), default)))
        release = finish[("barrier", barrier.index)]
        for robot in barrier.robots:
            ready[(robot, barrier.segments_before(robot))] = release
        barriers.append(PlannedBarrier(barrier, release, tuple(arrivals)))
    duration = max(finish.values(), default=0.0)
    check_plan_size(duration, dt, planned)
    return Placement(planned, tuple(barriers), duration)


def schedule(
    timeline: Timeline,
    motions: Motions,
    dt: float = DEFAULT_DT,
    diagnostics: Sequence[Diagnostic] = (),
) -> Plan:
    """Place every motion in show time and sample every robot uniformly at ``dt``."""
    placement = place(timeline, motions, dt)
    times = sample_times(placement.duration, dt)
    robots = []
    for decl in timeline.robots:
        segs = tuple(placement.planned[decl.name])
        robots.append(RobotPlan(decl, segs, evaluate_robot(decl, segs, times)))
    return Plan(
        source=timeline.source,
        dt=dt,
        duration=placement.duration,
        scene=timeline.scene,
        robots=tuple(robots),
        barriers=placement.barriers,
        diagnostics=tuple(diagnostics),
    )


#: One robot's sampling as a work unit: its declaration, its placed segments, the show's
#: duration and the sample period.
SampleJob = tuple[RobotDecl, tuple[PlannedSegment, ...], float, float]


def sample_and_render(jobs: Sequence[SampleJob]) -> list[tuple[Samples, str]]:
    """Each robot's samples and its ``plan.json`` text (:func:`~ccr.schedule.plan.robot_text`): a
    work unit of pure data, so ``ccr compile --jobs N`` samples and renders robots in its pool
    (the same numbers and text as :func:`schedule` and :meth:`Plan.json_chunks`)."""
    out: list[tuple[Samples, str]] = []
    for decl, segs, duration, dt in jobs:
        robot = RobotPlan(decl, segs, evaluate_robot(decl, segs, sample_times(duration, dt)))
        out.append((robot.samples, robot_text(robot)))
    return out
