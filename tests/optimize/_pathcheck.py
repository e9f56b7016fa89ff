"""Shared checks for emitted paths: limits on a fine grid, continuity, end pose."""

from __future__ import annotations

import itertools
import math

import numpy as np

from ccr.ir import Path, PathMode, Pose, PoseSpec, Segment, SpeedSettings

SPEED = SpeedSettings(max_speed=0.25, acceleration=0.3, deceleration=0.3)


def move_to(start: Pose, target: Pose, mode: PathMode = "forward") -> Segment:
    kind = "moveToBacking" if mode == "backward" else "moveTo"
    return Segment("nille", 0, kind, None, start, target, PoseSpec(target, mode), SPEED)


def end_errors(path: Path, target: Pose) -> tuple[float, float]:
    smp = path.sample(np.array([path.length]))
    pos = math.hypot(float(smp.x[0]) - target.x, float(smp.y[0]) - target.y)
    dh = (float(smp.heading[0]) - target.heading + 180.0) % 360.0 - 180.0
    return pos, abs(dh)


def assert_feasible(path: Path, k_max: float, sigma_max: float, grid: float = 1e-3) -> None:
    """|k| <= k_max on a grid, |dk/ds| <= sigma_max per piece and on the grid within pieces,
    and curvature continuous wherever the robot keeps moving (no jump inside a gear phase)."""
    tol_k = k_max * 1e-9
    pieces = [p for p in path.pieces if p.length > 0.0]
    for p in pieces:
        assert abs(p.k_start) <= k_max + tol_k and abs(p.k_end) <= k_max + tol_k, p
        assert abs(p.k_end - p.k_start) <= sigma_max * p.length * (1 + 1e-9) + 1e-12, p
    for a, b in itertools.pairwise(pieces):
        if a.gear == b.gear:  # no cusp between them: the robot does not stop
            assert abs(a.k_end - b.k_start) < 1e-6, (a, b)
    if path.length > 0.0:
        s = np.linspace(0.0, path.length, max(2, int(path.length / grid) + 1))
        smp = path.sample(s)
        assert np.all(np.abs(smp.curvature) <= k_max + tol_k)
        dk = np.abs(np.diff(smp.curvature)) / np.maximum(np.diff(s), 1e-15)
        # Grid steps that straddle a stop (a phase boundary, however short the phase) may jump.
        stops = np.array([b for b, _, _ in path.phases()[1:]])
        moving = np.ones(len(dk), dtype=bool)
        for b in stops:
            moving &= ~((s[:-1] <= b) & (s[1:] >= b))
        assert np.all(dk[moving] <= sigma_max * (1 + 1e-6) + 1e-6)
