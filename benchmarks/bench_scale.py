"""How compile, geometry and drift analysis grow with the show: robots, instructions, processes.

    nice -n 15 python benchmarks/bench_scale.py --quick     # robots 2-8 x 100, instructions 50-200 x 4
    nice -n 15 python benchmarks/bench_scale.py             # robots 2-32 x 200, instructions 50-3200 x 8

Two kinds of generated show: *sparse* (``bench_compile.generate_show``: each robot in its own
cell of a 10 x 5 m stage, a ``synchronize()`` every 20 instructions) and *crowded*
(``bench_timing.show_source``: robots looping side by side, their loops meeting, a
``synchronize()`` every 25).  Two series of each: robots at a fixed number of instructions, and
instructions at a fixed number of robots.  For every show:

* ``compile``: CPU seconds of a cold ``compile_file`` (an empty fit cache), in a fresh process;
* ``geometry``: CPU seconds of ``check_geometry``; ``drift``: of ``analyze_timing`` (the drift
  analysis), both on the plan of a warm compile: the cold compile's fit cache is kept under
  ``--cache`` so that a re-run only pays for the stages it measures;
* ``MB``: the peak resident memory of the compiling process and of the verifying one
  (``resource.getrusage`` in the child, which also compiles warm before verifying);
* ``geo j2``: the wall-time speed-up of ``check_geometry(jobs=2)`` over ``jobs=1`` in the same
  process (``compile_file(jobs=...)`` gets the same column, ``cmp j2``, when it takes ``jobs``).

Figures are medians of ``--repeat`` runs (CPU time, which a loaded machine inflates less than wall
time; the speed-ups are wall time, so quote the load average with them).  Each series ends with
the fitted growth exponent of every stage (least squares on log time against log size).  A
stage that uses more than ``--timeout`` CPU seconds is stopped and shown as a timeout (the child
goes on with the next stage; a wall-time backstop, a multiple of it, catches a child stuck where
the CPU timer cannot reach); one that raises is a **crash**, and any crash makes the benchmark
exit with status 1: every generated show must verify.

Shows of more than 1,600 instructions per robot, sparse and crowded, play at ``LONG_SHOW_PACE``
(the same instructions, faster: see ``generate_show`` and ``show_source``), since at the standard
pace 8 x 3200 lasts longer than a plan may; their rows say so, and the series prints its
exponents also without them.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(HERE))

FULL_ROBOTS = (2, 4, 8, 16, 32)
FULL_INSTRUCTIONS = (50, 100, 200, 400, 800, 1600, 3200)
QUICK_ROBOTS = (2, 4, 8)
QUICK_INSTRUCTIONS = (50, 100, 200)
STAGES = ("compile", "geometry", "drift")
#: The pace (``bench_compile.generate_show``, ``bench_timing.show_source``) of shows longer than
#: 1,600 instructions per robot.  A sparse show lasts about 5 s per instruction, so 8 x 3200 at the
#: standard pace lasts 15,980 s and the frontend refuses it (``MAX_SHOW_SECONDS`` is 4 h); at 1.5
#: it lasts about 12,600 s.  A crowded one lasts about 5.2 s per instruction at pace 1 (2 x 100:
#: 524 s; the frontend refuses 8 x 3200) and 4.0 s at 1.5 (2 x 100: 396 s, so 8 x 3200 fits in
#: about 12,700 s).  Shorter shows keep pace 1: the very shows of the issue's table and of the
#: other benchmarks and tests.
LONG_SHOW_PACE = 1.5
LONG_SHOW_INSTRUCTIONS = 1600
#: A child's wall-time backstop, in CPU limits per stage it runs: at nice 15 on a machine shared
#: by eight, a stage may get a quarter of a core or less.
WALL_BACKSTOP = 6
#: Wall seconds a child may take to start (imports) on top of its backstop.
START_UP = 120.0


def show_pace(instructions: int) -> float:
    """The pace of the show (sparse or crowded) with ``instructions`` per robot."""
    return LONG_SHOW_PACE if instructions > LONG_SHOW_INSTRUCTIONS else 1.0


def show_text(kind: str, robots: int, instructions: int, seed: int = 1) -> str:
    """The generated show of one case."""
    if kind == "sparse":
        from bench_compile import generate_show

        return generate_show(robots, instructions, seed, show_pace(instructions))[0]
    from bench_timing import show_source

    return show_source(robots, instructions, seed, pace=show_pace(instructions))


# --- the child: one case, one job ------------------------------------------------------------


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _emit(record: dict[str, Any]) -> None:
    print(json.dumps(record), flush=True)


class _StageTimeout(KeyboardInterrupt):
    """A stage used up its CPU seconds.

    A KeyboardInterrupt, because that is what every layer lets through (the script runner turns
    any other BaseException into the script's own error).
    """


def _out_of_time(_signum: int, _frame: object) -> None:
    raise _StageTimeout


#: CPU seconds each stage of the child may use (``--timeout``); set by ``child_main``.
_cpu_limit = 0.0


def _measured(stage: str, run: Callable[[], object]) -> object:
    """Run one stage, print its CPU and wall seconds (or the crash or timeout), return its result.

    The limit is on this process's CPU time (``ITIMER_PROF``), not on wall time: on a shared
    machine a stage's wall time says more about the neighbours than about the stage.  A stage
    that runs out of time is reported and the child goes on with the next one.  The timer
    repeats every second after the limit, in case native code (a solver's callback) swallowed the
    first interrupt; and a stage that ends past its limit anyway counts as a timeout.
    """
    cpu, wall = time.process_time(), time.perf_counter()
    signal.setitimer(signal.ITIMER_PROF, _cpu_limit, 1.0)
    try:
        result = run()
        if time.process_time() - cpu > _cpu_limit:
            raise _StageTimeout
    except _StageTimeout:
        _emit({"stage": stage, "timeout": _cpu_limit, "wall": time.perf_counter() - wall, "mb": _peak_mb()})
        return None
    except Exception as exc:  # a crash is what the benchmark reports, whatever it is
        _emit({"stage": stage, "crash": f"{type(exc).__name__}: {exc}"[:300], "trace": traceback.format_exc()[-2000:]})
        return None
    finally:
        signal.setitimer(signal.ITIMER_PROF, 0.0)
    _emit({"stage": stage, "cpu": time.process_time() - cpu, "wall": time.perf_counter() - wall, "mb": _peak_mb()})
    return result


def _child_compile(show: Path, cache: Path, jobs_speedup: bool) -> None:
    """Cold compile into a fresh cache; keep that cache for the verifying child."""
    from ccr.compile import compile_file

    with tempfile.TemporaryDirectory(prefix="ccr-scale-") as tmp:
        _measured("compile", lambda: compile_file(show, cache_dir=Path(tmp) / "fits"))
        if not cache.exists() and (Path(tmp) / "fits").exists():
            shutil.copytree(Path(tmp) / "fits", cache)
        if jobs_speedup:
            walls = []
            for jobs in (1, 2):
                start = time.perf_counter()
                compile_file(show, cache_dir=Path(tmp) / f"fits-j{jobs}", jobs=jobs)
                walls.append(time.perf_counter() - start)
            _emit({"stage": "compile-jobs", "speedup": walls[0] / walls[1]})


def _child_verify(show: Path, cache: Path, jobs_speedup: bool) -> None:
    """Warm compile, then everything ``verify`` runs: geometry and drift timed, the rest checked."""
    from ccr.compile import compile_file
    from ccr.defaults import DEFAULT_CLEARANCE, DEFAULT_DRIFT
    from ccr.verify.geometry import check_geometry
    from ccr.verify.limits import check_limits
    from ccr.verify.summary import barrier_waits, format_summary
    from ccr.verify.timing import analyze_timing

    plan = _measured("warm", lambda: compile_file(show, cache_dir=cache).plan)
    if plan is None:
        return
    geo = _measured("geometry", lambda: check_geometry(plan, clearance=DEFAULT_CLEARANCE))  # type: ignore[arg-type]
    if geo is not None and jobs_speedup:
        walls = []
        results = []
        for jobs in (1, 2):
            start = time.perf_counter()
            results.append(check_geometry(plan, clearance=DEFAULT_CLEARANCE, jobs=jobs))  # type: ignore[arg-type]
            walls.append(time.perf_counter() - start)
        same = [repr(d) for d in results[0]] == [repr(d) for d in results[1]]
        _emit({"stage": "geometry-jobs", "speedup": walls[0] / walls[1], "same": same})
    timing = _measured("drift", lambda: analyze_timing(plan, drift=DEFAULT_DRIFT, clearance=DEFAULT_CLEARANCE))  # type: ignore[arg-type]

    def rest() -> None:
        found = list(check_limits(plan))  # type: ignore[arg-type]
        lines = timing.summary_lines() if timing is not None else []  # type: ignore[attr-defined]
        format_summary(plan, found, lines)  # type: ignore[arg-type]
        barrier_waits(plan)  # type: ignore[arg-type]

    _measured("limits-summary", rest)


def child_main(argv: Sequence[str]) -> None:
    """``--child JOB SHOW CACHE JOBS_SPEEDUP CPU_LIMIT``: one measurement in this process."""
    global _cpu_limit
    job, show, cache, speedup, limit = argv
    _cpu_limit = float(limit)
    signal.signal(signal.SIGPROF, _out_of_time)
    (_child_compile if job == "compile" else _child_verify)(Path(show), Path(cache), speedup == "1")


# --- the parent: cases, repeats, the table -----------------------------------------------------


@dataclass
class Case:
    """One generated show and what was measured on it."""

    kind: str
    robots: int
    instructions: int
    cpu: dict[str, list[float]] = field(default_factory=dict)
    mb: dict[str, float] = field(default_factory=dict)
    failed: dict[str, str] = field(default_factory=dict)  # stage -> "crash: ..." / "timeout"
    speedup: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def pace(self) -> float:
        """The generator's pace (1 but for long shows, see ``LONG_SHOW_PACE``)."""
        return show_pace(self.instructions)

    @property
    def name(self) -> str:
        """``sparse 8 x 200``, ``sparse 8 x 3200 (pace 1.5)``."""
        paced = f" (pace {self.pace:g})" if self.pace != 1.0 else ""
        return f"{self.kind} {self.robots} x {self.instructions}{paced}"

    def seconds(self, stage: str) -> float | None:
        """Median CPU seconds of a stage, or None when it failed or was not measured."""
        if stage in self.failed or not self.cpu.get(stage):
            return None
        return statistics.median(self.cpu[stage])


def _run_child(args: list[str], timeout: float) -> tuple[list[dict[str, Any]], bool]:
    """The records a child printed, and whether it ran out of (wall) time.

    ``timeout`` is only the backstop for a child stuck where the CPU limit cannot interrupt it
    (inside one long native call, or waiting): each stage's own limit is its CPU seconds.
    """
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", *args]
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, check=False)
        out, timed_out = done.stdout, False
        if done.returncode != 0 and not out.strip():
            return [{"stage": "child", "crash": done.stderr.strip()[-300:]}], False
    except subprocess.TimeoutExpired as exc:
        raw = exc.stdout or ""
        out, timed_out = raw.decode() if isinstance(raw, bytes) else raw, True
    records = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    return records, timed_out


def _absorb(case: Case, records: list[dict[str, Any]], timed_out: bool, expected: Sequence[str]) -> None:
    seen = set()
    for rec in records:
        stage = rec["stage"]
        seen.add(stage)
        if "crash" in rec:
            case.failed[stage] = "crash: " + rec["crash"]
        elif "timeout" in rec:
            case.failed[stage] = f"timeout: more than {rec['timeout']:g} CPU s"
            key = "compile" if stage == "compile" else "verify"
            case.mb[key] = max(case.mb.get(key, 0.0), rec["mb"])
        elif "speedup" in rec:
            case.speedup[stage] = rec["speedup"]
            if rec.get("same") is False:
                case.failed[stage] = "crash: jobs=2 gave other diagnostics than jobs=1"
        else:
            case.cpu.setdefault(stage, []).append(rec["cpu"])
            key = "compile" if stage == "compile" else "verify"
            case.mb[key] = max(case.mb.get(key, 0.0), rec["mb"])
    if timed_out:
        for stage in expected:
            if stage not in seen:
                case.failed.setdefault(stage, "timeout: the child's wall-time backstop")
                break


def measure(case: Case, cache_root: Path, repeat: int, timeout: float, compile_jobs: bool, cold: bool = True) -> None:
    """Fill ``case``: cold compiles in fresh processes (``compile_jobs``: also the jobs speed-up),
    then the verifying runs (warm, from the cold compile's fits)."""
    folder = cache_root / f"{case.kind}-{case.robots}x{case.instructions}"
    folder.mkdir(parents=True, exist_ok=True)
    show = folder / "show.py"
    show.write_text(show_text(case.kind, case.robots, case.instructions), encoding="utf-8")
    fits = folder / "fits"
    limit = f"{timeout:g}"
    for i in range(repeat if cold or not fits.exists() else 0):
        speed = compile_jobs and i == 0
        job = ["compile", str(show), str(fits), "1" if speed else "0", limit]
        records, timed_out = _run_child(job, START_UP + timeout * WALL_BACKSTOP * (3 if speed else 1))
        _absorb(case, records, timed_out, ["compile"])
        if "compile" in case.failed:
            break
    for i in range(repeat):
        job = ["verify", str(show), str(fits), "1" if i == 0 else "0", limit]
        records, timed_out = _run_child(job, START_UP + timeout * WALL_BACKSTOP * 5)
        _absorb(case, records, timed_out, ["warm", "geometry", "geometry-jobs", "drift", "limits-summary"])
        if case.failed:
            break


def exponent(points: Sequence[tuple[int, float | None]]) -> float | None:
    """Least-squares slope of log(seconds) against log(size) over the measured points."""
    pts = [(math.log(n), math.log(max(s, 1e-4))) for n, s in points if s is not None]
    if len(pts) < 2:
        return None
    mx = sum(x for x, _ in pts) / len(pts)
    my = sum(y for _, y in pts) / len(pts)
    den = sum((x - mx) ** 2 for x, _ in pts)
    return sum((x - mx) * (y - my) for x, y in pts) / den if den > 0 else None


def _cell(case: Case, stage: str) -> str:
    if stage in case.failed:
        why = case.failed[stage]
        if why.startswith("crash"):
            return "**crash**"
        return "timeout (wall)" if "wall" in why else f"timeout ({why.removeprefix('timeout: ')})"
    s = case.seconds(stage)
    return "-" if s is None else f"{s:.2f}"


def _fmt(x: float | None, digits: int = 2) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def _row(c: Case) -> str:
    mb_c, mb_v = c.mb.get("compile"), c.mb.get("verify")
    return (
        f"| {c.name} | {_cell(c, 'compile')} | {_cell(c, 'geometry')} | {_cell(c, 'drift')} | "
        f"{_fmt(mb_c, 0)} | {_fmt(mb_v, 0)} | {_fmt(c.speedup.get('geometry-jobs'))} | "
        f"{_fmt(c.speedup.get('compile-jobs'))} |"
    )


def _interrupted(_signum: int, _frame: object) -> None:
    raise KeyboardInterrupt


def print_series(title: str, cases: Sequence[Case], size: Callable[[Case], int]) -> None:
    """One markdown table: a row per show, then the growth exponents."""
    print(f"\n{title}\n")
    print("| show | compile cold | geometry | drift analysis | MB compile | MB verify | geo j2 | cmp j2 |")
    print("|---|---|---|---|---|---|---|---|")
    for c in cases:
        print(_row(c))
    exps = [exponent([(size(c), c.seconds(stage)) for c in cases]) for stage in STAGES]
    print(f"| growth exponent | {' | '.join(_fmt(e) for e in exps)} | | | | |")
    if any(c.pace != 1.0 for c in cases):
        # A faster pace is a shorter show: fewer samples for the same instructions.
        standard = [c for c in cases if c.pace == 1.0]
        exps = [exponent([(size(c), c.seconds(stage)) for c in standard]) for stage in STAGES]
        print(f"| growth exponent, pace 1 only | {' | '.join(_fmt(e) for e in exps)} | | | | |")


def main() -> None:
    """Measure every case and print the tables."""
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        child_main(sys.argv[2:])
        return
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="robots 2-8 x 100, instructions 50-200 x 4")
    ap.add_argument("--repeat", type=int, default=None, help="median of this many runs (quick 1, full 3)")
    ap.add_argument("--timeout", type=float, default=None,
                    help="CPU seconds per stage (quick 120, full 900); a child's wall-time backstop is a multiple")
    ap.add_argument("--kinds", default="sparse,crowded")
    ap.add_argument("--no-cold", action="store_true",
                    help="skip the cold compiles of shows whose fits are cached (the compile column stays empty)")
    ap.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "ccr-bench-scale",
                    help="where shows and their fit caches are kept between runs")
    ap.add_argument("--only", nargs="+", metavar="KIND:RxN", default=None,
                    help="measure just these rows (crowded:8x3200 ...) as one table, without exponents")
    args = ap.parse_args()
    quick = args.quick
    repeat = args.repeat or (1 if quick else 3)
    timeout = args.timeout or (120.0 if quick else 900.0)
    if args.only:
        _measure_only(args.only, args.cache, repeat, timeout, cold=not args.no_cold)
        return
    robots, at_instr = (QUICK_ROBOTS, 100) if quick else (FULL_ROBOTS, 200)
    instructions, at_robots = (QUICK_INSTRUCTIONS, 4) if quick else (FULL_INSTRUCTIONS, 8)
    print(f"bench_scale ({'quick' if quick else 'full'}): median of {repeat}, timeout {timeout:.0f} CPU s per stage, "
          f"load average at start {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    failures: list[str] = []
    timeouts: list[str] = []
    signal.signal(signal.SIGTERM, _interrupted)
    for kind in args.kinds.split(","):
        series = (
            (f"{kind}: robots at {at_instr} instructions", [Case(kind, n, at_instr) for n in robots],
             lambda c: c.robots),
            (f"{kind}: instructions at {at_robots} robots", [Case(kind, at_robots, m) for m in instructions],
             lambda c: c.instructions),
        )
        done: dict[tuple[int, int], Case] = {}
        for title, cases, size in series:
            try:
                for i, c in enumerate(cases):
                    key = (c.robots, c.instructions)
                    if key in done:
                        cases[i] = done[key]
                        continue
                    reference = (c.robots, c.instructions) == (at_robots, at_instr)
                    measure(c, args.cache, repeat, timeout, compile_jobs=reference, cold=not args.no_cold)
                    done[key] = c
                    for stage, why in c.failed.items():
                        (failures if why.startswith("crash") else timeouts).append(f"{c.name}: {stage}: {why}")
                    print(f"  measured {_row(c)}", file=sys.stderr, flush=True)
            except KeyboardInterrupt:
                # Stopped (Ctrl-C, or SIGTERM when the budget ran out): what was measured is kept.
                measured = [c for c in cases if (c.robots, c.instructions) in done]
                print_series(f"{title} (INTERRUPTED: {len(cases) - len(measured)} shows not measured)", measured, size)
                print(f"\nload average at the interruption {os.getloadavg()[0]:.1f}")
                _print_failures(timeouts, failures)
                sys.exit(130)
            print_series(title, cases, size)
    print(f"\nload average at the end {os.getloadavg()[0]:.1f}")
    _print_failures(timeouts, failures)


def _measure_only(rows: Sequence[str], cache: Path, repeat: int, timeout: float, cold: bool) -> None:
    """``--only``: the named rows, each measured as in the full table (a jobs speed-up included)."""
    cases = []
    for spec in rows:
        kind, _, size = spec.partition(":")
        if kind not in ("sparse", "crowded") or "x" not in size:
            raise SystemExit(f"bench_scale: --only takes sparse:RxN or crowded:RxN, not {spec!r}")
        robots, instructions = (int(v) for v in size.split("x"))
        cases.append(Case(kind, robots, instructions))
    print(f"bench_scale (only {', '.join(rows)}): median of {repeat}, timeout {timeout:.0f} CPU s per stage, "
          f"load average at start {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    failures: list[str] = []
    timeouts: list[str] = []
    for c in cases:
        measure(c, cache, repeat, timeout, compile_jobs=True, cold=cold)
        for stage, why in c.failed.items():
            (failures if why.startswith("crash") else timeouts).append(f"{c.name}: {stage}: {why}")
        print(f"  measured {_row(c)}", file=sys.stderr, flush=True)
    print("\n| show | compile cold | geometry | drift analysis | MB compile | MB verify | geo j2 | cmp j2 |")
    print("|---|---|---|---|---|---|---|---|")
    for c in cases:
        print(_row(c))
    print(f"\nload average at the end {os.getloadavg()[0]:.1f}")
    _print_failures(timeouts, failures)


def _print_failures(timeouts: list[str], failures: list[str]) -> None:
    """The runaway stages, then the crashes (which make the benchmark fail)."""
    if timeouts:
        print("\nTIMEOUTS (runaway stages; the other stages of the show were still measured):")
        for t in timeouts:
            print(f"  {t}")
    if failures:
        print("\nFAILURES (a generated show must verify):")
        for f in failures:
            print(f"  {f}")
        sys.exit(1)


if __name__ == "__main__":
    main()
