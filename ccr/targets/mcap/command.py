"""``ccr export mcap PLAN_OR_SCRIPT -o show.mcap``: the command-line side of the MCAP target."""

from __future__ import annotations

import argparse
import sys
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ccr.cli import EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_OK, jobs_option
from ccr.diagnostics import CCRError
from ccr.fileio import write_atomic

if TYPE_CHECKING:
    from ccr.targets.mcap.show import Show

#: The path-fit cache that ``ccr compile`` fills with its default ``--out``: reusing it makes an
#: export right after a compile cost no fitting.
DEFAULT_CACHE = Path("out") / ".ccr-cache"


def add_parser(subparsers: Any) -> None:
    """Register ``ccr export mcap``."""
    export = subparsers.add_parser(
        "export",
        help="export a plan for outside tools (mcap: Foxglove logs)",
        description="Export a compiled show for outside tools.",
    )
    formats = export.add_subparsers(dest="format", required=True, metavar="FORMAT")
    mcap = formats.add_parser(
        "mcap",
        help="an MCAP log for Foxglove, with a layout file beside it",
        description="Write the show as an MCAP file that Foxglove opens as it is: the stage and the "
        "robots in 3D, each robot's pose, speed and wheel speeds, and every diagnostic in the log; "
        "and a Foxglove layout (3D scene, wheel plots, log) beside it.",
    )
    mcap.add_argument("input", metavar="PLAN_OR_SCRIPT", help="a show script (.py) or a plan.json")
    mcap.add_argument("-o", "--output", default="show.mcap", metavar="FILE", help="the MCAP file (default show.mcap)")
    mcap.add_argument(
        "--executed",
        metavar="FILE",
        help="also write a recording of a run (executed.json: plan.json's sample format) under /executed/...",
    )
    mcap.add_argument("--verify", action="store_true", help="verify the plan first and log what it finds too")
    mcap.add_argument(
        "--start",
        metavar="ISO",
        help="the instant the show starts, e.g. 2026-12-15T19:30:00+01:00 "
        "(default: the Unix epoch, so log times read as show time)",
    )
    mcap.add_argument("--no-layout", action="store_true", help="do not write the Foxglove layout beside the file")
    mcap.add_argument(
        "--no-cache", action="store_true", help="re-fit every path (ignore out/.ccr-cache, which ccr compile fills)"
    )
    mcap.add_argument("-q", "--quiet", action="store_true", help="print only diagnostics")
    jobs_option(mcap, "fit a script's paths in N processes")
    mcap.set_defaults(run=run)


def layout_path(output: Path) -> Path:
    """Where the layout goes: ``show.mcap`` -> ``show.layout.json``."""
    return output.with_name(output.stem + ".layout.json")


def run(args: argparse.Namespace) -> int:
    """Run ``ccr export mcap``; returns the exit code."""
    from ccr.targets.mcap.layout import layout_text
    from ccr.targets.mcap.show import ShowInputError
    from ccr.targets.mcap.writer import write_mcap

    output = Path(args.output)
    problem = _output_problem(args, output)
    if problem:
        # Checked before any work: an output must never replace the show it was made from.
        print(f"ccr: error: {problem}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        start_ns = _start_ns(args.start) if args.start else 0
        show = _show(args)
    except CCRError as exc:
        for d in exc.diagnostics:
            print(d.format(), file=sys.stderr)
        return EXIT_INTERNAL if any(d.code == "internal-error" for d in exc.diagnostics) else EXIT_BAD_INPUT
    except ShowInputError as exc:
        print(f"ccr: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        size = write_mcap(show, output, start_ns)
        if not args.no_layout:
            write_atomic(layout_path(output), layout_text(show))
    except OSError as exc:
        print(f"ccr: error: cannot write {output}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if not args.quiet:
        extra = f" and {len(show.executed)} recorded" if show.executed else ""
        print(
            f"wrote {output} ({size / 1024:.0f} KiB): {len(show.robots)} robots planned{extra}, "
            f"{show.duration:.2f} s, {len(show.logs)} log lines"
            + ("" if args.no_layout else f"; layout {layout_path(output)}")
        )
    return EXIT_OK


def _show(args: argparse.Namespace) -> Show:
    """The plan (compiled or loaded), its findings printed, and the recording if one is given."""
    from ccr.compile import plan_of
    from ccr.targets.mcap.show import read_json, show_of, with_executed

    plan = plan_of(args.input, cache_dir=None if args.no_cache else DEFAULT_CACHE, jobs=args.jobs)
    diagnostics = list(plan.diagnostics)
    if args.verify:
        from ccr.verify import verify

        diagnostics.extend(verify(plan).diagnostics)
    for d in diagnostics:
        print(d.format(), file=sys.stderr)
    show = show_of(plan, diagnostics)
    if args.executed:
        show = with_executed(show, read_json(args.executed, "recording"), args.executed)
    return show


def _output_problem(args: argparse.Namespace, output: Path) -> str | None:
    """Why the MCAP file or its layout cannot be written where asked (``None`` if they can)."""
    from ccr.cli import output_path_problem

    inputs = {"the input": Path(args.input)}
    if args.executed:
        inputs["the --executed recording"] = Path(args.executed)
    outputs = {"-o": output}
    if not args.no_layout:
        outputs["the layout beside -o"] = layout_path(output)
    return output_path_problem(inputs, outputs)


def _start_ns(text: str) -> int:
    from ccr.targets.mcap.show import ShowInputError

    try:
        # Python 3.10's parser does not know the "Z" suffix.
        when = datetime.fromisoformat(text[:-1] + "+00:00" if text.endswith("Z") else text)
    except ValueError:
        raise ShowInputError(f"--start {text!r}: expected an ISO 8601 instant like 2026-12-15T19:30:00+01:00") from None
    if when.tzinfo is None:
        raise ShowInputError(f"--start {text!r}: give the time zone, e.g. {text}+01:00 or {text}Z")
    delta = when - datetime(1970, 1, 1, tzinfo=timezone.utc)
    if delta.total_seconds() < 0:
        raise ShowInputError(f"--start {text!r}: must not be before 1970")
    return (delta.days * 86_400 + delta.seconds) * 1_000_000_000 + delta.microseconds * 1_000
