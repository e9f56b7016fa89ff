"""Lowering: ``lower(script) -> Timeline``, with exact closed-form poses for every segment.

Relative moves end "where they would end if all previous move instructions had been executed
with mathematical precision" (the reference): each end pose is computed from the previous exact
pose by closed-form geometry, never by integrating a sampled trajectory, so errors never add up.
"""

from __future__ import annotations

import math

import networkx as nx

from ccr.ir import (
    ArcSpec,
    Barrier,
    Instruction,
    Pose,
    PoseSpec,
    Script,
    Segment,
    SegmentSpec,
    StraightSpec,
    Sync,
    WaitSpec,
)
from ccr.timeline.timeline import Timeline


def end_pose(start: Pose, spec: SegmentSpec) -> Pose:
    """Where ``spec`` driven exactly from ``start`` ends (headings unwrapped, 360 turns add 360)."""
    if isinstance(spec, WaitSpec):
        return start
    if isinstance(spec, PoseSpec):
        return spec.target
    h0 = math.radians(start.heading)
    if isinstance(spec, StraightSpec):
        d = spec.gear * spec.distance
        return Pose(start.x + d * math.sin(h0), start.y + d * math.cos(h0), start.heading)
    assert isinstance(spec, ArcSpec)
    side = 1.0 if spec.side == "right" else -1.0
    turn = spec.gear * side * spec.angle  # compass degrees, clockwise positive
    # Whole turns change nothing in position; reduce before trigonometry to keep precision.
    reduced = math.copysign(math.fmod(abs(turn), 360.0), turn)
    h1 = h0 + math.radians(reduced)
    k = side / spec.radius
    x = start.x + (math.cos(h0) - math.cos(h1)) / k
    y = start.y + (math.sin(h1) - math.sin(h0)) / k
    return Pose(x, y, start.heading + turn)


def lower(script: Script) -> Timeline:
    """Build the timeline graph: a chain of segments per robot, barrier nodes joining chains."""
    graph: nx.DiGraph = nx.DiGraph()
    pose_now: dict[str, Pose] = {}
    last_node: dict[str, tuple[object, ...]] = {}
    segments: dict[str, list[Segment]] = {}
    barriers: list[Barrier] = []
    for decl in script.robots:
        start = ("start", decl.name)
        graph.add_node(start, robot=decl.name)
        last_node[decl.name] = start
        pose_now[decl.name] = decl.initial_pose
        segments[decl.name] = []
    for event in script.events:
        if isinstance(event, Instruction):
            name = event.robot
            start_pose = pose_now[name]
            seg = Segment(
                robot=name,
                index=len(segments[name]),
                kind=event.kind,
                src=event.src,
                start_pose=start_pose,
                end_pose=end_pose(start_pose, event.spec),
                spec=event.spec,
                speed=event.speed,
                control=event.control,
            )
            node: tuple[object, ...] = ("seg", name, seg.index)
            graph.add_node(node, segment=seg, robot=name)
            graph.add_edge(last_node[name], node)
            last_node[name] = node
            segments[name].append(seg)
            pose_now[name] = seg.end_pose
        else:
            assert isinstance(event, Sync)
            barrier = Barrier(
                index=len(barriers),
                robots=event.robots,
                src=event.src,
                after=tuple((name, len(segments[name])) for name in event.robots),
            )
            node = ("barrier", barrier.index)
            graph.add_node(node, barrier=barrier)
            for name in event.robots:
                graph.add_edge(last_node[name], node)
                last_node[name] = node
            barriers.append(barrier)
    for decl in script.robots:
        end = ("end", decl.name)
        graph.add_node(end, robot=decl.name)
        graph.add_edge(last_node[decl.name], end)
    return Timeline(
        source=script.source,
        scene=script.scene,
        robots=script.robots,
        segments={name: tuple(segs) for name, segs in segments.items()},
        barriers=tuple(barriers),
        graph=graph,
        warnings=script.warnings,
    )
