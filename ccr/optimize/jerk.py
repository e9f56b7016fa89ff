"""Constant-jerk pieces: the building blocks of every speed profile.

A piece is ``(duration s, jerk m/s^3)``; a list of pieces starts at zero acceleration and carries
the acceleration on continuously, so every profile built from them has continuous acceleration
and its samples are exact evaluations of a cubic.  The time-optimal joins come from Ruckig; the
symmetric speed transitions of control strings are built here in closed form (the same S-curves
Ruckig produces for a change of speed).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Trajectory

from ccr.ir import FloatArray
from ccr.ir.motion import evaluate_pieces, with_accelerations

#: One constant-jerk piece: (duration s, jerk m/s^3).
JerkPiece = tuple[float, float]
#: Durations at or below this (s) are rounding residue, not pieces.
TINY = 1e-12


@dataclass(slots=True)
class Track:
    """A growing list of constant-jerk pieces that drops pieces of no duration."""

    pieces: list[JerkPiece] = field(default_factory=list)

    def add(self, duration: float, jerk: float) -> None:
        """Append one piece (ignored if it lasts no time)."""
        if duration > TINY:
            self.pieces.append((duration, jerk))

    def extend(self, pieces: Sequence[JerkPiece]) -> None:
        """Append several pieces."""
        for d, j in pieces:
            self.add(d, j)


def duration_of(pieces: Sequence[JerkPiece]) -> float:
    """Total duration (s) of the pieces."""
    return math.fsum(d for d, _ in pieces)


def min_transition_time(dv: float, amax: float, jerk: float) -> float:
    """Shortest time (s) for a speed change of |dv| that starts and ends at zero acceleration."""
    dv = abs(dv)
    if dv <= TINY:
        return 0.0
    if dv >= amax * amax / jerk:
        return dv / amax + amax / jerk
    return 2.0 * math.sqrt(dv / jerk)


def transition(va: float, vb: float, amax: float, jerk: float, duration: float | None = None) -> list[JerkPiece]:
    """Jerk-limited pieces from speed va to vb (zero acceleration at both ends).

    Without ``duration`` it is the shortest such change (what Ruckig computes); with it the peak
    acceleration is lowered so that the change takes exactly ``duration``.  The acceleration is
    antisymmetric about the middle, so the distance covered is ``duration * (va + vb) / 2``.
    """
    dv = vb - va
    if abs(dv) <= TINY:
        return [(duration, 0.0)] if duration else []
    sign = 1.0 if dv > 0 else -1.0
    dv = abs(dv)
    if duration is None:
        peak = amax if dv >= amax * amax / jerk else math.sqrt(dv * jerk)
        total = dv / peak + peak / jerk
    else:
        total = duration
        peak = 0.5 * jerk * (total - math.sqrt(max(total * total - 4.0 * dv / jerk, 0.0)))
        peak = min(peak, amax)
    ramp = peak / jerk
    return [(ramp, sign * jerk), (max(total - 2.0 * ramp, 0.0), 0.0), (ramp, -sign * jerk)]


def transition_distance(va: float, vb: float, amax: float, jerk: float) -> float:
    """Distance (m) of the shortest transition from va to vb."""
    return min_transition_time(vb - va, amax, jerk) * (va + vb) / 2.0


def reachable_speed(u: float, d: FloatArray, amax: float | FloatArray, jerk: float) -> FloatArray:
    """Largest speed w reachable from u (or from which u is reachable by braking) within ``d`` m.

    Inverse of the distance ``(u + w)/2 * T(|w - u|)`` of a shortest jerk-limited transition:
    a depressed cubic in sqrt(dv) while the acceleration limit is not reached, a quadratic in dv
    once it is.
    """
    d = np.maximum(d, 0.0)
    sj = math.sqrt(jerk)
    # x^3 + 2u x - d sqrt(J) = 0 with x = sqrt(dv): Cardano, one real root for u >= 0.
    p = 2.0 * u
    q = -d * sj
    disc = np.sqrt(q * q / 4.0 + p**3 / 27.0)
    x = np.cbrt(-q / 2.0 + disc) + np.cbrt(-q / 2.0 - disc)
    dv = x * x
    # dv^2/a + dv (a/J + 2u/a) + 2ua/J - 2d = 0.
    qa = 1.0 / amax
    qb = amax / jerk + 2.0 * u / amax
    qc = 2.0 * u * amax / jerk - 2.0 * d
    dv_sat = (-qb + np.sqrt(np.maximum(qb * qb - 4.0 * qa * qc, 0.0))) / (2.0 * qa)
    dv = np.where(dv < amax * amax / jerk, dv, dv_sat)
    return np.asarray(u + np.maximum(dv, 0.0), dtype=np.float64)


def reachable_within(u: float, distance: float, amax: float, jerk: float) -> float:
    """:func:`reachable_speed` for one distance."""
    return float(reachable_speed(u, np.array([distance]), amax, jerk)[0])


def ruckig_pieces(
    v0: float, v1: float, distance: float, vmax: float, amax: float, dmax: float, jerk: float
) -> list[JerkPiece]:
    """Ruckig's time-optimal pieces from (0, v0, 0) to (distance, v1, 0) under constant limits."""
    inp = InputParameter(1)
    inp.current_position = [0.0]
    inp.current_velocity = [v0]
    inp.current_acceleration = [0.0]
    inp.target_position = [distance]
    inp.target_velocity = [v1]
    inp.target_acceleration = [0.0]
    inp.max_velocity = [max(vmax, v1)]
    inp.min_velocity = [0.0]
    inp.max_acceleration = [amax]
    inp.min_acceleration = [-dmax]
    inp.max_jerk = [jerk]
    traj = Trajectory(1)
    result = Ruckig(1).calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        raise RuntimeError(f"ruckig could not profile {distance} m from {v0} to {v1} m/s: {result}")
    prof = traj.profiles[0][0]
    pieces = [(float(t), float(j)) for t, j in zip(prof.brake.t, prof.brake.j, strict=True)]
    if prof.brake.duration <= 0.0:
        pieces = []
    pieces += [(float(t), float(j)) for t, j in zip(prof.t, prof.j, strict=True)]
    return pieces


def sample_pieces(pieces: Sequence[JerkPiece], v0: float) -> tuple[FloatArray, FloatArray]:
    """(s, v) at every piece boundary and every millisecond between: for checks against limits."""
    full = with_accelerations(pieces)
    tk = np.concatenate([[0.0], np.cumsum([p[0] for p in full])])
    t = np.union1d(np.arange(0.0, tk[-1], 0.001), tk)
    s, v, _ = evaluate_pieces(full, v0, t)
    return s, v


def positions(pieces: Sequence[JerkPiece], v0: float, times: Sequence[float]) -> list[float]:
    """Distance covered (m) by the pieces (from speed v0, a = 0) at each of ``times`` (s), sorted."""
    out: list[float] = []
    t, s, v, a = 0.0, 0.0, v0, 0.0
    it = iter(sorted(times))
    want = next(it, None)
    for d, j in pieces:
        while want is not None and want <= t + d:
            u = max(want - t, 0.0)
            out.append(s + v * u + a * u * u / 2.0 + j * u**3 / 6.0)
            want = next(it, None)
        t, s, v, a = t + d, s + v * d + a * d * d / 2.0 + j * d**3 / 6.0, v + a * d + j * d * d / 2.0, a + j * d
    while want is not None:
        out.append(s)
        want = next(it, None)
    return out
