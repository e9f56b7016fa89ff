"""``ccr sim PLAN_OR_SCRIPT``: run the show on simulated robots with the EV3 player's controller."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from ccr.cli import EXIT_BAD_INPUT, EXIT_OK, jobs_option
from ccr.diagnostics import CCRError
from ccr.fileio import write_atomic


def add_parser(subparsers: Any) -> None:
    """Register ``ccr sim``."""
    sim = subparsers.add_parser(
        "sim",
        help="execute a plan on simulated robots (the EV3 player's controller on a plant model)",
        description="Run every robot's table through the EV3 player's controller on a seeded plant "
        "(motor lag, slip, calibration errors, noise) and write DIR/executed.json.",
    )
    sim.add_argument("plan", metavar="PLAN_OR_SCRIPT", help="a show script or a plan.json")
    sim.add_argument(
        "--seed", type=int, default=0, metavar="N",
        help="seed of the plant's errors and noise (default 0)"
    )
    sim.add_argument(
        "--plant",
        default="stage",
        metavar="FILE",
        help="plant preset (stage, encoder-visible, ideal) or a JSON file of plant fields (default: stage)",
    )
    sim.add_argument(
        "--sensors",
        choices=("encoders", "gyro", "fixes"),
        default="encoders",
        help="what the player fuses: encoders; encoders + gyro; encoders + gyro + external fixes",
    )
    sim.add_argument("--robots", metavar="FILE", help="robot settings as for `ccr ev3 export --robots`")
    sim.add_argument("--open-loop", action="store_true", help="play the wheel tables without feedback")
    sim.add_argument("--out", default="out", metavar="DIR", help="output folder (default: ./out)")
    sim.add_argument("--plot", metavar="PNG", help="also draw planned and executed paths into PNG")
    jobs_option(sim, "fit a script's paths in N processes")
    sim.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Simulate, write executed.json, print the figures; the exit code."""
    from ccr.targets.ev3.command import plan_document
    from ccr.targets.ev3.table import TableError, robot_settings
    from ccr.targets.sim.plant import load_plant
    from ccr.targets.sim.run import simulate

    try:
        plant = load_plant(args.plant)
        settings = robot_settings(args.robots)
        plan = plan_document(args.plan, jobs=args.jobs)
    except (ValueError, TableError) as exc:
        print(f"ccr: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except CCRError as exc:
        for diag in exc.diagnostics:
            print(diag.format(), file=sys.stderr)
        return EXIT_BAD_INPUT
    executed = simulate(plan, plant, seed=args.seed, sensors=args.sensors, settings=settings, open_loop=args.open_loop)
    out = Path(args.out) / "executed.json"
    write_atomic(out, json.dumps(executed, allow_nan=False, separators=(",", ":")))
    print(summary(executed))
    print(f"-> {out}")
    if args.plot:
        from ccr.targets.sim.plot import plot_paths

        plot_paths(plan, executed, Path(args.plot))
        print(f"-> {args.plot}")
    return EXIT_OK


def summary(executed: dict[str, Any]) -> str:
    """Per robot: worst path error, segment-end errors, barrier lateness; the show time against the plan."""
    lines = [
        f"simulated {executed['source']} (seed {executed['seed']}, sensors {executed['sensors']}): "
        f"show time {executed['show_time']:.2f} s, planned {executed['planned_duration']:.2f} s "
        f"({_percent(executed['show_time'], executed['planned_duration'])})"
    ]
    for robot in executed["robots"]:
        if robot["simulated"] == "plan":
            lines.append(f"  {robot['name']}: follows the plan (simulated only)")
            continue
        stops = [s for s in robot["segments"] if s["stops"]]
        done = [s for s in stops if s["end_error"] is not None]
        pos = [s["end_error"]["position"] for s in done]
        head = [s["end_error"]["heading"] for s in done]
        ratios = [s["time_ratio"] for s in done if s.get("time_ratio") is not None]
        lines.append(
            f"  {robot['name']}: worst path error {robot['worst_path_error'] * 100:.1f} cm; "
            f"{len(done)}/{len(stops)} stops reached, end error worst {max(pos, default=0) * 100:.2f} cm "
            f"{max(head, default=0):.2f}°, time {min(ratios, default=1):.2f}-{max(ratios, default=1):.2f} x planned"
            + ("" if robot["finished"] else "; DID NOT FINISH")
        )
        for s in stops:
            if s["end_error"] is None:
                lines.append(f"    {_where(s)} {s['kind']}: not reached")
            else:
                lines.append(
                    f"    {_where(s)} {s['kind']}: end {s['end_error']['position'] * 100:.2f} cm "
                    f"{s['end_error']['heading']:.2f}°, {s['lateness']:+.2f} s late"
                )
    for i, bar in enumerate(executed["barriers"]):
        late = "not released" if bar["lateness"] is None else f"{bar['lateness']:+.2f} s"
        src = bar["src"]
        where = f"{src['file']}:{src['line']}" if src else f"barrier {i}"
        lines.append(f"  barrier {where}: released {late} against the plan")
    return "\n".join(lines)


def _where(seg: dict[str, Any]) -> str:
    src = seg.get("src")
    return f"{src['file']}:{src['line']}" if src else "-"


def _percent(value: float, reference: float) -> str:
    if reference <= 0 or not math.isfinite(value):
        return "n/a"
    return f"{(value / reference - 1.0) * 100:+.1f} %"
