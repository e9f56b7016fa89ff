"""``ccr annotate SCRIPT [-o FILE | --in-place]``: the command-line side of the timed script."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ccr.cli import EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_OK, jobs_option
from ccr.diagnostics import CCRError
from ccr.fileio import write_atomic_bytes

#: The path-fit cache that ``ccr compile`` fills with its default ``--out``.
DEFAULT_CACHE = Path("out") / ".ccr-cache"


def add_parser(subparsers: Any) -> None:
    """Register ``ccr annotate``."""
    parser = subparsers.add_parser(
        "annotate",
        help="write the script back with each line's planned times as a comment",
        description="Compile the script and write it back with each instruction's planned times, "
        "each synchronize's release and waits, and each user-function call's span as trailing "
        "comments (starting with '# ⏱'). Everything else is kept byte for byte; annotating again "
        "replaces the old comments. A script with an error is not touched.",
    )
    parser.add_argument("script", help="the show script (.py)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("-o", "--output", metavar="FILE", help="write the annotated script to FILE (default: stdout)")
    where.add_argument("--in-place", action="store_true", help="rewrite SCRIPT itself")
    parser.add_argument("--strip", action="store_true", help="remove the timing comments instead (no compiling)")
    parser.add_argument(
        "--no-cache", action="store_true", help="re-fit every path (ignore out/.ccr-cache, which ccr compile fills)"
    )
    jobs_option(parser, "fit paths in N processes")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run ``ccr annotate``; returns the exit code."""
    from ccr.targets.annotate.annotate import annotate_source, strip_annotations

    script = Path(args.script)
    problem = _path_problem(script, args.output)
    if problem:
        print(f"ccr: error: {problem}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        raw = script.read_bytes()
    except OSError as exc:
        print(f"ccr: error: cannot read {script}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        source = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        print(f"ccr: error: {script} is not UTF-8 text ({exc.reason} at byte {exc.start})", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.strip:
        text = strip_annotations(source)
    else:
        try:
            text = _annotated(script, source, args, annotate_source)
        except CCRError as exc:
            for d in exc.diagnostics:
                print(d.format(), file=sys.stderr)
            print(f"ccr: {script} has errors; it was not annotated", file=sys.stderr)
            return EXIT_INTERNAL if any(d.code == "internal-error" for d in exc.diagnostics) else EXIT_BAD_INPUT
    data = text.encode("utf-8")
    if args.in_place or args.output:
        target = script if args.in_place else Path(args.output)
        # Annotating an annotated script whose plan has not changed leaves the file alone.
        try:
            if not (target.is_file() and target.read_bytes() == data):
                write_atomic_bytes(target, data)
        except OSError as exc:
            print(f"ccr: error: cannot write {target}: {exc.strerror or exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
    else:
        sys.stdout.write(text)
    return EXIT_OK


def _path_problem(script: Path, output: str | None) -> str | None:
    """Why SCRIPT cannot be annotated or ``-o OUTPUT`` written (checked before compiling), or None."""
    if script.suffix == ".json":
        return (
            f"{script}: ccr annotate writes the script back, so it needs the script "
            "(plan.json does not keep which call produced what); give show.py"
        )
    if not output:
        return None
    from ccr.cli import output_path_problem

    problem = output_path_problem({"the script": script}, {"-o": Path(output)})
    if problem and "would overwrite" in problem:
        problem += "; to rewrite the script itself, use --in-place"
    return problem


def _annotated(script: Path, source: str, args: argparse.Namespace, annotate: Any) -> str:
    from ccr.compile import compile_file
    from ccr.diagnostics import error
    from ccr.frontend.runner import run_source

    result = compile_file(script, cache_dir=None if args.no_cache else DEFAULT_CACHE, jobs=args.jobs)
    for d in result.plan.diagnostics:
        print(d.format(), file=sys.stderr)
    text: str = annotate(source, result.plan, str(script))
    # The promise: the annotated script records the very same show. Running the frontend again
    # is cheap (no path fitting) and catches an annotation that changed the program.
    if run_source(text, str(script)) != result.script:
        raise CCRError(
            error(
                "internal-error",
                f"annotating {script} would change what it records; left untouched "
                "(this is a bug in CCR, please report it with the script)",
            )
        )
    return text
