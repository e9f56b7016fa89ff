"""The ``ccr`` command: parse arguments, call the library, print diagnostics, map exit codes.

Exit codes: 0 ok (warnings allowed), 1 ``--verify`` (or ``ccr verify``) found errors, or the show
``ccr run`` conducted did not end as planned (a robot was lost, show control stopped it), 2 the script,
the plan file or the command line is wrong, 3 CCR itself failed (a bug: please report it),
130 interrupted (Ctrl-C).

The work (running the script, fitting, verifying) happens in a child process and this process
writes every output file.  That is what makes the exit code trustworthy: a script that calls
``os._exit(0)`` or crashes the interpreter cannot pass for a compiled show, Ctrl-C stops at once
even while a solver that swallows SIGINT is running, and a script's ``os.chdir`` cannot move the
outputs.  Every output path is checked before the child starts.
"""

from __future__ import annotations

import argparse
import contextlib
import faulthandler
import math
import multiprocessing
import os
import signal
import sys
import threading
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from ccr.defaults import DEFAULT_CLEARANCE, DEFAULT_DRIFT, DEFAULT_DT
from ccr.diagnostics import CCRError, Diagnostic, error, one_line, report_json
from ccr.fileio import pending_file, write_atomic

if TYPE_CHECKING:
    from multiprocessing.connection import Connection
    from multiprocessing.context import ForkContext, SpawnContext
    from multiprocessing.process import BaseProcess

    from ccr.schedule import Plan

EXIT_OK = 0
EXIT_VERIFY_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3
EXIT_INTERRUPTED = 130
#: What a shell reports for a process killed by SIGPIPE: the reader of the output went away.
EXIT_BROKEN_PIPE = 141

#: The sensible ranges of the numeric flags (docs/decisions.md): a sample period from a millisecond
#: to a second, a clearance of at most ten metres (beyond it every pair of robots collides, and
#: absurd values crash the collision library).
DT_RANGE = (0.001, 1.0)
MAX_CLEARANCE = 10.0
#: More local processes than this is a typo, not a machine (a cluster is --scheduler's job).
MAX_JOBS = 1024


#: The commands this module runs itself; the targets' commands register in :func:`_parser`.
CORE_COMMANDS = ("compile", "verify")


def _parser(targets: bool = True) -> argparse.ArgumentParser:
    """The command line; without ``targets``, only :data:`CORE_COMMANDS` (for a command line that
    names one of them: the targets' modules, and what they import, are then never loaded)."""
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
        type=_dt,
        default=DEFAULT_DT,
        metavar="S",
        help=f"sample period of the plan, {DT_RANGE[0]:g} to {DT_RANGE[1]:g} s (default {DEFAULT_DT} s)",
    )
    comp.add_argument("--no-cache", action="store_true", help="re-fit every path (ignore DIR/.ccr-cache)")
    jobs_option(comp, "fit paths in N processes")
    comp.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="fit paths on the Dask distributed cluster at ADDRESS (tcp://HOST:PORT) instead of "
        "local processes; needs the extra ccr[dask]; run its workers with one thread each "
        "(dask worker ADDRESS --nthreads 1 --nworkers N). The plan is the same either way",
    )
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
    jobs_option(ver, "check robot pairs in N processes")
    ver.add_argument("-q", "--quiet", action="store_true", help="print only diagnostics")
    if not targets:
        return parser
    # Target commands register themselves and set `run` (see each target's command module).
    from ccr.targets.annotate.command import add_parser as add_annotate
    from ccr.targets.mcap.command import add_parser as add_mcap

    add_mcap(sub)
    add_annotate(sub)
    from ccr.targets.web import command as view_command

    view_command.add_parser(sub)
    from ccr.targets.ev3 import command as ev3_command

    ev3_command.add_parser(sub)
    from ccr.targets.sim import command as sim_command

    sim_command.add_parser(sub)
    ev3_command.add_calibrate_parser(sub)
    from ccr.targets.stage import command as stage_command

    stage_command.add_parser(sub)
    return parser


def _verify_options(parser: argparse.ArgumentParser, prefix: str) -> None:
    parser.add_argument(
        "--clearance",
        type=_clearance,
        default=DEFAULT_CLEARANCE,
        metavar="M",
        help=f"{prefix}safety margin around each footprint, 0 to {MAX_CLEARANCE:g} m "
        f"(default {DEFAULT_CLEARANCE:g})",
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


def jobs_option(parser: argparse.ArgumentParser, what: str) -> None:
    """Add ``-j/--jobs N`` (default: all cores) to ``parser``; the targets that compile use it too."""
    from ccr.optimize.parallel import all_cores

    parser.add_argument(
        "-j",
        "--jobs",
        type=_jobs,
        default=all_cores(),
        metavar="N",
        help=f"{what} (default: all cores, here {all_cores()}); the result is the same for every N",
    )


def _jobs(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number of processes, not {one_line(text)!r}") from None
    if not 1 <= value <= MAX_JOBS:
        raise argparse.ArgumentTypeError(f"must lie in 1..{MAX_JOBS}, not {text}")
    return value


def _dt(text: str) -> float:
    value = _float(text)
    low, high = DT_RANGE
    if not low <= value <= high:
        raise argparse.ArgumentTypeError(f"must lie in {low:g}..{high:g} s (the EV3 runs at 0.02), not {text}")
    return value


def _clearance(text: str) -> float:
    value = _float(text)
    if not 0 <= value <= MAX_CLEARANCE:
        raise argparse.ArgumentTypeError(f"must lie in 0..{MAX_CLEARANCE:g} m, not {text}")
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
        raise argparse.ArgumentTypeError(f"expected a number, not {one_line(text)!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, not {text!r}")
    return value


# --- output paths, checked before any work ------------------------------------------------------


def output_path_problem(inputs: dict[str, Path], outputs: dict[str, Path]) -> str | None:
    """Why one of ``outputs`` (flag -> path) cannot be written, or ``None`` when all can.

    An output must not be an input (the script, the plan being verified) nor another output, must
    not be a directory or a special file, and its folder must be creatable and writable.
    """
    seen: dict[str, str] = {}
    for flag, path in outputs.items():
        key = os.path.realpath(path)
        for what, source in inputs.items():
            if key == os.path.realpath(source) or _same_file(path, source):
                return f"{flag} {path} would overwrite {what}; write the output to another file"
        if key in seen:
            return f"{seen[key]} and {flag} both name {path}; give each output its own file"
        seen[key] = flag
        problem = _unwritable(path)
        if problem:
            return f"{flag} {path}: {problem}"
    return None


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def _unwritable(path: Path) -> str | None:
    if path.is_dir():
        return "is a folder; give a file name"
    if path.exists() and not path.is_file():
        return "is not a regular file"
    parent = path.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        return f"cannot be created: {parent} is a file, not a folder"
    if not os.access(parent, os.W_OK | os.X_OK):
        return f"cannot be written: no permission to write in {parent}"
    return None


def _input_problem(path: Path, what: str) -> str | None:
    """A script or plan must be a regular file: a folder or a device (/dev/zero) would never end."""
    if path.exists() and not path.is_file():
        kind = "a folder" if path.is_dir() else "not a regular file"
        return f"the {what} {path} is {kind}; give the {what}'s file name"
    return None


def _out_dir_problem(out_dir: Path) -> str | None:
    if out_dir.exists() and not out_dir.is_dir():
        return f"--out {out_dir} is a file, not a folder; give a folder for plan.json"
    return None


# --- the child process ---------------------------------------------------------------------------

Job = TypeVar("Job")


@dataclass
class Outcome:
    """What the child sends back: the finished work, or the diagnostics that stopped it."""

    errors: tuple[Diagnostic, ...] = ()
    bad_input: str | None = None  # a command-line problem found in the child (an unreachable --scheduler)
    internal: str | None = None  # "Type: message" of an exception from inside CCR
    trace: str = ""
    plan_bytes: int = 0  # the size of the plan text the child wrote into CompileJob.plan_file
    headline: str = ""  # the "compiled ..." line
    source: str = ""
    duration: float = 0.0
    diagnostics: tuple[Diagnostic, ...] = ()
    verified: bool = False
    ok: bool = True
    summary: str = ""
    summary_data: dict[str, Any] = field(default_factory=dict)
    uppaal: str | None = None
    tchecker: str | None = None


@dataclass(frozen=True)
class CompileJob:
    """The compile's arguments, as the child needs them."""

    script: str
    plan_file: str  # the absolute path of the parent's temporary file the child writes the plan into
    dt: float
    cache_dir: str | None
    quiet: bool
    verify: bool
    clearance: float
    drift: float
    export_models: bool
    jobs: int = 1
    scheduler: str | None = None
    #: The plan.json the temporary file will replace: an unchanged recompile copies it.
    plan_target: str | None = None


@dataclass(frozen=True)
class VerifyJob:
    """The verification of a plan file, as the child needs it."""

    plan: str
    clearance: float
    drift: float
    export_models: bool
    jobs: int = 1


class ChildEndedError(Exception):
    """The child process ended without sending an outcome."""

    def __init__(self, exitcode: int | None) -> None:
        super().__init__(exitcode)
        self.exitcode = exitcode


def run_in_child(work: Callable[[Job], Outcome], job: Job) -> Outcome:
    """Run ``work(job)`` in a child process and return its outcome.

    Ctrl-C here kills the child at once (it ignores SIGINT: a solver would swallow it anyway) and
    raises ``KeyboardInterrupt``; a child that ends without an outcome raises :class:`ChildEndedError`.
    The child leads its own process group, so the processes it starts to fit paths in parallel
    are killed with it.
    """
    # fork is immediate and needs no re-import; with threads running it is unsafe, so spawn then.
    forkable = "fork" in multiprocessing.get_all_start_methods() and threading.active_count() == 1
    context: ForkContext | SpawnContext = (
        multiprocessing.get_context("fork") if forkable else multiprocessing.get_context("spawn")
    )
    receiver, sender = context.Pipe(duplex=False)
    # Not a daemon: a daemonic process may not start the pool that fits paths in parallel; the
    # finally below ends it (and its group) however this function is left.
    child = context.Process(target=_child_main, args=(work, job, sender))
    try:
        child.start()
        # Both sides set the group (the classic shell idiom): whichever runs first wins the race
        # against a Ctrl-C that comes at once.  A spawned child has exec'ed already: it does it.
        if child.pid is not None:
            with contextlib.suppress(OSError):
                os.setpgid(child.pid, child.pid)
        sender.close()
        return _receive(child, receiver)
    finally:
        _kill_group(child)
        child.join()
        receiver.close()


def _kill_group(child: BaseProcess) -> None:
    """Kill the child and every process of its group (its pool's workers), if any still run."""
    pid = child.pid
    if pid is None:
        return
    try:
        leads_group = os.getpgid(pid) == pid
    except OSError:  # already reaped
        leads_group = False
    if leads_group:
        with contextlib.suppress(OSError):
            os.killpg(pid, signal.SIGKILL)
    elif child.is_alive():
        child.kill()


def _receive(child: BaseProcess, receiver: Connection) -> Outcome:
    while True:
        if receiver.poll(0.05):
            try:
                outcome = receiver.recv()
            except EOFError:  # the child closed the pipe without sending (os._exit, a crash)
                child.join()
                raise ChildEndedError(child.exitcode) from None
            if not isinstance(outcome, Outcome):
                raise ChildEndedError(child.exitcode)
            return outcome
        if not child.is_alive() and not receiver.poll(0):
            raise ChildEndedError(child.exitcode)


def _child_main(work: Callable[[Job], Outcome], job: Job, sender: Connection) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C by ending this process
    with contextlib.suppress(OSError):
        os.setpgid(0, 0)  # a group of its own, which the parent kills with every worker in it
    # Out of the terminal's foreground group, a write (the progress line) would stop the process
    # under `stty tostop`; ignoring SIGTTOU lets it write as before.
    if hasattr(signal, "SIGTTOU"):
        signal.signal(signal.SIGTTOU, signal.SIG_IGN)
    # A crash's C-level trace is for a bug report (CCR_DEBUG=1), not for every run's stderr.
    if os.environ.get("CCR_DEBUG"):
        faulthandler.enable()
    else:
        faulthandler.disable()
    try:
        outcome = work(job)
    except CCRError as exc:
        outcome = Outcome(errors=exc.diagnostics)
    except KeyboardInterrupt as exc:  # SIGINT is ignored here, so the script raised it itself
        from ccr.frontend.srcloc import traceback_srcloc

        where = traceback_srcloc(exc.__traceback__)
        outcome = Outcome(errors=(error("script-error", "the script raised KeyboardInterrupt; remove that", where),))
    except BaseException as exc:  # a bug in CCR: the parent reports it with exit 3
        outcome = Outcome(internal=f"{type(exc).__name__}: {exc}", trace=traceback.format_exc())
    sender.send(outcome)
    sender.close()


def _compile_work(job: CompileJob) -> Outcome:
    import warnings

    from ccr.compile import compile_to_file
    from ccr.optimize import WorkersError, WorkersWarning
    from ccr.progress import TerminalProgress

    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", WorkersWarning)
            # Written here, piece by piece, rather than sent: the text of a big show is hundreds of
            # megabytes, which a whole string, its pickle and the parent's copy would hold three times.
            written = compile_to_file(
                job.script,
                job.plan_file,
                dt=job.dt,
                cache_dir=job.cache_dir,
                progress=None if job.quiet else TerminalProgress(),
                jobs=job.jobs,
                scheduler=job.scheduler,
                previous=job.plan_target,
                # Verifying needs the plan itself: it is compiled (from the warm caches).
                reuse=not job.verify,
            )
    except WorkersError as exc:
        return Outcome(bad_input=str(exc))
    for seen in caught:  # a slow cluster is the user's to fix: one line, not Python's format
        if issubclass(seen.category, WorkersWarning):
            print(f"ccr: warning: {seen.message}", file=sys.stderr)
        else:
            warnings.showwarning(seen.message, seen.category, seen.filename, seen.lineno)
    outcome = Outcome(
        plan_bytes=written.plan_bytes,
        headline=written.headline,
        source=written.source,
        duration=written.duration,
        diagnostics=written.diagnostics,
    )
    if job.verify:
        assert written.plan is not None  # reuse=False: always compiled
        _add_verification(outcome, written.plan, job.clearance, job.drift, job.export_models, job.jobs)
    return outcome


def _verify_work(job: VerifyJob) -> Outcome:
    from ccr.schedule import PlanFileError, load_plan

    try:
        plan = load_plan(job.plan)
    except PlanFileError as exc:
        raise CCRError(error("script-error", str(exc))) from None
    outcome = Outcome(source=plan.source, duration=plan.duration, diagnostics=tuple(plan.diagnostics))
    _add_verification(outcome, plan, job.clearance, job.drift, job.export_models, job.jobs)
    return outcome


def _add_verification(
    outcome: Outcome, plan: Plan, clearance: float, drift: float, export_models: bool, jobs: int
) -> None:
    from ccr.verify import verify

    report = verify(plan, clearance=clearance, drift=drift, export_models=export_models, jobs=jobs)
    outcome.verified = True
    outcome.diagnostics += tuple(report.diagnostics)
    outcome.ok = report.ok
    outcome.summary = report.summary
    outcome.summary_data = report.summary_data
    outcome.uppaal = report.uppaal_xml
    outcome.tchecker = report.tchecker_text


# --- the commands ------------------------------------------------------------------------------


def _print_diagnostics(diagnostics: Sequence[Diagnostic]) -> None:
    for diag in diagnostics:
        print(diag.format(), file=sys.stderr)


def _lines(text: str) -> str:
    """A multi-line text whose lines cannot be forged by names inside it."""
    return "\n".join(one_line(line) for line in text.splitlines())


def _bad(message: str) -> int:
    print(f"ccr: error: {one_line(message)}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _model_outputs(args: argparse.Namespace) -> dict[str, Path]:
    outputs: dict[str, Path] = {}
    for flag in ("report", "uppaal", "tchecker"):
        value = getattr(args, flag)
        if value:
            outputs[f"--{flag}"] = Path(value).absolute()
    return outputs


def _compile(args: argparse.Namespace) -> int:
    if (args.uppaal or args.tchecker) and not args.verify:
        return _bad("--uppaal and --tchecker need --verify")
    out_dir = Path(args.out).absolute()
    problem = _out_dir_problem(out_dir)
    outputs = {"--out": out_dir / "plan.json", **_model_outputs(args)}
    problem = problem or _input_problem(Path(args.script), "script")
    problem = problem or output_path_problem({"the script": Path(args.script).absolute()}, outputs)
    if problem:
        return _bad(problem)
    # The child writes the plan into a temporary file beside plan.json, which this process puts
    # in place only after the child has reported success (and removes otherwise, Ctrl-C too).
    with pending_file(outputs["--out"]) as pending_plan:
        job = CompileJob(
            script=args.script,
            plan_file=str(pending_plan.temporary.absolute()),
            dt=args.dt,
            cache_dir=None if args.no_cache else str(out_dir / ".ccr-cache"),
            quiet=args.quiet,
            verify=args.verify,
            clearance=args.clearance,
            drift=args.drift,
            export_models=bool(args.uppaal or args.tchecker),
            jobs=args.jobs,
            scheduler=args.scheduler,
            plan_target=str(outputs["--out"]),
        )
        outcome = run_in_child(_compile_work, job)
        report = outputs.get("--report")
        if outcome.errors or outcome.internal or outcome.bad_input:
            return _failed(outcome, report)
        written = pending_plan.temporary.stat().st_size
        if written != outcome.plan_bytes:
            # Something in the child (a thread the script left running) wrote to the file too.
            raise RuntimeError(f"the plan file has {written} bytes, the worker wrote {outcome.plan_bytes}")
        pending_plan.commit()
    _write_results(outcome, outputs)
    if not args.quiet:
        print(f"{one_line(outcome.headline)} -> {out_dir / 'plan.json'}")
        if outcome.summary:
            print(_lines(outcome.summary))
    return EXIT_OK if outcome.ok else EXIT_VERIFY_FAILED


def _failed(outcome: Outcome, report: Path | None) -> int:
    """Print and report what stopped the child; nothing else is written."""
    if outcome.bad_input is not None:
        return _bad(outcome.bad_input)
    errors = outcome.errors
    if outcome.internal:
        errors = (error("internal-error", f"CCR failed: {outcome.internal}; this is a bug in CCR, please report it"),)
    _print_diagnostics(errors)
    if outcome.internal and os.environ.get("CCR_DEBUG"):
        print(outcome.trace, file=sys.stderr)
    if report:
        write_atomic(report, report_json(errors))
    internal = any(d.code == "internal-error" for d in errors)
    return EXIT_INTERNAL if internal else EXIT_BAD_INPUT


def _write_results(outcome: Outcome, outputs: dict[str, Path]) -> None:
    _print_diagnostics(outcome.diagnostics)
    if "--uppaal" in outputs and outcome.uppaal is not None:
        write_atomic(outputs["--uppaal"], outcome.uppaal)
    if "--tchecker" in outputs and outcome.tchecker is not None:
        write_atomic(outputs["--tchecker"], outcome.tchecker)
    if "--report" in outputs:
        extra: dict[str, object] = {"duration": outcome.duration}
        if outcome.summary_data:
            extra["summary"] = outcome.summary_data
        write_atomic(outputs["--report"], report_json(outcome.diagnostics, **extra))


def _verify_file(args: argparse.Namespace) -> int:
    outputs = _model_outputs(args)
    plan_path = Path(args.plan)
    problem = _input_problem(plan_path, "plan file")
    problem = problem or output_path_problem({"the plan": plan_path.absolute()}, outputs)
    if problem:
        return _bad(problem)
    job = VerifyJob(args.plan, args.clearance, args.drift, bool(args.uppaal or args.tchecker), args.jobs)
    outcome = run_in_child(_verify_work, job)
    if outcome.errors or outcome.internal or outcome.bad_input:
        return _failed(outcome, outputs.get("--report"))
    _write_results(outcome, outputs)
    if not args.quiet:
        print(one_line(f"verified {args.plan} (compiled from {outcome.source})"))
        print(_lines(outcome.summary))
    return EXIT_OK if outcome.ok else EXIT_VERIFY_FAILED


def _child_ended(exc: ChildEndedError) -> int:
    code = exc.exitcode
    if code is not None and code < 0:
        name = signal.Signals(-code).name if -code in signal.valid_signals() else str(-code)
        print(
            f"ccr: internal error: CCR's worker process was killed by {name} (a crash in CCR, in a library "
            "or in the script's own code, or the machine ran out of memory); please report it with the script",
            file=sys.stderr,
        )
        return EXIT_INTERNAL
    print(
        f"ccr: error: the script ended CCR's process itself (exit status {code}) before the plan was "
        "made, with os._exit() or the like; remove that call. Nothing was written.",
        file=sys.stderr,
    )
    return EXIT_BAD_INPUT


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ccr`` console command."""
    arguments = sys.argv[1:] if argv is None else list(argv)
    # `ccr compile ...` parses the same with or without the targets' subcommands (each subcommand
    # parses its own arguments); loading those would cost a warm recompile a fifth of its time.
    parser = _parser(targets=not arguments or arguments[0] not in CORE_COMMANDS)
    args = parser.parse_args(arguments)
    commands = {"compile": _compile, "verify": _verify_file}
    try:
        command = commands.get(args.command)
        if command is not None:
            return command(args)
        if hasattr(args, "run"):
            return int(args.run(args))
        if args.command == "view":
            from ccr.targets.web.command import run as run_view

            return run_view(args)
    except KeyboardInterrupt:
        print("ccr: interrupted; nothing was written", file=sys.stderr)
        return EXIT_INTERRUPTED
    except ChildEndedError as exc:
        return _child_ended(exc)
    except BrokenPipeError:
        # `ccr ... | head`: whoever read the output has stopped reading. That is not CCR failing;
        # point stdout at /dev/null so the interpreter's final flush cannot raise again.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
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
