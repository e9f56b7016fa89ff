"""Compile time of the largest example and of a generated large show, as seconds and as ratios.

    python benchmarks/bench_compile.py [--robots 8 --instructions 200 --seed 1 --repeat 3]

Two shows are compiled: the example with the most instructions in ``examples/``, and a show
generated deterministically from ``--seed``: ``--robots`` robots with ``--instructions``
instructions each (a mix of move, moveBacking, the four circles, wait and moveTo), each robot in
its own cell of the 10 x 5 m stage, with a ``synchronize()`` after every 20 instructions of each
robot.  For each show the script is compiled

* ``frontend``: only running the script into a ``Script`` (``run_script``): the plain cost of
  executing the Python file and recording it, the floor of any compile;
* ``cold``: ``compile_file`` with an empty path cache folder (every path fitted and stored);
* ``warm``: ``compile_file`` again with the cache the cold run filled (what a director pays
  after editing one line);
* ``no cache``: ``compile_file`` without a cache folder;

plus the stage split of a cold compile (lower, optimize, schedule), and (issue 13, ``--parallel``)

* ``cold --jobs 1`` / ``cold --jobs N``: ``compile_file`` with an empty cache, fitting in this
  process or in a pool of N processes (N = ``--jobs``, default 2); the ratio is the pool's gain;
* ``ccr compile`` end to end, as a user runs it (a fresh interpreter, the worker process, the
  plan written): cold with ``--jobs 1``, cold with ``--jobs N``, and warm (the same command
  again, nothing changed), with the ratios ``--jobs 1 / --jobs N`` and ``cold / warm``.

Times are the best of
``--repeat`` runs (each cold run gets a fresh cache folder).  Ratios against references in the
same process make figures comparable across machines: ``cold/warm`` is the cache's gain,
``cold/frontend`` and ``warm/frontend`` what compiling costs beyond running the script.  A tiny
warm-up compile first keeps one-time start-up (imports, solver set-up) out of every figure.
"""

from __future__ import annotations

import argparse
import math
import os
import random
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ccr.compile import compile_file, compile_script

try:  # the plan written inside the compile, as `ccr compile` does (absent in older trees)
    from ccr.compile import compile_to_file
except ImportError:
    compile_to_file = None  # type: ignore[assignment]
from ccr.frontend.runner import run_script
from ccr.ir import Instruction
from ccr.ir.robot_types import EV3
from ccr.optimize import Workers, cc_fit, optimize
from ccr.optimize.cache import PathCache
from ccr.schedule import schedule
from ccr.timeline import lower

ROOT = Path(__file__).resolve().parent.parent
STAGE_WIDTH, STAGE_DEPTH = 10.0, 5.0
#: Each robot stays within this distance of its cell's centre (x and y separately), so cells of
#: 2.5 m leave neighbours about 0.5 m apart plus the EV3 footprint's half-diagonal.
REACH = 0.75
SYNC_EVERY = 20
#: The fastest ``pace`` of :func:`generate_show`: the EV3's top straight-line speed over its standard.
MAX_PACE = round(EV3.max_speed / EV3.std_speed, 2)


# --- the generated show ---------------------------------------------------------------------


@dataclass
class _Pose:
    x: float
    y: float
    h: float  # compass degrees


def _right(h: float) -> tuple[float, float]:
    """The unit vector to the robot's right at compass heading ``h`` (east when facing north)."""
    r = math.radians(h)
    return math.cos(r), -math.sin(r)


def _ahead(h: float) -> tuple[float, float]:
    r = math.radians(h)
    return math.sin(r), math.cos(r)


def _circle_end(p: _Pose, radius: float, angle: float, side: str, gear: int) -> tuple[_Pose, tuple[float, float]]:
    """Exact end pose and centre of a circle instruction (centre on ``side``, driving ``gear``)."""
    sign = 1.0 if side == "right" else -1.0
    rx, ry = _right(p.h)
    cx, cy = p.x + sign * radius * rx, p.y + sign * radius * ry
    # Clockwise when the centre is on the right and driving forward; each flip reverses it.
    h1 = p.h + sign * gear * angle
    ex, ey = _right(h1)
    return _Pose(cx - sign * radius * ex, cy - sign * radius * ey, h1), (cx, cy)


@dataclass
class _Generator:
    """The generator's state: its random stream and each robot's cell centre and exact pose."""

    rng: random.Random
    centres: list[tuple[float, float]]
    poses: list[_Pose]
    pace: float = 1.0

    def _inside(self, i: int, x: float, y: float, margin: float = 0.0) -> bool:
        cx, cy = self.centres[i]
        return abs(x - cx) <= REACH - margin and abs(y - cy) <= REACH - margin

    def _straight(self, i: int) -> str | None:
        p = self.poses[i]
        d = round(self.rng.uniform(0.1, 0.6), 2)
        gear = 1 if self.rng.random() < 0.6 else -1
        ax, ay = _ahead(p.h)
        x, y = p.x + gear * d * ax, p.y + gear * d * ay
        if not self._inside(i, x, y):
            return None
        self.poses[i] = _Pose(x, y, p.h)
        return f"{'move' if gear == 1 else 'moveBacking'}(r{i}, {d:g})"

    def _circle(self, i: int) -> str | None:
        rng = self.rng
        radius = round(rng.uniform(0.25, 0.4), 2)
        angle = rng.choice((90, 180, 270, 360))
        side = rng.choice(("right", "left"))
        gear = 1 if rng.random() < 0.75 else -1
        end, (ox, oy) = _circle_end(self.poses[i], radius, angle, side, gear)
        if not (self._inside(i, ox, oy, radius) and self._inside(i, end.x, end.y)):
            return None
        self.poses[i] = end
        name = "circle" + side.capitalize() + ("Backing" if gear == -1 else "")
        control = rng.choice(("", "", ', "+_-"', ', "="'))
        return f"{name}(r{i}, {radius:g}, {angle}{control})"

    def _move_to(self, i: int) -> str | None:
        # A target in the inner part of the cell: the fitted path may swing out by about
        # two turning radii, which REACH leaves room for.
        # Rounded as written into the script, so the tracked pose is the script's pose.
        rng, p = self.rng, self.poses[i]
        cx, cy = self.centres[i]
        x = round(cx + rng.uniform(-0.3, 0.3), 4)
        y = round(cy + rng.uniform(-0.3, 0.3), 4)
        h = rng.choice((0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0))
        if math.hypot(x - p.x, y - p.y) < 0.3:
            return None
        kind = rng.choice(("moveTo", "moveTo", "moveToBacking"))
        extra = rng.choice(("", "", ", smart", ', "++__--"')) if kind == "moveTo" else ""
        self.poses[i] = _Pose(x, y, h)
        return f"{kind}(r{i}, {x:.4f}, {y:.4f}, {h:g}{extra})"

    def next_instruction(self, i: int) -> str:
        """Robot ``i``'s next instruction; it keeps the robot inside its cell."""
        for _ in range(50):
            roll = self.rng.random()
            if roll < 0.25:
                line = self._straight(i)
            elif roll < 0.55:
                line = self._circle(i)
            elif roll < 0.7:
                # Divided by the pace, not drawn differently: the random stream stays the same.
                line = f"wait(r{i}, {round(self.rng.uniform(0.2, 2.0) / self.pace, 1):g})"
            else:
                line = self._move_to(i)
            if line is not None:
                return line
        return f"wait(r{i}, 0.5)"


def generate_show(
    robots: int, instructions: int, seed: int, pace: float = 1.0
) -> tuple[str, list[tuple[float, float, float]]]:
    """The text of a deterministic CCRScript show and each robot's final pose (x, y, heading).

    The same arguments give the same text.  The generator tracks every pose exactly as lowering
    does, which is how it keeps each robot inside its cell.

    ``pace`` above 1 plays the same moves faster: the show sets every robot's top speed,
    acceleration and deceleration to ``pace`` times the EV3's standard ones and divides every
    wait by it.  The instructions and the random stream are those of ``pace=1`` (the default,
    whose text carries no speed line at all); only the show's duration shrinks: by a fifth at
    pace 1.5 (8 x 200: 967 s at pace 1, 760 s at 1.5), less than 1 / pace because the curves'
    speed caps and the jerk limit do not scale.  A sparse show lasts about 5 s per instruction,
    so 3,200 instructions at pace 1 (15,980 s) do not fit into ``MAX_SHOW_SECONDS`` (4 h);
    ``bench_scale`` plays them at ``LONG_SHOW_PACE``.
    """
    if not 1.0 <= pace <= MAX_PACE:
        raise ValueError(f"pace must be between 1 and {MAX_PACE:g} (the EV3's top speed), got {pace:g}")
    gen = _Generator(random.Random(seed), [], [], pace)
    cols = math.ceil(robots / 2) if robots > 1 else 1
    rows = 1 if robots == 1 else 2
    cell_w, cell_d = STAGE_WIDTH / cols, STAGE_DEPTH / rows
    lines = [
        f'"""Generated by benchmarks/bench_compile.py: {robots} robots x {instructions} instructions, seed {seed}'
        + (f", pace {pace:g}" if pace != 1.0 else "")
        + '."""',
        "from ccr import *",
        "",
        f"scene(width={STAGE_WIDTH:g}, depth={STAGE_DEPTH:g})",
        "",
    ]
    if pace != 1.0:
        lines[-1:-1] = [
            f"maxSpeed({EV3.std_speed * pace:.4g})",
            f"acceleration({EV3.std_acceleration * pace:.4g})",
            f"deceleration({EV3.std_deceleration * pace:.4g})",
        ]
    for i in range(robots):
        cx = round(-STAGE_WIDTH / 2 + cell_w * (i % cols + 0.5), 4)
        cy = round(cell_d * (i // cols + 0.5), 4)
        heading = gen.rng.choice((0.0, 90.0, 180.0, 270.0))
        gen.centres.append((cx, cy))
        gen.poses.append(_Pose(cx, cy, heading))
        lines.append(f'r{i} = robot("R{i}", color({40 + 25 * i % 200}, {200 - 20 * i % 180}, {120 + 15 * i % 120}))')
        lines.append(f"initialPose(r{i}, {cx:.4f}, {cy:.4f}, {heading:g})")
    lines.append("")
    for block_start in range(0, instructions, SYNC_EVERY):
        block = min(SYNC_EVERY, instructions - block_start)
        # Interleave the robots' instructions as a director would write parallel action.
        for _ in range(block):
            lines.extend(gen.next_instruction(i) for i in range(robots))
        lines.append("synchronize()")
    return "\n".join(lines) + "\n", [(p.x, p.y, p.h) for p in gen.poses]


# --- measuring -----------------------------------------------------------------------------


def best_of(repeat: int, run: Callable[[], object]) -> float:
    """The fastest of ``repeat`` runs of ``run`` in seconds (the least disturbed by other jobs)."""
    best = math.inf
    for _ in range(repeat):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return best


def count_instructions(path: Path) -> int:
    """Movement instructions the script records (what a compile has to fit and profile)."""
    return sum(isinstance(e, Instruction) for e in run_script(path).events)


def measure(path: Path, repeat: int) -> dict[str, float]:
    """Seconds of each way of compiling ``path`` (see the module docstring)."""
    out: dict[str, float] = {}
    out["frontend"] = best_of(repeat, lambda: run_script(path))
    with tempfile.TemporaryDirectory(prefix="ccr-bench-") as tmp:
        runs = iter(range(10_000))

        def cold() -> None:
            compile_file(path, cache_dir=Path(tmp) / f"cold{next(runs)}")

        out["cold"] = best_of(repeat, cold)
        warm_dir = Path(tmp) / "warm"
        compile_file(path, cache_dir=warm_dir)
        out["warm"] = best_of(repeat, lambda: compile_file(path, cache_dir=warm_dir))
        out["no cache"] = best_of(repeat, lambda: compile_file(path))
        # One cold compile split by stage, on a fresh cache like the cold figure.
        script = run_script(path)
        t0 = time.perf_counter()
        timeline = lower(script)
        t1 = time.perf_counter()
        motions = optimize(timeline, cache=PathCache(Path(tmp) / "stages"))
        t2 = time.perf_counter()
        schedule(timeline, motions.by_robot)
        t3 = time.perf_counter()
        out["lower"], out["optimize"], out["schedule"] = t1 - t0, t2 - t1, t3 - t2
    return out


def check_generated(path: Path, finals: list[tuple[float, float, float]]) -> tuple[int, float, float]:
    """Compile the generated show once and check it is the show the generator meant.

    Returns (segments, show time, worst distance between a segment's planned end and its exact
    end pose); raises if lowering's final poses differ from the generator's (the lanes would not
    be what the generator ensured).
    """
    plan = compile_file(path).plan
    segments = sum(len(rp.segments) for rp in plan.robots)
    worst = 0.0
    for rp, (x, y, h) in zip(plan.robots, finals, strict=True):
        last = rp.segments[-1].segment.end_pose
        dh = (last.heading - h + 180.0) % 360.0 - 180.0
        if math.hypot(last.x - x, last.y - y) > 1e-6 or abs(dh) > 1e-6:
            raise AssertionError(f"{rp.name}: lowering ends at {last}, the generator at {(x, y, h)}")
        ends = rp.state_at(np.array([ps.t_end for ps in rp.segments]))
        exact = np.array([(ps.segment.end_pose.x, ps.segment.end_pose.y) for ps in rp.segments])
        worst = max(worst, float(np.max(np.hypot(ends.x - exact[:, 0], ends.y - exact[:, 1]))))
    return segments, plan.duration, worst


def _cli(show: Path, out: Path, *flags: str) -> float:
    """Seconds of one ``python -m ccr.cli compile`` run, as a user runs it."""
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "ccr.cli", "compile", str(show), "--out", str(out), "-q", *flags],
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    return time.perf_counter() - start


def measure_parallel(path: Path, repeat: int, jobs: int) -> dict[str, float]:
    """Seconds of cold compiles in one process and in ``jobs`` processes, and of ``ccr compile``
    cold and warm, end to end; the runs of each repetition alternate, so load hits all alike."""
    keys = ("cold j1", "cold jN", "cli cold j1", "cli cold jN", "cli warm")
    out = dict.fromkeys(keys, math.inf)
    with tempfile.TemporaryDirectory(prefix="ccr-bench-") as tmp:
        for n in range(repeat):
            base = Path(tmp) / str(n)
            runs: dict[str, Callable[[], object]] = {
                "cold j1": partial(compile_file, path, cache_dir=base / "a", jobs=1),
                "cold jN": partial(compile_file, path, cache_dir=base / "b", jobs=jobs),
                "cli cold j1": partial(_cli, path, base / "c", "--jobs", "1"),
                "cli cold jN": partial(_cli, path, base / "d", "--jobs", str(jobs)),
                "cli warm": partial(_cli, path, base / "c", "--jobs", str(jobs)),
            }
            for key in keys:
                out[key] = min(out[key], best_of(1, runs[key]))
    return out


def _timed(function: Callable[[list[Any]], list[Any]], batch: list[Any]) -> list[tuple[Any, int, float]]:
    """Run a work unit and tag each result with the process and its share of the CPU seconds."""
    start = time.process_time()
    results = function(batch)
    share = (time.process_time() - start) / max(1, len(results))
    return [(r, os.getpid(), share) for r in results]


class _TimedWorkers(Workers):
    """Workers that add up, per map, the CPU seconds of the busiest worker process: the part of
    the critical path that runs in parallel, as it would take on idle cores."""

    def __init__(self, jobs: int) -> None:
        super().__init__(jobs)
        self.critical = 0.0
        self.total = 0.0

    def map(self, function: Any, items: Any, on_done: Any = None) -> list[Any]:
        rows = super().map(partial(_timed, function), items, on_done)
        per_process: dict[int, float] = {}
        for _, pid, cpu in rows:
            if pid != os.getpid():  # a small batch runs here: the parent's own CPU counts it
                per_process[pid] = per_process.get(pid, 0.0) + cpu
        self.critical += max(per_process.values(), default=0.0)
        self.total += sum(per_process.values())
        return [r for r, _, _ in rows]


def measure_critical_path(path: Path, jobs: int) -> dict[str, float]:
    """CPU seconds of a cold compile in one process, and of one in ``jobs`` processes split into
    the parent's own and the busiest worker's per wave: their sum is the wall time on idle cores.

    On a loaded machine a wall-clock ratio measures the other jobs more than the pool; CPU
    seconds per process do not depend on how many others wait for a core.
    """
    start = time.process_time()
    script = run_script(path)
    script_cpu = time.process_time() - start
    if compile_to_file is not None:
        return _critical_path_to_file(path, jobs, script_cpu)
    with tempfile.TemporaryDirectory(prefix="ccr-bench-") as tmp:
        # Each run builds its solvers as a fresh `ccr compile` does (forked workers would
        # otherwise inherit those an earlier run built).
        cc_fit._SOLVERS.clear()
        start = time.process_time()
        result = compile_script(script, cache=PathCache(Path(tmp) / "serial"))
        serial = time.process_time() - start
        start = time.process_time()
        result.plan.dumps()
        dumps_cpu = time.process_time() - start
        cc_fit._SOLVERS.clear()
        workers = _TimedWorkers(jobs)
        with workers:
            start = time.process_time()
            compile_script(script, cache=PathCache(Path(tmp) / "pool"), workers=workers)
            parent = time.process_time() - start
    return {
        "serial cpu": serial,
        "parent cpu": parent,
        "critical": workers.critical,
        "workers cpu": workers.total,
        "script cpu": script_cpu,
        "dumps cpu": dumps_cpu,
        "import cpu": import_cpu(),
    }


def _critical_path_to_file(path: Path, jobs: int, script_cpu: float) -> dict[str, float]:
    """:func:`measure_critical_path` of ``ccr compile``'s own call, :func:`ccr.compile.compile_to_file`:
    the plan is written inside the compile (its robots sampled and rendered by the pool with
    ``--jobs N``), so ``plan.dumps()`` is no separate serial step; the script's run is
    subtracted from the parent's CPU (it is counted once, as "running the script")."""
    assert compile_to_file is not None
    with tempfile.TemporaryDirectory(prefix="ccr-bench-") as tmp:
        cc_fit._SOLVERS.clear()
        start = time.process_time()
        compile_to_file(path, Path(tmp) / "serial.json", cache_dir=Path(tmp) / "serial")
        serial = time.process_time() - start - script_cpu
        cc_fit._SOLVERS.clear()
        workers = _TimedWorkers(jobs)
        with workers:
            start = time.process_time()
            compile_to_file(path, Path(tmp) / "pool.json", cache_dir=Path(tmp) / "pool", workers=workers)
            parent = time.process_time() - start - script_cpu
        same = (Path(tmp) / "serial.json").read_bytes() == (Path(tmp) / "pool.json").read_bytes()
    if not same:
        raise SystemExit("the plans of one process and of the pool differ")
    return {
        "serial cpu": serial,
        "parent cpu": parent,
        "critical": workers.critical,
        "workers cpu": workers.total,
        "script cpu": script_cpu,
        "dumps cpu": 0.0,
        "import cpu": import_cpu(),
    }


def import_cpu() -> float:
    """CPU seconds a fresh interpreter spends importing what ``ccr compile`` needs (serial)."""
    code = (
        "import time; s = time.process_time(); import ccr.cli, ccr.compile, ccr.optimize.cc_fit, casadi; "
        "print(time.process_time() - s)"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, env=env)
    return float(out.stdout)


def report_parallel(name: str, jobs: int, t: dict[str, float]) -> None:
    """Print :func:`measure_parallel`'s figures and ratios."""
    print(f"\n{name}: fitting in parallel, {jobs} processes (best of the runs)")
    print(f"  compile_file cold --jobs 1 {t['cold j1']:8.3f} s, --jobs {jobs} {t['cold jN']:8.3f} s: "
          f"ratio {t['cold j1'] / t['cold jN']:.2f}")
    print(f"  ccr compile  cold --jobs 1 {t['cli cold j1']:8.3f} s, --jobs {jobs} {t['cli cold jN']:8.3f} s: "
          f"ratio {t['cli cold j1'] / t['cli cold jN']:.2f}")
    print(f"  ccr compile  warm, unchanged {t['cli warm']:8.3f} s: cold --jobs 1 / warm "
          f"{t['cli cold j1'] / t['cli warm']:.1f}, cold --jobs {jobs} / warm {t['cli cold jN'] / t['cli warm']:.1f}")
    report_critical_path(None, jobs, t)


def report_critical_path(name: str | None, jobs: int, t: dict[str, float]) -> None:
    """Print :func:`measure_critical_path`'s figures, Amdahl's cap and the load (under ``name``)."""
    if name is not None:
        print(f"\n{name}: fitting in parallel, {jobs} processes (CPU seconds, critical-path model)")
    if "serial cpu" in t:
        idle = t["parent cpu"] + t["critical"]
        print(
            f"  CPU of a cold compile (script run excluded): one process {t['serial cpu']:.3f} s; {jobs} processes: "
            f"parent {t['parent cpu']:.3f} s + busiest worker per wave {t['critical']:.3f} s = {idle:.3f} s "
            f"on idle cores: ratio {t['serial cpu'] / idle:.2f}; all workers {t['workers cpu']:.3f} s "
            f"(the pool's overhead: {(t['parent cpu'] + t['workers cpu']) / t['serial cpu']:.2f}x the CPU)"
        )
    if "script cpu" in t:
        # Amdahl: what runs in one process whatever --jobs is, against the whole end to end.
        serial_part = t["import cpu"] + t["script cpu"] + t["parent cpu"] + t["dumps cpu"]
        one = t["import cpu"] + t["script cpu"] + t["serial cpu"] + t["dumps cpu"]
        many = serial_part + t["critical"]
        cap = one / serial_part
        print(
            f"  serial in every run: imports {t['import cpu']:.3f} s, running the script {t['script cpu']:.3f} s, "
            f"the parent's share of compiling {t['parent cpu']:.3f} s, plan.dumps() {t['dumps cpu']:.3f} s "
            f"= {serial_part:.3f} s of {one:.3f} s ({serial_part / one:.0%}); end to end on idle cores "
            f"{one:.3f} s / {many:.3f} s: ratio {one / many:.2f}; Amdahl's cap with {jobs} cores "
            f"{one / (serial_part + (one - serial_part) / jobs):.2f}, with any number {cap:.1f}"
        )
    print(f"  load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")


def warm_up() -> None:
    """Compile a two-line show so imports and one-time solver set-up are paid before measuring."""
    with tempfile.TemporaryDirectory(prefix="ccr-bench-") as tmp:
        show = Path(tmp) / "warmup.py"
        show.write_text(
            "from ccr import *\nscene(width=10, depth=5)\nr = robot('R', color(1, 2, 3))\n"
            "initialPose(r, 0, 1, north)\nmoveTo(r, 1, 2, east)\ncircleRight(r, 0.5, 90)\n",
            encoding="utf-8",
        )
        compile_file(show)


def largest_example() -> tuple[Path, int]:
    """The example with the most recorded movement instructions."""
    sizes = [(count_instructions(p), p) for p in sorted((ROOT / "examples").glob("*.py"))]
    n, path = max(sizes)
    return path, n


def report(name: str, instructions: int, t: dict[str, float]) -> None:
    print(f"\n{name} ({instructions} instructions)")
    for key in ("frontend", "cold", "warm", "no cache"):
        print(f"  {key:<9} {t[key]:8.3f} s")
    print(
        f"  stages of a cold compile: lower {t['lower']:.3f} s, optimize {t['optimize']:.3f} s, "
        f"schedule {t['schedule']:.3f} s"
    )
    print(
        f"  ratios: cold/warm {t['cold'] / t['warm']:.2f}, cold/frontend {t['cold'] / t['frontend']:.1f}, "
        f"warm/frontend {t['warm'] / t['frontend']:.1f}, no-cache/cold {t['no cache'] / t['cold']:.2f}"
    )


def main() -> None:
    """Measure and print."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robots", type=int, default=8)
    ap.add_argument("--instructions", type=int, default=200, help="instructions per robot")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--repeat", type=int, default=3, help="best of this many runs per figure")
    ap.add_argument("--keep", metavar="FILE", help="also write the generated show to FILE")
    ap.add_argument("--parallel", action="store_true", help="only the --jobs and end-to-end figures (issue 13)")
    ap.add_argument("--jobs", type=int, default=2, help="processes of the parallel runs (default 2)")
    ap.add_argument(
        "--model-only",
        action="store_true",
        help="with --parallel: only the CPU figures (critical path), not the wall times a loaded machine spoils",
    )
    args = ap.parse_args()

    warm_up()
    if args.parallel:
        text, _ = generate_show(args.robots, args.instructions, args.seed)
        with tempfile.TemporaryDirectory(prefix="ccr-bench-") as tmp:
            show = Path(tmp) / "generated_show.py"
            show.write_text(text, encoding="utf-8")
            name = f"generated show: {args.robots} robots x {args.instructions} instructions, seed {args.seed}"
            figures = measure_critical_path(show, args.jobs)
            if args.model_only:
                report_critical_path(name, args.jobs, figures)
            else:
                figures.update(measure_parallel(show, args.repeat, args.jobs))
                report_parallel(name, args.jobs, figures)
        return
    example, n_example = largest_example()
    report(f"largest example: {example.relative_to(ROOT)}", n_example, measure(example, args.repeat))

    text, finals = generate_show(args.robots, args.instructions, args.seed)
    if args.keep:
        Path(args.keep).write_text(text, encoding="utf-8")
    with tempfile.TemporaryDirectory(prefix="ccr-bench-") as tmp:
        show = Path(tmp) / "generated_show.py"
        show.write_text(text, encoding="utf-8")
        segments, duration, worst = check_generated(show, finals)
        name = f"generated show: {args.robots} robots x {args.instructions} instructions, seed {args.seed}"
        print(
            f"\n{name}: {segments} segments, show time {duration:.1f} s, "
            f"worst sampled end-pose error {worst * 1000:.3f} mm"
        )
        report(name, segments, measure(show, args.repeat))


if __name__ == "__main__":
    main()
