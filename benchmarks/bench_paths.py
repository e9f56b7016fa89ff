"""Path benchmark: fitted moveTo paths against the Dubins / Reeds-Shepp optimum from OMPL.

    python benchmarks/bench_paths.py [--n 1000] [--seed 1]

For random pose pairs on a 10 x 5 m stage and the default (EV3) type, per mode: length over
the OMPL optimum, feasibility (|k| <= k_max, |dk/ds| <= sigma_max on a 1 mm grid, curvature
continuous except at stops, end pose within 1 mm / 0.1 deg), fallbacks, fit time, and the
speed-up of a cache hit.  Then the structured stress set of ``tests/optimize/_stress.py``
(axis-aligned moves, straights, lateral offsets, tiny moves, U-turns, targets just behind,
turns on the spot): feasibility, fallbacks and fit time per mode.  ``--no-stress`` skips it,
``--stress-only`` runs only it.
"""

from __future__ import annotations

import argparse
import math
import random
import sys
import tempfile
import time
from pathlib import Path as FsPath

import numpy as np

from ccr.ir import Pose, PoseSpec, Segment, SpeedSettings
from ccr.ir.robot_types import EV3
from ccr.optimize.cache import PathCache
from ccr.optimize.paths import curvature_limits, fit_path

sys.path.insert(0, str(FsPath(__file__).resolve().parent.parent))  # the stress set lives in tests/
from tests.optimize._stress import stress_moves


def _ompl_length(space: object, a: Pose, b: Pose, flip: bool) -> float:
    s1, s2 = space.allocState(), space.allocState()  # type: ignore[attr-defined]
    extra = math.pi if flip else 0.0
    for st, p in ((s1, a), (s2, b)):
        st.setXY(p.x, p.y)
        st.setYaw(math.radians(90.0 - p.heading) + extra)  # compass -> math yaw
    return float(space.distance(s1, s2))  # type: ignore[attr-defined]


def _feasible(path, target: Pose, k_max: float, s_max: float) -> bool:  # type: ignore[no-untyped-def]
    n = max(2, int(path.length / 1e-3) + 1)
    s = np.linspace(0.0, path.length, n)
    smp = path.sample(s)
    if np.any(np.abs(smp.curvature) > k_max * (1 + 1e-9)):
        return False
    dk = np.abs(np.diff(smp.curvature)) / np.maximum(np.diff(s), 1e-15)
    moving = np.ones(len(dk), dtype=bool)
    for b, _, _ in path.phases()[1:]:
        moving &= ~((s[:-1] <= b) & (s[1:] >= b))
    if np.any(dk[moving] > s_max * (1 + 1e-6) + 1e-6):
        return False
    pos = math.hypot(float(smp.x[-1]) - target.x, float(smp.y[-1]) - target.y)
    dh = abs((float(smp.heading[-1]) - target.heading + 180.0) % 360.0 - 180.0)
    return pos <= 1e-3 and dh <= 0.1


def main() -> None:
    """Run the benchmark and print a Markdown table."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--no-stress", action="store_true", help="skip the structured stress set")
    ap.add_argument("--stress-only", action="store_true", help="run only the stress set")
    args = ap.parse_args()
    from ompl import base as ob

    r = EV3.min_turn_radius
    k_max, s_max = curvature_limits(EV3)
    spaces = {"forward": ob.DubinsStateSpace(r), "backward": ob.DubinsStateSpace(r),
              "smart": ob.ReedsSheppStateSpace(r)}
    speed = SpeedSettings(0.25, 0.3, 0.3)
    rng = random.Random(args.seed)
    pairs = []
    for _ in range(args.n):
        a = Pose(rng.uniform(-5, 5), rng.uniform(0, 5), rng.uniform(0, 360))
        b = Pose(rng.uniform(-5, 5), rng.uniform(0, 5), rng.uniform(0, 360))
        pairs.append((a, b))
    fit_path(Segment("w", 0, "moveTo", None, pairs[0][0], pairs[0][1],
                     PoseSpec(pairs[0][1], "smart"), speed), EV3)  # import CasADi, build once
    print(f"k_max = {k_max:.3f} 1/m, sigma_max = {s_max:.2f} 1/m^2, n = {args.n}, seed = {args.seed}\n")
    if not args.stress_only:
        print("| mode | feasible | fallbacks | overhead median | p95 | p99 | max | within 1 % "
              "| fit median (ms) | p95 (ms) | cache hit (ms) |")
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        for mode in ("forward", "backward", "smart"):
            over, times, hits = [], [], []
            feas = fallbacks = 0
            with tempfile.TemporaryDirectory() as tmp:
                cache = PathCache(tmp)
                for a, b in pairs:
                    seg = Segment("w", 0, "moveTo", None, a, b, PoseSpec(b, mode), speed)
                    t0 = time.perf_counter()
                    path, diags = fit_path(seg, EV3, cache)
                    times.append(time.perf_counter() - t0)
                    t0 = time.perf_counter()
                    fit_path(seg, EV3, cache)
                    hits.append(time.perf_counter() - t0)
                    fallbacks += any("failed" in d.message for d in diags)
                    feas += _feasible(path, b, k_max, s_max)
                    opt = _ompl_length(spaces[mode], a, b, flip=mode == "backward")
                    over.append(path.length / opt - 1.0 if opt > 0 else 0.0)
            ov = np.array(over) * 100
            print(f"| {mode} | {100 * feas / args.n:.1f} % | {fallbacks} | {np.median(ov):.3f} % | "
                  f"{np.percentile(ov, 95):.3f} % | {np.percentile(ov, 99):.2f} % | {ov.max():.2f} % | "
                  f"{100 * np.mean(ov <= 1):.1f} % | "
                  f"{1e3 * np.median(times):.1f} | {1e3 * np.percentile(times, 95):.1f} | "
                  f"{1e3 * np.median(hits):.2f} |")
    if not args.no_stress:
        _stress(speed, k_max, s_max)


def _stress(speed: SpeedSettings, k_max: float, s_max: float) -> None:
    """The structured stress set: feasibility, fallbacks and fit time per mode and category."""
    moves = stress_moves(True)
    print(f"\nStress set: {len(moves)} moves per mode\n")
    print("| mode | feasible | fallbacks | inner stops without travel | fit median (ms) | p95 (ms) "
          "| max (ms) |")
    print("|---|---|---|---|---|---|---|")
    for mode in ("forward", "backward", "smart"):
        times = []
        feas = fallbacks = empty = 0
        failed: dict[str, int] = {}
        for category, a, b in moves:
            seg = Segment("w", 0, "moveTo", None, a, b, PoseSpec(b, mode), speed)
            t0 = time.perf_counter()
            path, diags = fit_path(seg, EV3)
            times.append(time.perf_counter() - t0)
            fb = any("failed" in d.message for d in diags)
            ok = _feasible(path, b, k_max, s_max) and not fb
            fallbacks += fb
            feas += ok
            if not ok:
                failed[category] = failed.get(category, 0) + 1
            empty += sum(e - s < 1e-5 for s, e, _ in path.phases()[1:-1])
        t = np.array(times) * 1e3
        print(f"| {mode} | {100 * feas / len(moves):.1f} % | {fallbacks} | {empty} | "
              f"{np.median(t):.1f} | {np.percentile(t, 95):.1f} | {t.max():.0f} |")
        if failed:
            print(f"|   failing: {failed} |")


if __name__ == "__main__":
    main()
