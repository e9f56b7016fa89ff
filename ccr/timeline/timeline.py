"""The timeline: one chain of segments per robot, joined by barrier nodes, as a networkx DiGraph.

Node keys:
- ``("start", robot)`` and ``("end", robot)``: the ends of each robot's chain;
- ``("seg", robot, i)``: the robot's i-th segment, attribute ``segment``;
- ``("barrier", k)``: the k-th ``synchronize``, attribute ``barrier``.

An edge means "finishes before the other starts".  Every path from a start node follows script
order, so the graph is acyclic by construction (barriers can never deadlock).
"""

from __future__ import annotations

from dataclasses import dataclass

import networkx as nx

from ccr.diagnostics import Diagnostic
from ccr.ir import Barrier, RobotDecl, Scene, Segment, named


@dataclass(frozen=True)
class Timeline:
    """The lowered show: exact poses on every segment, barriers as AND-joins."""

    source: str
    scene: Scene
    robots: tuple[RobotDecl, ...]
    segments: dict[str, tuple[Segment, ...]]
    barriers: tuple[Barrier, ...]
    graph: nx.DiGraph
    warnings: tuple[Diagnostic, ...] = ()

    def robot(self, name: str) -> RobotDecl:
        """The declaration of robot ``name``."""
        return named(self.robots, name)

    @property
    def robot_names(self) -> tuple[str, ...]:
        """Robot names in declaration order."""
        return tuple(r.name for r in self.robots)

