"""Geometric verification time against a brute-force per-sample reference, in the same run.

Shows are synthesised directly as plans (see ``tests/verify/plan_builder.py``): robot ``i``
drives loops (straight, half circle, straight, half circle, with waits) around its own spot on
a stage that grows with the number of robots; neighbouring loops overlap now and then, so
there are real contacts and many near misses for the broad phase to sort out.

The reference checks every robot pair at every sample with a vectorised exact rectangle test
(numpy, no broad phase, no refinement between samples: it is cheaper than a sound check and
still misses contacts between samples).  ``ratio`` = verify time / reference time.

    python benchmarks/bench_verify.py            # 2, 4, 8, 16 robots x 50, 200 instructions
    python benchmarks/bench_verify.py --quick    # 2, 4 robots x 50
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ccr.ir import Scene
from ccr.schedule import Plan
from ccr.verify.footprint import rect_separation
from ccr.verify.geometry import check_geometry
from ccr.verify.limits import check_limits
from tests.verify.plan_builder import make_plan, robot


def synthetic_plan(n_robots: int, n_instructions: int, seed: int = 1) -> Plan:
    """``n_robots`` robots with ``n_instructions`` instructions each, looping near their spots."""
    rng = np.random.default_rng(seed)
    spacing = 0.9
    specs = []
    for i in range(n_robots):
        x0 = (i - (n_robots - 1) / 2) * spacing
        moves: list[tuple[object, ...]] = []
        half = rng.uniform(0.2, 0.8)
        radius = rng.uniform(0.3, 0.45)
        while len(moves) < n_instructions:
            step = [
                ("move", half, rng.uniform(0.2, 0.35)),
                ("circleLeft", radius, 180.0, rng.uniform(0.2, 0.3)),
                ("move", half, rng.uniform(0.2, 0.35)),
                ("circleLeft", radius, 180.0, rng.uniform(0.2, 0.3)),
                ("wait", rng.uniform(0.1, 1.0)),
            ]
            moves.extend(step)
        specs.append(robot(f"R{i}", (x0 + radius, 2.0, 0.0), moves[:n_instructions], accel=0.5))
    width = n_robots * spacing + 2.0
    return make_plan(specs, Scene(width, 5.0))


def brute_force(plan: Plan) -> int:
    """Samples at which some pair of footprints overlaps, checking every pair at every sample."""
    from ccr.verify.footprint import footprint_corners

    corners = [
        footprint_corners(rp.decl.type, rp.samples.x, rp.samples.y, rp.samples.heading)
        for rp in plan.robots
    ]
    hits = 0
    for a, b in itertools.combinations(range(len(corners)), 2):
        hits += int((rect_separation(corners[a], corners[b]) < 0.0).sum())
    return hits


def main() -> None:
    """Print a table of timings and ratios."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    robots = (2, 4) if args.quick else (2, 4, 8, 16)
    sizes = (50,) if args.quick else (50, 200)
    print(f"{'robots':>6} {'instr':>5} {'show s':>7} {'samples':>7} {'verify s':>8} "
          f"{'geometry s':>10} {'limits s':>8} {'brute s':>7} {'ratio':>6} {'found':>5}")
    for n in robots:
        for m in sizes:
            plan = synthetic_plan(n, m)
            t0 = time.perf_counter()
            geo = check_geometry(plan)
            t1 = time.perf_counter()
            lim = check_limits(plan)
            t2 = time.perf_counter()
            brute_force(plan)
            t3 = time.perf_counter()
            collisions = sum(1 for d in geo if d.code == "collision")
            total = t2 - t0
            print(f"{n:>6} {m:>5} {plan.duration:>7.0f} {plan.robots[0].samples.t.size:>7} "
                  f"{total:>8.2f} {t1 - t0:>10.2f} {t2 - t1:>8.2f} {t3 - t2:>7.2f} "
                  f"{total / (t3 - t2):>6.1f} {collisions:>5}", flush=True)
            del lim


if __name__ == "__main__":
    main()
