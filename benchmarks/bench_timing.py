"""Timing analysis (drift collisions, show-time bounds) against show size; zone-checker speed.

Shows: ``n`` robots on neighbouring loops (each loop's swept area meets its neighbours'), a mix
of moves, arcs and waits, and a ``synchronize()`` of everyone every 25 instructions.  Prints the
analysis time per size (``analyze_timing`` only: compilation excluded) and the zone checker's
symbolic states per second on the timing networks of small shows.

    python benchmarks/bench_timing.py [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from ccr.compile import compile_source
from ccr.verify.stn import Step, TimingNetwork
from ccr.verify.timing import analyze_timing
from tests.verify.zones import explore


def show_source(n_robots: int, n_instructions: int, seed: int = 1, sync_every: int = 25) -> str:
    """A CCRScript show: robots looping side by side, a full synchronize every few instructions."""
    rng = np.random.default_rng(seed)
    spacing = 1.0
    lines = ["from ccr import *", f"scene(width={n_robots * spacing + 3:.1f}, depth=6)"]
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
                    lines.append(f"wait(r{i}, {rng.uniform(0.1, 1.0):.2f})")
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


def main() -> None:
    """Print the tables."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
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
