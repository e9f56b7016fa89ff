"""Timing analysis (drift collisions, show-time bounds) against show size; zone-checker speed.

Shows: ``n`` robots on neighbouring loops (each loop's swept area meets its neighbours'), a mix
of moves, arcs and waits, and a ``synchronize()`` of everyone every 25 instructions.  Prints the
analysis time per size (``analyze_timing`` only: compilation excluded) and the zone checker's
symbolic states per second on the timing networks of small shows.

    python benchmarks/bench_timing.py [--quick]

``--scaling`` instead measures how the drift analysis grows (issue 13): crowded shows of 2..32
robots x 200 instructions and 8 robots x 50..800 instructions, CPU seconds of ``analyze_timing``
in a child process per show, with the fitted growth exponents (of CPU seconds, and of CPU seconds
per drift collision: the shows' density of collisions is not fixed); ``--reference REV`` runs that git
revision's code on the same plans in the same run and checks that every verdict is byte-identical.

    python benchmarks/bench_timing.py --scaling [--reference REV] [--repeat N]
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from ccr.compile import compile_source
from ccr.verify.stn import Step, TimingNetwork
from ccr.verify.timing import analyze_timing
from tests.verify.zones import explore

#: The checkout these benchmarks belong to (the new code of an old-against-new run).
ROOT = Path(__file__).resolve().parent.parent


def show_source(
    n_robots: int, n_instructions: int, seed: int = 1, sync_every: int = 25, pace: float = 1.0
) -> str:
    """A CCRScript show: robots looping side by side, a full synchronize every few instructions.

    ``pace`` above 1 plays the same loops faster, as :func:`bench_compile.generate_show` does: the
    show sets every robot's top speed, acceleration and deceleration to ``pace`` times the EV3's
    standard ones and divides every wait by it.  The instructions and the random stream are those
    of ``pace=1`` (the default, whose text carries no speed line at all), so only the duration
    shrinks; 8 x 3200 at pace 1 lasts longer than the four hours a plan holds.
    """
    from bench_compile import MAX_PACE

    from ccr.ir.robot_types import EV3

    if not 1.0 <= pace <= MAX_PACE:
        raise ValueError(f"pace must be between 1 and {MAX_PACE:g} (the EV3's top speed), got {pace:g}")
    rng = np.random.default_rng(seed)
    spacing = 1.0
    lines = ["from ccr import *", f"scene(width={n_robots * spacing + 3:.1f}, depth=6)"]
    if pace != 1.0:
        lines += [
            f"maxSpeed({EV3.std_speed * pace:.4g})",
            f"acceleration({EV3.std_acceleration * pace:.4g})",
            f"deceleration({EV3.std_deceleration * pace:.4g})",
        ]
    for i in range(n_robots):
        x0 = (i - (n_robots - 1) / 2) * spacing
        lines.append(f"r{i} = robot('R{i}', color(200, {20 * i % 255}, 90))")
        lines.append(f"initialPose(r{i}, {x0:.3f}, 2.0, north)")
    for k in range(n_instructions):
        if k and k % sync_every == 0:
            lines.append("synchronize()")
        for i in range(n_robots):
            phase = k % 4
            if phase in (0, 2):
                lines.append(f"move(r{i}, {rng.uniform(0.3, 0.8):.3f})")
            elif phase == 1:
                lines.append(f"circleRight(r{i}, {rng.uniform(0.45, 0.55):.3f}, 180)")
            else:
                if rng.uniform() < 0.3:
                    # Divided by the pace, not drawn differently: the random stream stays the same
                    # (and x / 1.0 is x: the default text is unchanged).
                    lines.append(f"wait(r{i}, {rng.uniform(0.1, 1.0) / pace:.2f})")
                lines.append(f"circleRight(r{i}, {rng.uniform(0.45, 0.55):.3f}, 180)")
    return "\n".join(lines) + "\n"


def random_network(n_robots: int, n_steps: int, seed: int) -> TimingNetwork:
    """A random chain network with a few pairwise barriers, for the zone checker."""
    rng = np.random.default_rng(seed)
    robots = [f"R{i}" for i in range(n_robots)]
    chains: dict[str, list[Step]] = {r: [] for r in robots}
    barriers: dict[int, tuple[str, ...]] = {}
    for k in range(n_steps):
        for r in robots:
            chains[r].append(Step(float(rng.integers(1, 6))))
        if k % 3 == 2:
            a, b = rng.choice(n_robots, 2, replace=False)
            idx = len(barriers)
            barriers[idx] = (robots[int(a)], robots[int(b)])
            chains[robots[int(a)]].append(Step(barrier=idx))
            chains[robots[int(b)]].append(Step(barrier=idx))
    return TimingNetwork(chains, barriers, 0.1)


# --- the drift analysis against a reference revision, in the same run -----------------------------

#: The code run in a child process: load a pickled plan, time ``analyze_timing``, print the verdict.
#: Self-contained (it runs against any revision's ``ccr``), so old and new code are measured alike.
_CHILD = r"""
import hashlib, json, pickle, sys, time
import ccr
from ccr.verify.timing import analyze_timing
with open(sys.argv[1], "rb") as fh:
    plan = pickle.load(fh)
drift, clearance, repeat = float(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4])
cpu = []
for _ in range(repeat):
    t0 = time.process_time()
    rep = analyze_timing(plan, drift=drift, clearance=clearance)
    cpu.append(time.process_time() - t0)
text = json.dumps(
    {
        "diagnostics": [d.to_json() for d in rep.diagnostics],
        "summary": rep.summary_lines(),
        "conflicts": [repr(c) for c in rep.conflicts],
    },
    sort_keys=True,
)
print(json.dumps({
    "ccr": ccr.__file__,
    "cpu": cpu,
    "verdict": text,
    "sha": hashlib.sha256(text.encode()).hexdigest(),
    "conflicts": len(rep.conflicts),
    "stats": rep.stats,
}))
"""


def reference_tree(rev: str) -> Path:
    """The ``ccr`` package of git revision ``rev`` unpacked into a temporary folder (kept between
    runs), for measuring old code against new in the same run."""
    sha = subprocess.run(
        ["git", "rev-parse", "--verify", f"{rev}^{{commit}}"], cwd=ROOT, check=True, capture_output=True, text=True
    ).stdout.strip()
    dest = Path(tempfile.gettempdir()) / f"ccr-ref-{sha[:12]}"
    if not (dest / "ccr" / "__init__.py").exists():
        dest.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(["git", "archive", sha, "ccr"], cwd=ROOT, check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest


@dataclass(frozen=True)
class TimingRun:
    """One child run of ``analyze_timing``: CPU seconds per repeat, the verdict and its digest."""

    cpu: tuple[float, ...]
    verdict: str
    sha: str
    conflicts: int
    stats: dict[str, float]

    @property
    def best(self) -> float:
        """The fastest repeat (s of CPU)."""
        return min(self.cpu)


def run_timing(tree: Path, plan_file: Path, drift: float = 0.05, clearance: float = 0.0, repeat: int = 1) -> TimingRun:
    """``analyze_timing`` of the pickled plan in a child process importing ``ccr`` from ``tree``."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    # Run in ``tree``: ``python -c`` puts the working folder first on the path, ahead of PYTHONPATH.
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, str(plan_file), repr(drift), repr(clearance), str(repeat)],
        env=env, cwd=tree, check=True, capture_output=True, text=True,
    ).stdout
    got = json.loads(out.strip().splitlines()[-1])
    if not Path(got["ccr"]).resolve().is_relative_to(Path(tree).resolve()):
        raise RuntimeError(f"the child imported {got['ccr']}, not the ccr of {tree}")
    return TimingRun(tuple(got["cpu"]), got["verdict"], got["sha"], int(got["conflicts"]), dict(got["stats"]))


@dataclass(frozen=True)
class DriftTime:
    """One show of :func:`drift_times`: the new code's run and, if asked, the reference's."""

    robots: int
    instructions: int
    new: TimingRun
    ref: TimingRun | None

    @property
    def same_verdict(self) -> bool | None:
        """Whether both runs gave byte-identical diagnostics, summary and conflicts (None: no reference)."""
        return None if self.ref is None else self.ref.verdict == self.new.verdict


def drift_times(
    sizes: Sequence[tuple[int, int]],
    reference: str | None = None,
    repeat: int = 1,
    seed: int = 1,
    progress: Callable[[DriftTime], None] | None = None,
) -> list[DriftTime]:
    """CPU seconds of the drift analysis (``analyze_timing`` alone) on crowded shows
    (:func:`show_source`) of ``(robots, instructions)`` sizes, best of ``repeat``.

    With ``reference`` (a git revision) the same pickled plan is also analysed by that revision's
    code, alternating with the new code in the same run, and the verdicts are compared.  Each
    analysis runs in a child process, so old and new code never share a process.
    """
    ref_tree = reference_tree(reference) if reference is not None else None
    out: list[DriftTime] = []
    with tempfile.TemporaryDirectory(prefix="ccr-drift-") as tmp:
        for n, m in sizes:
            plan = compile_source(show_source(n, m, seed), f"crowded_{n}x{m}.py").plan
            plan_file = Path(tmp) / f"plan_{n}x{m}.pkl"
            with plan_file.open("wb") as fh:
                pickle.dump(plan, fh)
            new = run_timing(ROOT, plan_file, repeat=repeat)
            ref = run_timing(ref_tree, plan_file, repeat=repeat) if ref_tree is not None else None
            row = DriftTime(n, m, new, ref)
            if progress is not None:
                progress(row)
            out.append(row)
    return out


def growth_exponent(sizes: Sequence[float], seconds: Sequence[float]) -> float:
    """The least-squares slope of log(seconds) against log(size): the fitted growth exponent."""
    slope, _ = np.polyfit(np.log(np.asarray(sizes, dtype=float)), np.log(np.asarray(seconds, dtype=float)), 1)
    return float(slope)


#: The two series of issue 13: robots at 200 instructions, instructions at 8 robots.
ROBOT_SERIES = (2, 4, 8, 16, 32)
INSTRUCTION_SERIES = (50, 100, 200, 400, 800)


def print_scaling(
    robots: Sequence[int] = ROBOT_SERIES,
    instructions: Sequence[int] = INSTRUCTION_SERIES,
    reference: str | None = None,
    repeat: int = 1,
) -> list[DriftTime]:
    """Measure both series with :func:`drift_times` and print them with the fitted exponents."""
    sizes = [(n, 200) for n in robots] + [(8, m) for m in instructions if m != 200 or 8 not in robots]
    head = f"{'robots':>6} {'instr':>6} {'new_cpu_s':>10} {'ref_cpu_s':>10} {'ref/new':>8} {'same':>5} "
    print(head + f"{'candidates':>10} {'queries':>8} {'conflicts':>9} {'ms/confl':>8}", flush=True)

    def show(row: DriftTime) -> None:
        ref = f"{row.ref.best:10.2f} {row.ref.best / row.new.best:8.1f}" if row.ref else f"{'-':>10} {'-':>8}"
        same = "-" if row.same_verdict is None else ("yes" if row.same_verdict else "NO")
        s = row.new.stats
        print(
            f"{row.robots:6d} {row.instructions:6d} {row.new.best:10.2f} {ref} {same:>5} "
            f"{int(s['candidates']):10d} {int(s['queries']):8d} {row.new.conflicts:9d} "
            f"{1000.0 * row.new.best / max(row.new.conflicts, 1):8.1f}",
            flush=True,
        )

    rows = drift_times(sizes, reference=reference, repeat=repeat, progress=show)
    by_size = {(r.robots, r.instructions): r for r in rows}
    for label, keys, xs in (
        ("robots (x 200 instructions)", [(n, 200) for n in robots], list(robots)),
        ("instructions (8 robots)", [(8, m) for m in instructions], list(instructions)),
    ):
        got = [by_size[k] for k in keys]
        runs: dict[str, list[TimingRun | None]] = {"new": [r.new for r in got], "ref": [r.ref for r in got]}
        for name, series in runs.items():
            secs = [run.best for run in series if run is not None]
            if len(secs) < len(xs) or len(xs) < 2:
                continue
            line = f"exponent in {label}, {name}: {growth_exponent(xs, secs):.2f} over {xs[0]}..{xs[-1]}"
            if len(xs) >= 4:
                line += f", {growth_exponent(xs[-3:], secs[-3:]):.2f} over {xs[-3]}..{xs[-1]}"
            print(line)
        # The shows' density of collisions is not fixed: collisions per neighbouring pair of
        # lanes vary by a factor of two between seeds and sizes, and robots two lanes apart
        # meet from 16 robots on.  CPU seconds per collision take that out: its exponent is
        # the growth of the cost of one collision.
        for name, series in runs.items():
            per = [run.best / max(run.conflicts, 1) for run in series if run is not None]
            if len(per) == len(xs) >= 2:
                line = f"exponent of CPU per collision in {label}, {name}: {growth_exponent(xs, per):.2f}"
                line += f" over {xs[0]}..{xs[-1]}"
                if len(xs) >= 4:
                    # The smallest shows have a handful of collisions: fixed costs dominate them.
                    line += f", {growth_exponent(xs[-3:], per[-3:]):.2f} over {xs[-3]}..{xs[-1]}"
                print(line)
    return rows


def main() -> None:
    """Print the tables."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--scaling", action="store_true", help="the growth series of the drift analysis (issue 13)")
    ap.add_argument("--reference", metavar="REV", help="with --scaling: also run this git revision's code")
    ap.add_argument("--repeat", type=int, default=1, help="with --scaling: best of this many runs per show")
    ap.add_argument("--robots", type=int, nargs="+", default=list(ROBOT_SERIES), help="with --scaling")
    ap.add_argument("--instructions", type=int, nargs="+", default=list(INSTRUCTION_SERIES), help="with --scaling")
    args = ap.parse_args()
    if args.scaling:
        print(f"load average {os.getloadavg()[0]:.1f}")
        print_scaling(args.robots, args.instructions, args.reference, args.repeat)
        return
    robots = (2, 4) if args.quick else (2, 4, 8, 16)
    sizes = (50,) if args.quick else (50, 200)
    print("robots  instr  compile_s  timing_s  pieces  candidates  queries  near  drift_collisions")
    for n in robots:
        for m in sizes:
            t0 = time.perf_counter()
            res = compile_source(show_source(n, m), f"bench_{n}x{m}.py")
            t1 = time.perf_counter()
            rep = analyze_timing(res.plan, drift=0.05)
            t2 = time.perf_counter()
            s = rep.stats
            print(
                f"{n:6d} {m:6d} {t1 - t0:10.2f} {t2 - t1:9.2f} {int(s['pieces']):7d} "
                f"{int(s['candidates']):11d} {int(s['queries']):8d} {int(s['near_misses']):5d} "
                f"{len(rep.conflicts):17d}"
            )
    print()
    # A realistic show: bench_compile.py's generated 8 x 200 (robots in their own lanes).
    from bench_compile import generate_show

    src, _ = generate_show(8, 200, seed=1)
    res = compile_source(src, "generated_8x200.py")
    t1 = time.perf_counter()
    rep = analyze_timing(res.plan, drift=0.05)
    t2 = time.perf_counter()
    s = rep.stats
    print(
        f"generated 8x200 (bench_compile): timing_s {t2 - t1:.2f}, pieces {int(s['pieces'])}, "
        f"candidates {int(s['candidates'])}, queries {int(s['queries'])}, "
        f"near misses {int(s['near_misses'])}, drift collisions {len(rep.conflicts)}"
    )
    print()
    print("zone checker: robots  steps  states  seconds  states/s")
    for n, k in ((2, 6), (2, 12), (3, 4), (3, 6), (4, 3), (4, 4)):
        net = random_network(n, k, seed=n * 100 + k)
        z = explore(net)
        print(f"              {n:6d} {k:6d} {z.states:7d} {z.seconds:8.3f} {z.states_per_second:9.0f}")


if __name__ == "__main__":
    main()
