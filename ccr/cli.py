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

from ccr.diagnostics import CCRError, Diagnostic, report_json
from ccr.fileio import write_atomic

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
    comp.add_argument(
        "--clearance",
        type=_non_negative,
        default=0.0,
        metavar="M",
        help="safety margin around each footprint for --verify, in metres (default 0)",
    )
    comp.add_argument(
        "--drift",
        type=_fraction,
        default=0.05,
        metavar="E",
        help="relative timing drift for --verify: each segment takes d(1-E)..d(1+E) (default 0.05)",
    )
    comp.add_argument("--uppaal", metavar="FILE", help="with --verify: export the timing model as UPPAAL XML")
    comp.add_argument("--tchecker", metavar="FILE", help="with --verify: export the timing model for TChecker")
    comp.add_argument(
        "--dt", type=_positive, default=0.02, metavar="S", help="sample period of the plan (default 0.02 s)"
    )
    comp.add_argument("--no-cache", action="store_true", help="re-fit every path (ignore DIR/.ccr-cache)")
    comp.add_argument("-q", "--quiet", action="store_true", help="print only diagnostics")
    from ccr.targets.ev3 import command as ev3_command

    ev3_command.add_parser(sub)
    from ccr.targets.sim import command as sim_command

    sim_command.add_parser(sub)
    from ccr.targets.ev3 import calibrate as calibrate_command

    calibrate_command.add_parser(sub)
    return parser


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
        from ccr.verify import verify

        verdict = verify(
            result,
            clearance=args.clearance,
            drift=args.drift,
            uppaal=Path(args.uppaal) if args.uppaal else None,
            tchecker=Path(args.tchecker) if args.tchecker else None,
        )
        diagnostics.extend(verdict.diagnostics)
        summary = verdict.summary
        summary_data = verdict.summary_data
        if any(d.severity == "error" for d in verdict.diagnostics):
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


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ccr`` console command."""
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "compile":
            return _compile(args)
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
