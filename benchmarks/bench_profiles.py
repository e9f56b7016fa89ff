"""Unshaped profile durations against the time-optimal duration under the same wheel limits.

    python benchmarks/bench_profiles.py --n 200 --seed 1

Random forward paths of lines, arcs and clothoids (EV3 type, |k| <= k_max, |dk/ds| <= sigma_max,
curvature continuous), each profiled by ``profile_segment`` at ``maxSpeed(max)``,
``acceleration(max)``, ``deceleration(max)``.  The reference is TOPP-RA (``toppra`` 0.6.10) on the
same path in wheel space, q(s) = (s_left, s_right), with |dq_i/dt| <= wheel rim speed limit and
|d2q_i/dt2| <= wheel rim acceleration limit; TOPP-RA is time-optimal under velocity and
acceleration constraints but knows no jerk limit, so it is a lower bound on any jerk-limited
profile.  Two ratios are reported:

* ``ratio`` = CCR duration / TOPP-RA duration (the goal: <= 1.05);
* ``ratio_nojerk`` = the same with CCR's jerk limit lifted to 200 m/s^3 (3 ms ramps), which isolates how well
  the speed-limit curve is followed from what the jerk limit costs.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path as FsPath

import numpy as np

sys.path.insert(0, str(FsPath(__file__).resolve().parent.parent))

from ccr.optimize.path import Path, PathPiece
from ccr.optimize.paths import sigma_max
from ccr.optimize.profiles import profile_segment
from ccr.timeline.ir import Pose, RobotType, Segment, SpeedSettings, StraightSpec
from ccr.timeline.robot_types import EV3


def random_path(rng: np.random.Generator, rtype: RobotType) -> Path:
    """2-6 pieces: arcs/lines and clothoids joining them, curvature continuous."""
    k_max, s_max = rtype.max_curvature, sigma_max(rtype)
    pieces: list[PathPiece] = []
    k = 0.0
    for _ in range(int(rng.integers(2, 7))):
        if rng.random() < 0.5:
            pieces.append(PathPiece(1, float(rng.uniform(0.2, 2.5)), k, k))
        else:
            k1 = float(rng.uniform(-k_max, k_max)) if rng.random() < 0.7 else 0.0
            length = max(abs(k1 - k) / s_max, float(rng.uniform(0.1, 1.0)))
            pieces.append(PathPiece(1, length, k, k1))
            k = k1
    return Path(Pose(0.0, 0.0, 0.0), tuple(pieces))


def toppra_duration(path: Path, rtype: RobotType) -> float:
    """Time-optimal duration (s) under wheel speed and acceleration limits, no jerk limit."""
    import toppra as ta
    import toppra.algorithm as algo
    from toppra import constraint

    ta.setup_logging("WARNING")
    n = max(200, math.ceil(path.length / 0.005))
    ss = np.linspace(0.0, path.length, n + 1)
    k = path.sample(ss).curvature
    half_b = rtype.track_width / 2.0
    # Wheel rim positions: ds_left/ds = 1 + k b/2, ds_right/ds = 1 - k b/2 (trapezoid rule).
    dl = 1.0 + k * half_b
    dr = 1.0 - k * half_b
    ql = np.concatenate([[0.0], np.cumsum((dl[1:] + dl[:-1]) / 2.0 * np.diff(ss))])
    qr = np.concatenate([[0.0], np.cumsum((dr[1:] + dr[:-1]) / 2.0 * np.diff(ss))])
    spline = ta.SplineInterpolator(ss, np.stack([ql, qr], axis=1))
    w, a = rtype.max_speed, rtype.max_acceleration
    vel = constraint.JointVelocityConstraint(np.array([[-w, w], [-w, w]]))
    acc = constraint.JointAccelerationConstraint(np.array([[-a, a], [-a, a]]))
    grid = np.linspace(0.0, path.length, max(400, math.ceil(path.length / 0.005)) + 1)
    inst = algo.TOPPRA([vel, acc], spline, gridpoints=grid, parametrizer="ParametrizeConstAccel")
    traj = inst.compute_trajectory(0.0, 0.0)
    if traj is None:
        raise RuntimeError("TOPP-RA failed")
    return float(traj.duration)


def main() -> None:
    """Run the benchmark and print a Markdown table row plus the worst cases."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    parser.add_argument("--n", type=int, default=200)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    rtype = EV3
    fast = dataclasses.replace(rtype, max_jerk=200.0)
    speed = SpeedSettings(rtype.max_speed, rtype.max_acceleration, rtype.max_acceleration)
    seg = Segment("bench", 0, "moveTo", None, Pose(0, 0, 0), Pose(0, 0, 0), StraightSpec(1.0, 1), speed)
    ratios, ratios_nj, t_ours, t_ref = [], [], [], []
    worst: list[tuple[float, float, Path]] = []
    for _ in range(args.n):
        path = random_path(rng, rtype)
        t0 = time.perf_counter()
        ours = profile_segment(seg, path, rtype).profile.duration
        t_ours.append(time.perf_counter() - t0)
        nojerk = profile_segment(seg, path, fast).profile.duration
        t0 = time.perf_counter()
        ref = toppra_duration(path, rtype)
        t_ref.append(time.perf_counter() - t0)
        ratios.append(ours / ref)
        ratios_nj.append(nojerk / ref)
        worst.append((ours / ref, path.length, path))
    r, rn = np.array(ratios), np.array(ratios_nj)
    print(f"n={args.n} seed={args.seed} mean path length {np.mean([w[1] for w in worst]):.2f} m")
    print(
        "| ratio median | p95 | max | <= 1.05 | ratio_nojerk median | p95 | max "
        "| profile ms median | TOPP-RA ms median |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    print(
        f"| {np.median(r):.3f} | {np.percentile(r, 95):.3f} | {r.max():.3f} | {100 * np.mean(r <= 1.05):.1f} % "
        f"| {np.median(rn):.3f} | {np.percentile(rn, 95):.3f} | {rn.max():.3f} "
        f"| {1000 * np.median(t_ours):.1f} | {1000 * np.median(t_ref):.1f} |"
    )
    worst.sort(key=lambda w: -w[0])
    for ratio, length, _path in worst[:3]:
        print(f"worst: ratio {ratio:.3f} on a {length:.2f} m path")


if __name__ == "__main__":
    main()
