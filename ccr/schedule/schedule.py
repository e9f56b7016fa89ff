"""Scheduling: ``schedule(timeline, motions) -> Plan``.

Times follow the graph in topological order: a segment starts when its predecessor (the previous
segment or a barrier) is done, and a barrier releases at the latest arrival of its robots, who
hold still until then.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import networkx as nx

from ccr.defaults import DEFAULT_DT
from ccr.diagnostics import Diagnostic
from ccr.ir import Motion
from ccr.schedule.plan import (
    Plan,
    PlannedBarrier,
    PlannedSegment,
    RobotPlan,
    evaluate_robot,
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


def schedule(
    timeline: Timeline,
    motions: Motions,
    dt: float = DEFAULT_DT,
    diagnostics: Sequence[Diagnostic] = (),
) -> Plan:
    """Place every motion in show time and sample every robot uniformly at ``dt``."""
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
    times = sample_times(duration, dt)
    robots = []
    for decl in timeline.robots:
        segs = tuple(planned[decl.name])
        robots.append(RobotPlan(decl, segs, evaluate_robot(decl, segs, times)))
    return Plan(
        source=timeline.source,
        dt=dt,
        duration=duration,
        scene=timeline.scene,
        robots=tuple(robots),
        barriers=tuple(barriers),
        diagnostics=tuple(diagnostics),
    )

