"""Path benchmark: fitted moveTo paths against the Dubins / Reeds-Shepp optimum from OMPL.

    python benchmarks/bench_paths.py [--n 1000] [--seed 1]

For random pose pairs on a 10 x 5 m stage and the default (EV3) type, per mode: length over
the OMPL optimum, feasibility (|k| <= k_max, |dk/ds| <= sigma_max on a 1 mm grid, curvature
continuous except at stops, end pose within 1 mm / 0.1 deg), fallbacks, fit time, and the
speed-up of a cache hit.  Then the structured stress set of ``tests/optimize/_stress.py``
(axis-aligned moves, straights, lateral offsets, tiny moves, U-turns, targets just behind,
turns on the spot): feasibility, fallbacks and fit time per mode.  ``--no-stress`` skips it,
``--stress-only`` runs only it.  Last, ``=`` joins (``--joins N`` of the random pairs, 0 skips):
each move fitted again with random neighbour curvatures pinned at its start, end or both (0,
+-1/m, +-k_max or uniform), as a ``moveTo`` between two ``=`` neighbours is: how often the pins
are met, the length against the free fit of the same move, and the time against it.
"""

from __future__ import annotations

import argparse
import math
import random
import sys
import tempfile
import time
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from ccr.ir import Gear, Path, PathMode, Pose, PoseSpec, Segment, SpeedSettings
from ccr.ir.robot_types import EV3
from ccr.optimize.cache import PathCache
from ccr.optimize.cc_fit import Pin
from ccr.optimize.paths import Joins, curvature_limits, end_pin, fit_path, start_pin

sys.path.insert(0, str(FsPath(__file__).resolve().parent.parent))  # the stress set lives in tests/
from tests.optimize._stress import stress_moves


def _ompl_length(space: Any, a: Pose, b: Pose, flip: bool) -> float:
    """OMPL's optimum between two poses (``space`` is an OMPL state space: untyped bindings)."""
    s1, s2 = space.allocState(), space.allocState()
    extra = math.pi if flip else 0.0
    for st, p in ((s1, a), (s2, b)):
        st.setXY(p.x, p.y)
        st.setYaw(math.radians(90.0 - p.heading) + extra)  # compass -> math yaw
    return float(space.distance(s1, s2))


def _feasible(path: Path, target: Pose, k_max: float, s_max: float) -> bool:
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
    ap.add_argument("--joins", type=int, default=300, help="random pairs refitted with pinned ends")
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
    if args.joins > 0 and not args.stress_only:
        _joins(pairs[: args.joins], speed, k_max, s_max, random.Random(args.seed))


def _joins(
    pairs: list[tuple[Pose, Pose]], speed: SpeedSettings, k_max: float, s_max: float, rng: random.Random
) -> None:
    """Fits with pinned boundary curvature against the free fit of the same move."""
    print(f"\n'=' joins: {len(pairs)} random pairs per mode, pinned at the start, the end or both\n")
    print("| mode | pins met | feasible | length / free: median | p95 | max | time / free: median | p95 |")
    print("|---|---|---|---|---|---|---|---|")
    modes: tuple[PathMode, ...] = ("forward", "backward", "smart")
    for mode in modes:
        met = feas = 0
        ratios, slow = [], []
        for a, b in pairs:
            seg = Segment("w", 0, "moveTo", None, a, b, PoseSpec(b, mode), speed)
            gear: Gear = -1 if mode == "backward" or (mode == "smart" and rng.random() < 0.5) else 1
            where = rng.choice(("start", "end", "both"))
            joins = Joins(
                _random_pin(rng, gear, k_max) if where != "end" else None,
                _random_pin(rng, gear, k_max) if where != "start" else None,
            )
            t0 = time.perf_counter()
            free, _ = fit_path(seg, EV3)
            t1 = time.perf_counter()
            path, _ = fit_path(seg, EV3, None, joins)
            t2 = time.perf_counter()
            met += _meets(path, joins)
            feas += _feasible(path, b, k_max, s_max)
            ratios.append(path.length / free.length if free.length > 0 else 1.0)
            slow.append((t2 - t1) / max(t1 - t0, 1e-9))
        r, q = np.array(ratios), np.array(slow)
        print(f"| {mode} | {100 * met / len(pairs):.1f} % | {100 * feas / len(pairs):.1f} % | "
              f"{np.median(r):.4f} | {np.percentile(r, 95):.3f} | {r.max():.3f} | "
              f"{np.median(q):.1f} | {np.percentile(q, 95):.1f} |")


def _random_pin(rng: random.Random, gear: Gear, k_max: float) -> Pin:
    return gear, rng.choice((0.0, 1.0, -1.0, k_max, -k_max, rng.uniform(-k_max, k_max)))


def _meets(path: Path, joins: Joins) -> bool:
    """Whether every pin that binds (the path's end drives in its gear) is met exactly."""
    for pin, here in ((joins.start, start_pin(path)), (joins.end, end_pin(path))):
        if pin is not None and here is not None and here[0] == pin[0] and here != pin:
            return False
    return True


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
