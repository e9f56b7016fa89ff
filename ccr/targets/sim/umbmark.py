"""UMBmark in the simulator: drive the calibration runs on a plant and measure where it ends."""

from __future__ import annotations

import math
from typing import Any

from ccr.targets.sim.plant import PlantParams
from ccr.targets.sim.run import simulate


def measure(
    plans: dict[str, dict[str, Any]], plant: PlantParams, seed: int, repeats: int = 5
) -> dict[str, list[list[float]]]:
    """End offsets ([right, forward] of the start, metres) of ``repeats`` runs of each plan.

    The robot is the same (its build errors come from ``seed``); only the noise and slip differ
    from run to run, as when a technician repeats a run on the same robot.
    """
    out: dict[str, list[list[float]]] = {}
    for run, plan in plans.items():
        robot = plan["robots"][0]
        pose = robot["initial_pose"]
        heading = math.radians(pose["heading"])
        points = []
        for k in range(repeats):
            executed = simulate(plan, plant, seed=seed, sensors="encoders", noise_seed=k)
            samples = executed["robots"][0]["samples"]
            dx, dy = samples["x"][-1] - pose["x"], samples["y"][-1] - pose["y"]
            # Compass frame: forward is along the heading, right is 90 degrees clockwise of it.
            forward = dx * math.sin(heading) + dy * math.cos(heading)
            right = dx * math.cos(heading) - dy * math.sin(heading)
            points.append([right, forward])
        out[run] = points
    return out
