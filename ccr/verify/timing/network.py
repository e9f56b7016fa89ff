"""Step 1 of the timing analysis: each robot's plan as a chain of cells, joined at barriers.

Every move segment is cut into cells of at most :data:`CELL_TIME` seconds, each drifting
independently within ``[d(1-e), d(1+e)]``: any stretch of a move takes between ``(1-e)`` and
``(1+e)`` of its planned time, however the robot speeds up or slows down inside it.  A ``wait``
is one exact cell (timed by the robot's clock).  Barriers are AND-joins.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from ccr.defaults import DEFAULT_DRIFT
from ccr.schedule import Plan, RobotPlan
from ccr.verify.stn import Step, TimingNetwork

__all__ = ["CELL_TIME", "RobotChain", "StepKind", "StepTag", "build_network"]

#: Longest cell of a move (s): the resolution at which drift is placed along a trajectory.
CELL_TIME = 0.1

StepKind = Literal["move", "wait", "barrier"]
#: What a chain step is: a cell of move segment ``i``, the wait segment ``i``, or barrier ``b``.
StepTag = tuple[StepKind, int]


@dataclass(frozen=True)
class RobotChain:
    """One robot's chain of steps (the network's view) with what each step stands for."""

    name: str
    plan: RobotPlan
    steps: tuple[Step, ...]
    #: ``tags[k]`` is ``steps[k].tag``, typed.
    tags: tuple[StepTag, ...]
    #: The plan segment of each step (a barrier step: the segment before it, ``-1`` if none).
    seg_of_step: tuple[int, ...]
    #: The chain's runs of equal tags, in order, as their lengths: a barrier and a wait are runs
    #: of one step, a move the run of its cells (no two neighbouring runs share a tag).
    run_lengths: tuple[int, ...]


def _drift_of(plan: Plan, drift: float) -> dict[str, float]:
    out = {}
    for rp in plan.robots:
        d = rp.decl.type.drift
        out[rp.name] = float(drift if d is None else d)
    return out


def _robot_chain(plan: Plan, rp: RobotPlan) -> RobotChain:
    """Chain steps of one robot: cells of its moves, exact waits, its barriers in order."""
    name = rp.name
    bars: dict[int, list[int]] = {}
    for bar in (pb.barrier for pb in plan.barriers):
        if name in bar.robots:
            bars.setdefault(bar.segments_before(name), []).append(bar.index)
    steps: list[Step] = []
    tags: list[StepTag] = []
    seg_of: list[int] = []
    runs: list[int] = []

    def add(step: Step, tag: StepTag, seg: int, n: int = 1) -> None:
        # A move's cells are equal and ``Step`` is frozen: one object repeated ``n`` times (a
        # crowded 32 x 200 show has 330,000 cells; building each one cost a second).
        steps.extend([step] * n)
        tags.extend([tag] * n)
        seg_of.extend([seg] * n)
        runs.append(n)

    for i, ps in enumerate(rp.segments):
        for b in sorted(bars.get(i, ())):
            add(Step(barrier=b, tag=("barrier", b)), ("barrier", b), i - 1)
        d = max(0.0, ps.t_end - ps.t_start)
        if ps.segment.is_wait:
            add(Step(d, drifts=False, tag=("wait", i)), ("wait", i), i)
            continue
        n = max(1, math.ceil(d / CELL_TIME - 1e-9))
        add(Step(d / n, tag=("move", i)), ("move", i), i, n)
    for b in sorted(bars.get(len(rp.segments), ())):
        add(Step(barrier=b, tag=("barrier", b)), ("barrier", b), len(rp.segments) - 1)
    return RobotChain(name, rp, tuple(steps), tuple(tags), tuple(seg_of), tuple(runs))


def build_network(plan: Plan, drift: float = DEFAULT_DRIFT) -> tuple[TimingNetwork, dict[str, RobotChain]]:
    """The timing network of a plan (cells, waits, barriers) and each robot's chain."""
    chains = {rp.name: _robot_chain(plan, rp) for rp in plan.robots}
    parts = {pb.barrier.index: tuple(pb.barrier.robots) for pb in plan.barriers}
    net = TimingNetwork({r: c.steps for r, c in chains.items()}, parts, _drift_of(plan, drift))
    return net, chains
