"""``ccr ev3 export PLAN_OR_SCRIPT --out DIR`` (tables and the player, ready for scp) and ``ccr calibrate``."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from ccr.cli import EXIT_BAD_INPUT, EXIT_OK
from ccr.diagnostics import CCRError
from ccr.fileio import write_atomic


def add_parser(subparsers: Any) -> None:
    """Register ``ccr ev3`` and its ``export`` subcommand."""
    ev3 = subparsers.add_parser(
        "ev3",
        help="EV3 robots: export tables and the on-robot player",
        description="Tools for the LEGO EV3 robots.",
    )
    sub = ev3.add_subparsers(dest="ev3_command", required=True, metavar="SUBCOMMAND")
    exp = sub.add_parser(
        "export",
        help="write one table per robot and ccr_player.py into DIR",
        description="Write DIR/ROBOT.json (format ccr-ev3-table, see docs/ev3-tables.md) for every robot "
        "that is not simulated only, and DIR/ccr_player.py. Deploy with: scp -r DIR robot@HOST:",
    )
    exp.add_argument("plan", metavar="PLAN_OR_SCRIPT", help="a show script or a plan.json")
    exp.add_argument("--out", default="ev3", metavar="DIR", help="output folder (default: ./ev3)")
    exp.add_argument(
        "--robots",
        metavar="FILE",
        help="JSON: per robot or type name, ports, polarity, gyro port, calibration, controller gains",
    )
    exp.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Export the tables; the exit code."""
    from ccr.targets.ev3.table import TableError, export_tables, robot_settings

    try:
        settings = robot_settings(args.robots)
        plan = plan_document(args.plan)
    except TableError as exc:
        print(f"ccr: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except CCRError as exc:
        for diag in exc.diagnostics:
            print(diag.format(), file=sys.stderr)
        return EXIT_BAD_INPUT
    written = export_tables(plan, args.out, settings)
    tables = [p.name for p in written[:-1]]
    print(f"exported {len(tables)} table{'s' if len(tables) != 1 else ''} ({', '.join(tables) or 'none'}) "
          f"and {written[-1].name} -> {args.out}")
    return EXIT_OK


def plan_document(path: str | os.PathLike[str], jobs: int = 1) -> dict[str, Any]:
    """The plan of a script (compiled, fitting in ``jobs`` processes) or a plan.json (loaded), as
    its plan.json document."""
    from ccr.compile import plan_of

    return plan_of(path, jobs=jobs).to_json()


def calibration_plans(type_name: str, side: float = 1.0) -> dict[str, dict[str, Any]]:
    """The compiled UMBmark runs of ``type_name`` as plan documents."""
    from ccr.compile import compile_source
    from ccr.targets.ev3.calibrate import run_scripts

    sources = run_scripts(type_name, side)
    return {run: compile_source(src, f"umbmark_{run}.py").plan.to_json() for run, src in sources.items()}


def add_calibrate_parser(subparsers: Any) -> None:
    """Register ``ccr calibrate`` (UMBmark, ``ccr.targets.ev3.calibrate``)."""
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
    cal.set_defaults(run=run_calibrate)


def run_calibrate(args: argparse.Namespace) -> int:
    """The ``ccr calibrate`` command; the exit code."""
    from ccr.targets.ev3.calibrate import run_scripts, solve
    from ccr.targets.ev3.table import export_tables

    out = Path(args.out)
    try:
        plans = calibration_plans(args.robot_type, args.side)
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
