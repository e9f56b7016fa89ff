"""UMBmark square runs (Borenstein & Feng 1996) for one robot type; ``ccr calibrate`` is in ``command.py``.

The robot drives a square with rounded corners clockwise and anticlockwise, and one straight run,
on its encoders alone.  Unequal wheel diameters bend its straight legs and a wrong track width
over- or under-turns its corners, so it ends away from where it started; a wrong mean diameter
makes the straight run long or short.  From the measured end offsets this module finds the
left and right effective wheel diameters and the effective track width that explain them.
UMBmark's closed form assumes turns on the spot and small angles; the robots here turn on arcs, so
the same runs are inverted numerically instead: least squares on the kinematic model that
replays the planned wheel rotations with candidate wheels.  Effective diameters absorb the
floor's average slip, which is what the player needs.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

RUNS = ("cw", "ccw", "straight")


def run_scripts(type_name: str, side: float = 1.0, radius: float = 0.3) -> dict[str, str]:
    """The three calibration runs as CCRScript sources (a square each way, a straight run)."""
    head = (
        "from ccr import *\n"
        "scene(width=6, depth=6)\n"
        f"bot = robot(\"Bot\", {type_name}, color(200, 100, 50))\n"
        "initialPose(bot, 0, 1, north)\n"
    )
    legs = side - 2 * radius
    if legs <= 0:
        raise ValueError(f"the square's side must exceed twice the corner radius ({2 * radius:.2f} m)")
    out = {}
    for run, turn in (("cw", "circleRight"), ("ccw", "circleLeft")):
        out[run] = head + "".join(f"move(bot, {legs:.3f})\n{turn}(bot, {radius:.3f}, 90)\n" for _ in range(4))
    out["straight"] = head + f"move(bot, {2 * side:.3f})\n"
    return out


def end_offset(plan_robot: dict[str, Any], dt: float, d_left: float, d_right: float, track: float) -> np.ndarray:
    """Where the robot ends ([right, forward] of its start, metres) turning its wheels as planned.

    On encoders alone the player makes each wheel turn the planned angles (computed with the
    nominal type), whatever the true wheels are; this replays those angles with the given ones.
    """
    rtype = plan_robot["type"]
    per_m = 360.0 / (math.pi * rtype["wheel_diameter"])
    half = rtype["track_width"] / 2.0
    v = np.asarray(plan_robot["samples"]["v"])
    omega = np.radians(np.asarray(plan_robot["samples"]["omega"]))  # clockwise positive
    dl = (v + omega * half) * per_m * dt * math.pi * d_left / 360.0
    dr = (v - omega * half) * per_m * dt * math.pi * d_right / 360.0
    ds = 0.5 * (dl + dr)
    dth = (dr - dl) / track  # anticlockwise, from the start heading
    mid = np.concatenate(([0.0], np.cumsum(dth)[:-1])) + 0.5 * dth
    return np.array([-float(np.sum(ds * np.sin(mid))), float(np.sum(ds * np.cos(mid)))])


def solve(plans: dict[str, dict[str, Any]], measured: dict[str, list[list[float]]]) -> dict[str, float]:
    """Effective wheel diameters and track width that explain the measured end offsets.

    ``plans`` are the runs' plan documents; ``measured`` maps each run to its measured end
    positions ``[right, forward]`` in metres relative to where the robot started (several per run).
    """
    robots = {run: plans[run]["robots"][0] for run in RUNS}
    rtype = robots["cw"]["type"]
    d0, b0 = rtype["wheel_diameter"], rtype["track_width"]
    targets = []
    for run in RUNS:
        points = np.asarray(measured.get(run, []), dtype=float)
        if points.ndim != 2 or points.shape[0] == 0 or points.shape[1] != 2:
            raise ValueError(f"measurements: {run!r} needs a list of [right, forward] offsets in metres")
        targets.append(points.mean(axis=0))
    target = np.concatenate(targets)

    def model(p: np.ndarray) -> np.ndarray:
        return np.concatenate([end_offset(robots[run], plans[run]["dt"], p[0], p[1], p[2]) for run in RUNS])

    p = np.array([d0, d0, b0])
    scale = np.array([d0, d0, b0])
    for _ in range(30):
        residual = model(p) - target
        jac = np.empty((target.size, 3))
        for k in range(3):
            step = np.zeros(3)
            step[k] = 1e-6 * scale[k]
            jac[:, k] = (model(p + step) - model(p - step)) / (2 * step[k])
        delta, *_ = np.linalg.lstsq(jac, -residual, rcond=None)
        p = p + delta
        if np.all(np.abs(delta) < 1e-9 * scale):
            break
    return {"wheel_diameter_left": float(p[0]), "wheel_diameter_right": float(p[1]), "track_width": float(p[2])}
