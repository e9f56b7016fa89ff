"""``ccr ev3 export PLAN_OR_SCRIPT --out DIR``: one table per robot plus the player, ready for scp."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ccr.diagnostics import CCRError

EXIT_OK = 0
EXIT_BAD_INPUT = 2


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
    from ccr.targets.plan_input import plan_document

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
