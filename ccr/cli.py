"""The ``ccr`` command: parse arguments, call the library, print diagnostics, map exit codes.

Exit codes of ``ccr compile``: 0 compiled (warnings allowed), 1 ``--verify`` found errors,
2 the script or the command line is wrong, 3 CCR itself failed (a bug: please report it).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from ccr.defaults import DEFAULT_CLEARANCE, DEFAULT_DRIFT, DEFAULT_DT
from ccr.diagnostics import CCRError, Diagnostic, report_json
from ccr.fileio import write_atomic

if TYPE_CHECKING:
    from ccr.schedule import Plan
    from ccr.verify import Report

EXIT_OK = 0
EXIT_VERIFY_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ccr",
        description="CCR: compile and verify CCRScript choreographies for stage robots.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    comp = sub.add_parser(
        "compile",
        help="compile a show script to plan.json (and verify it with --verify)",
        description="Compile a CCRScript show to DIR/plan.json; with --verify, check it for "
        "collisions, forbidden areas, stage edges, physical limits and timing drift.",
    )
    comp.add_argument("script", help="the show script (a Python file starting with `from ccr import *`)")
    comp.add_argument("--out", default="out", metavar="DIR", help="output folder (default: ./out)")
    comp.add_argument("--report", metavar="FILE", help="also write the diagnostics as JSON to FILE")
    comp.add_argument("--verify", action="store_true", help="verify the plan before rehearsal")
    _verify_options(comp, "with --verify: ")
    comp.add_argument(
        "--dt",
        type=_positive,
        default=DEFAULT_DT,
        metavar="S",
        help=f"sample period of the plan (default {DEFAULT_DT} s)",
    )
    comp.add_argument("--no-cache", action="store_true", help="re-fit every path (ignore DIR/.ccr-cache)")
    comp.add_argument("-q", "--quiet", action="store_true", help="print only diagnostics")
    ver = sub.add_parser(
        "verify",
        help="verify a plan file (no script needed)",
        description="Check a plan.json for collisions, forbidden areas, stage edges, physical limits and "
        "timing drift, as `ccr compile --verify` does, without the script.",
    )
    ver.add_argument("plan", help="a plan.json written by `ccr compile`")
    ver.add_argument("--report", metavar="FILE", help="also write the diagnostics as JSON to FILE")
    _verify_options(ver, "")
    ver.add_argument("-q", "--quiet", action="store_true", help="print only diagnostics")
    from ccr.targets.ev3 import command as ev3_command

    ev3_command.add_parser(sub)
    from ccr.targets.sim import command as sim_command

    sim_command.add_parser(sub)
    ev3_command.add_calibrate_parser(sub)
    return parser


def _verify_options(parser: argparse.ArgumentParser, prefix: str) -> None:
    parser.add_argument(
        "--clearance",
        type=_non_negative,
        default=DEFAULT_CLEARANCE,
        metavar="M",
        help=f"{prefix}safety margin around each footprint, in metres (default {DEFAULT_CLEARANCE:g})",
    )
    parser.add_argument(
        "--drift",
        type=_fraction,
        default=DEFAULT_DRIFT,
        metavar="E",
        help=f"{prefix}relative timing drift: each segment takes d(1-E)..d(1+E) (default {DEFAULT_DRIFT})",
    )
    parser.add_argument("--uppaal", metavar="FILE", help=f"{prefix}export the timing model as UPPAAL XML")
    parser.add_argument("--tchecker", metavar="FILE", help=f"{prefix}export the timing model for TChecker")


def _positive(text: str) -> float:
    value = _float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be positive, not {text}")
    return value


def _non_negative(text: str) -> float:
    value = _float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must not be negative, not {text}")
    return value


def _fraction(text: str) -> float:
    value = _float(text)
    if not 0 <= value < 1:
        raise argparse.ArgumentTypeError(f"must lie in [0, 1), e.g. 0.05 for 5 %, not {text}")
    return value


def _float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, not {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, not {text!r}")
    return value


def _print_diagnostics(diagnostics: Sequence[Diagnostic]) -> None:
    for diag in diagnostics:
        print(diag.format(), file=sys.stderr)


def _compile(args: argparse.Namespace) -> int:
    from ccr.compile import compile_file
    from ccr.progress import TerminalProgress

    if (args.uppaal or args.tchecker) and not args.verify:
        print("ccr: error: --uppaal and --tchecker need --verify", file=sys.stderr)
        return EXIT_BAD_INPUT
    out_dir = Path(args.out)
    report = Path(args.report) if args.report else None
    try:
        result = compile_file(
            args.script,
            dt=args.dt,
            cache_dir=None if args.no_cache else out_dir / ".ccr-cache",
            progress=None if args.quiet else TerminalProgress(),
        )
    except CCRError as exc:
        _print_diagnostics(exc.diagnostics)
        if report:
            write_atomic(report, report_json(exc.diagnostics))
        internal = any(d.code == "internal-error" for d in exc.diagnostics)
        return EXIT_INTERNAL if internal else EXIT_BAD_INPUT
    plan = result.plan
    diagnostics: list[Diagnostic] = list(plan.diagnostics)
    summary = ""
    summary_data: dict[str, object] = {}
    exit_code = EXIT_OK
    if args.verify:
        report_ = _run_verify(plan, args)
        diagnostics.extend(report_.diagnostics)
        summary = report_.summary
        summary_data = report_.summary_data
        if not report_.ok:
            exit_code = EXIT_VERIFY_FAILED
    write_atomic(out_dir / "plan.json", plan.dumps())
    _print_diagnostics(diagnostics)
    if report:
        extra: dict[str, object] = {"duration": plan.duration}
        if summary_data:
            extra["summary"] = summary_data
        write_atomic(report, report_json(diagnostics, **extra))
    if not args.quiet:
        segs = sum(len(rp.segments) for rp in plan.robots)
        print(
            f"compiled {plan.source}: {len(plan.robots)} robot{'s' if len(plan.robots) != 1 else ''}, "
            f"{segs} segments, {len(plan.barriers)} barriers, show time {plan.duration:.2f} s "
            f"-> {out_dir / 'plan.json'}"
        )
        if summary:
            print(summary)
    return exit_code


def _run_verify(plan: Plan, args: argparse.Namespace) -> Report:
    """Verify and write the timing-model exports the command line asked for."""
    from ccr.verify import verify

    result = verify(
        plan,
        clearance=args.clearance,
        drift=args.drift,
        export_models=bool(args.uppaal or args.tchecker),
    )
    if args.uppaal and result.uppaal_xml is not None:
        write_atomic(args.uppaal, result.uppaal_xml)
    if args.tchecker and result.tchecker_text is not None:
        write_atomic(args.tchecker, result.tchecker_text)
    return result


def _verify_file(args: argparse.Namespace) -> int:
    from ccr.schedule import PlanFileError, load_plan

    try:
        plan = load_plan(args.plan)
    except PlanFileError as exc:
        print(f"ccr: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    result = _run_verify(plan, args)
    diagnostics = list(plan.diagnostics) + list(result.diagnostics)
    _print_diagnostics(diagnostics)
    if args.report:
        write_atomic(args.report, report_json(diagnostics, duration=plan.duration, summary=result.summary_data))
    if not args.quiet:
        print(f"verified {args.plan} (compiled from {plan.source})")
        print(result.summary)
    return EXIT_OK if result.ok else EXIT_VERIFY_FAILED


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ccr`` console command."""
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "compile":
            return _compile(args)
        if args.command == "verify":
            return _verify_file(args)
        if hasattr(args, "run"):
            return int(args.run(args))
    except KeyboardInterrupt:
        print("ccr: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug in CCR: say so plainly, keep the trace for the report
        print(
            f"ccr: internal error: {type(exc).__name__}: {exc}\n"
            "This is a bug in CCR; please report it with the script (set CCR_DEBUG=1 for the trace).",
            file=sys.stderr,
        )
        if os.environ.get("CCR_DEBUG"):
            traceback.print_exc()
        return EXIT_INTERNAL
    parser.error(f"unknown command {args.command}")
    return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
