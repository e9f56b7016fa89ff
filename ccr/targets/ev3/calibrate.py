"""``ccr calibrate ROBOT_TYPE``: UMBmark square runs (Borenstein & Feng 1996) for one robot type.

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

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ccr.fileio import write_atomic

RUNS = ("cw", "ccw", "straight")
EXIT_OK = 0
EXIT_BAD_INPUT = 2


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


def _plans(type_name: str, side: float) -> dict[str, dict[str, Any]]:
    from ccr.compile import compile_source

    sources = run_scripts(type_name, side)
    return {run: compile_source(src, f"umbmark_{run}.py").plan.to_json() for run, src in sources.items()}


def add_parser(subparsers: Any) -> None:
    """Register ``ccr calibrate``."""
    cal = subparsers.add_parser(
        "calibrate",
        help="UMBmark calibration of a robot type: write the runs, then compute wheels and track",
        description="Without --measurements: write the calibration runs (scripts and EV3 tables) into DIR and "
        "say how to measure them. With --measurements FILE: compute the effective wheel diameters and "
        "track width and write them as a robot settings file for `ccr ev3 export --robots`.",
    )
    cal.add_argument("robot_type", metavar="ROBOT_TYPE", help="a built-in type name (ev3)")
    cal.add_argument("--side", type=float, default=1.0, metavar="M", help="side of the square (default 1 m)")
    cal.add_argument("--out", default="calibration", metavar="DIR", help="output folder (default ./calibration)")
    cal.add_argument(
        "--measurements", metavar="FILE", help="JSON {cw: [[right, forward], ...], ccw: [...], straight: [...]}"
    )
    cal.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """The ``ccr calibrate`` command; the exit code."""
    from ccr.diagnostics import CCRError
    from ccr.targets.ev3.table import export_tables

    out = Path(args.out)
    try:
        plans = _plans(args.robot_type, args.side)
    except CCRError as exc:
        for diag in exc.diagnostics:
            print(diag.format(), file=sys.stderr)
        return EXIT_BAD_INPUT
    if not args.measurements:
        for name, source in run_scripts(args.robot_type, args.side).items():
            write_atomic(out / f"umbmark_{name}.py", source)
            export_tables(plans[name], out / name)
        print(
            f"wrote the UMBmark runs for {args.robot_type} to {out}: cw/, ccw/, straight/ (copy each to the brick).\n"
            "Mark the start, run each table 5 times from the mark (facing the same way), and measure where the "
            "wheel axle's midpoint ends: metres to the right and forward of the start mark, as seen from behind "
            f"the robot at the start. Write them into a JSON file like\n"
            '  {"cw": [[0.012, -0.030], ...], "ccw": [[...], ...], "straight": [[...], ...]}\n'
            f"and run: ccr calibrate {args.robot_type} --measurements FILE --out {out}"
        )
        return EXIT_OK
    try:
        measured = json.loads(Path(args.measurements).read_text(encoding="utf-8"))
        if not isinstance(measured, dict):
            raise ValueError("expected a JSON object with cw, ccw and straight")
        result = solve(plans, measured)
    except (OSError, ValueError) as exc:
        print(f"ccr: error: {args.measurements}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    path = out / f"{args.robot_type}.robots.json"
    write_atomic(path, json.dumps({args.robot_type: {k: round(v, 6) for k, v in result.items()}}, indent=2) + "\n")
    print(
        f"{args.robot_type}: wheel diameters left {result['wheel_diameter_left'] * 1000:.2f} mm, right "
        f"{result['wheel_diameter_right'] * 1000:.2f} mm, track {result['track_width'] * 1000:.1f} mm -> {path} "
        "(use it with ccr ev3 export --robots)"
    )
    return EXIT_OK
