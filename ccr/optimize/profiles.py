"""Speed profiles: time-parameterise each path within the robot's wheel limits.

``profile_chain`` profiles one robot's segments in order (``=`` hand-overs link neighbours).
Each path is split into gear phases (the robot stops at every cusp) and each phase is driven
either

* time-optimally (no control string, or one whose intervals only hold): a velocity limit curve
  ``v_lim(s) = min(maxSpeed, W / (1 + |k(s)| b/2))`` (W the wheel rim speed limit, b the track
  width), whose plateaus are found with jerk-limited braking and acceleration envelopes; between
  consecutive plateaus one Ruckig trajectory with constant limits joins them exactly.  On lines
  and arcs this is a single Ruckig call, which is time-optimal under the jerk limit; or
* shaped by its control string (see :mod:`ccr.optimize.control`): start ramp, n intervals of
  equal time, end ramp, built from the same symmetric jerk-limited speed transitions that Ruckig
  produces, with the interval length solved so that the move covers its path exactly.

Everything is represented as pieces of constant jerk, so accelerations are continuous and the
tabulated samples are exact evaluations of a cubic, not integrations.

Wheel acceleration on a curve is ``a (1 + k b/2) + v^2 (dk/ds) b/2``; the path acceleration is
bounded per phase so that this stays within the motor's limit.  Where curvature jumps while the
robot moves (at an ``=`` joint between two moves, or inside a path with a corner in curvature)
one wheel's speed changes stepwise by ``v |dk| b/2``: the speed there is limited so that this
step is at most what the motor can follow in one 20 ms control period,
``max_wheel_acceleration * 0.02`` (linear at the rim).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from ruckig import InputParameter, Result, Ruckig, RuckigError, Trajectory

from ccr.diagnostics import Diagnostic, warning
from ccr.optimize.control import SPEED_STEP, ControlPlan, parse_control
from ccr.optimize.motion import PROFILE_STEP, Profile
from ccr.optimize.path import FloatArray, Path, PathPiece
from ccr.timeline.ir import RobotType, Segment

#: The EV3 control period (s): a wheel speed step must be one the motor follows within it.
CONTROL_PERIOD = 0.02
#: Clothoid pieces are split into cells no longer than this (m), each with the speed limit of its
#: worst point, which is at most ``b/2 * sigma * 0.05`` conservative (about 2 % for the EV3's
#: sharpest clothoids).  Finer cells would be less conservative in principle but step the limit
#: down faster than a jerk-limited brake can follow, so the envelope would touch none of them.
_CELL = 0.05
#: ... and no longer than makes the curvature change by this much (1/m) across one cell, so the
#: limit steps by at most ``b/2 * 0.25`` (1.5 % for the EV3) on sharp clothoids, ...
_CELL_DK = 0.25
#: ... but not shorter than this (m).
_CELL_MIN = 0.005
#: Share of the wheel acceleration that a curvature change may use (as in the path fit).
SIGMA_SHARE = 0.5
#: Resolution (m) of the velocity-limit grid on which plateaus are located.
_GRID = 0.002
_TINY = 1e-12


@dataclass(frozen=True, slots=True)
class _Phase:
    """One gear phase of a path with its limits (m/s, m/s^2)."""

    s0: float
    length: float
    cells: tuple[tuple[float, float, float], ...]  # (s_begin, s_end, wheel speed limit), local s
    top: float  # the lowest wheel limit on the phase (what a held speed may be everywhere)
    accel: float  # physical bound on |path acceleration| on this phase


@dataclass(frozen=True, slots=True)
class SegmentProfile:
    """A segment's profile together with where its control-string intervals lie in time.

    ``intervals`` holds ``(t_begin, t_end, kind)`` per character of the control string, in the
    profile's own time; ``scale`` is the factor by which the string's speeds were lowered to fit
    the path (1 when they fit).
    """

    profile: Profile
    diagnostics: tuple[Diagnostic, ...] = field(default=())
    intervals: tuple[tuple[float, float, str], ...] = field(default=())
    scale: float = 1.0


# --- constant-jerk pieces -------------------------------------------------------------------


@dataclass(slots=True)
class _Track:
    """A growing list of constant-jerk pieces: (duration s, jerk m/s^3)."""

    pieces: list[tuple[float, float]] = field(default_factory=list)

    def add(self, duration: float, jerk: float) -> None:
        if duration > _TINY:
            self.pieces.append((duration, jerk))

    def extend(self, pieces: Sequence[tuple[float, float]]) -> None:
        for d, j in pieces:
            self.add(d, j)

    @property
    def duration(self) -> float:
        return math.fsum(d for d, _ in self.pieces)


def _min_transition_time(dv: float, amax: float, jerk: float) -> float:
    """Shortest time (s) for a speed change of |dv| that starts and ends at zero acceleration."""
    dv = abs(dv)
    if dv <= _TINY:
        return 0.0
    if dv >= amax * amax / jerk:
        return dv / amax + amax / jerk
    return 2.0 * math.sqrt(dv / jerk)


def _transition(
    va: float, vb: float, amax: float, jerk: float, duration: float | None = None
) -> list[tuple[float, float]]:
    """Jerk-limited pieces from speed va to vb (zero acceleration at both ends).

    Without ``duration`` it is the shortest such change (what Ruckig computes); with it the peak
    acceleration is lowered so that the change takes exactly ``duration``.  The acceleration is
    antisymmetric about the middle, so the distance covered is ``duration * (va + vb) / 2``.
    """
    dv = vb - va
    if abs(dv) <= _TINY:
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


def _reachable_speed(u: float, d: FloatArray, amax: float, jerk: float) -> FloatArray:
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


def _ruckig_pieces(
    v0: float, v1: float, distance: float, vmax: float, amax: float, dmax: float, jerk: float
) -> list[tuple[float, float]]:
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


def _sample_pieces(pieces: Sequence[tuple[float, float]], v0: float) -> tuple[FloatArray, FloatArray]:
    """(s, v) at every piece boundary and every millisecond between: for checks against limits."""
    s_out = [0.0]
    v_out = [v0]
    s, v, a = 0.0, v0, 0.0
    for d, j in pieces:
        u = np.linspace(0.0, d, max(2, math.ceil(d / 0.001) + 1))[1:]
        s_out.extend(s + v * u + a * u * u / 2.0 + j * u**3 / 6.0)
        v_out.extend(v + a * u + j * u * u / 2.0)
        s, v, a = s + v * d + a * d * d / 2.0 + j * d**3 / 6.0, v + a * d + j * d * d / 2.0, a + j * d
    return np.array(s_out), np.array(v_out)


def _evaluate(pieces: Sequence[tuple[float, float]], v0: float, length: float) -> Profile:
    """Sample the pieces (starting at s=0, v=v0, a=0) uniformly at about PROFILE_STEP."""
    n = len(pieces)
    tk = np.zeros(n + 1)
    sk = np.zeros(n + 1)
    vk = np.zeros(n + 1)
    ak = np.zeros(n + 1)
    jk = np.zeros(n + 1)
    vk[0] = v0
    for i, (d, j) in enumerate(pieces):
        jk[i] = j
        tk[i + 1] = tk[i] + d
        sk[i + 1] = sk[i] + vk[i] * d + ak[i] * d * d / 2.0 + j * d**3 / 6.0
        vk[i + 1] = vk[i] + ak[i] * d + j * d * d / 2.0
        ak[i + 1] = ak[i] + j * d
        if abs(ak[i + 1]) < 1e-12:
            # Pieces are built to return to zero acceleration; drop the rounding residue.
            ak[i + 1] = 0.0
    duration = float(tk[-1])
    count = max(2, math.ceil(duration / PROFILE_STEP - 1e-9) + 1)
    t = np.linspace(0.0, duration, count)
    idx = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, max(n - 1, 0))
    u = t - tk[idx]
    jt = jk[idx]
    s = sk[idx] + vk[idx] * u + ak[idx] * u * u / 2.0 + jt * u**3 / 6.0
    v = vk[idx] + ak[idx] * u + jt * u * u / 2.0
    a = ak[idx] + jt * u
    s = np.minimum(np.maximum.accumulate(np.maximum(s, 0.0)), length)
    s[-1] = length
    v = np.maximum(v, 0.0)
    v[-1] = float(vk[-1]) if vk[-1] > 1e-12 else 0.0
    a[-1] = 0.0
    return Profile(t, s, v, a)


# --- limits along a path --------------------------------------------------------------------


def wheel_speed_limit(rtype: RobotType, curvature: float) -> float:
    """Top path speed (m/s) at ``curvature`` such that the outer wheel stays within its limit."""
    return rtype.max_speed / (1.0 + abs(curvature) * rtype.track_width / 2.0)


def joint_speed_limit(rtype: RobotType, k_before: float, k_after: float) -> float:
    """Top speed (m/s) at which a curvature jump from ``k_before`` to ``k_after`` is followable.

    The jump changes the wheel speeds stepwise by ``v |dk| b/2``; the motor follows a step of
    ``max_wheel_acceleration * CONTROL_PERIOD`` (at the rim) within one control period.
    """
    dk = abs(k_after - k_before)
    if dk <= 1e-9:
        return math.inf
    return rtype.max_acceleration * CONTROL_PERIOD / (dk * rtype.track_width / 2.0)


def _phases(path: Path, rtype: RobotType) -> list[_Phase]:
    """Split the path into gear phases with their speed-limit cells and acceleration bounds."""
    half_b = rtype.track_width / 2.0
    out: list[_Phase] = []
    groups: list[list[PathPiece]] = []
    for piece in path.pieces:
        if piece.length <= 0.0:
            continue
        if groups and groups[-1][-1].gear == piece.gear:
            groups[-1].append(piece)
        else:
            groups.append([piece])
    s0 = 0.0
    for group in groups:
        cells: list[tuple[float, float, float]] = []
        s = 0.0
        k_max = 0.0
        sigma_load = 0.0  # the largest v_lim^2 |sigma| over the phase's clothoid cells
        for i, piece in enumerate(group):
            if i > 0:
                prev = group[i - 1]
                cap = joint_speed_limit(rtype, prev.k_end, piece.k_start)
                if math.isfinite(cap):
                    cells.append((s, s, cap))
            k_max = max(k_max, abs(piece.k_start), abs(piece.k_end))
            if piece.k_start == piece.k_end:
                cells.append((s, s + piece.length, wheel_speed_limit(rtype, piece.k_start)))
            else:
                sigma = abs(piece.k_end - piece.k_start) / piece.length
                # The curvature change alone asks v^2 sigma b/2 of a wheel: keep it within
                # SIGMA_SHARE of the motor's acceleration so the rest is left for the profile.
                load = sigma * half_b
                sigma_cap = math.sqrt(SIGMA_SHARE * rtype.max_acceleration / load) if load > 0 else math.inf
                cell = min(_CELL, max(_CELL_MIN, _CELL_DK / sigma)) if sigma > 0 else _CELL
                m = max(1, math.ceil(piece.length / cell))
                edges = np.linspace(0.0, piece.length, m + 1)
                ks = piece.curvature_at(edges)
                for c in range(m):
                    # |k| is linear on a cell, so its worst value is at one end.
                    worst = max(abs(float(ks[c])), abs(float(ks[c + 1])))
                    lim = min(wheel_speed_limit(rtype, worst), sigma_cap)
                    cells.append((s + edges[c], s + edges[c + 1], lim))
                    sigma_load = max(sigma_load, lim * lim * sigma)
            s += piece.length
        # |wheel accel| <= |a| (1 + |k| b/2) + v^2 |sigma| b/2 must stay within the motor's limit.
        spare = rtype.max_acceleration - sigma_load * half_b
        accel = spare / (1.0 + k_max * half_b)
        out.append(_Phase(s0, s, tuple(cells), min(c[2] for c in cells), accel))
        s0 += s
    return out


# --- time-optimal phases ---------------------------------------------------------------------


def _optimal_phase(
    phase: _Phase,
    vmax: float,
    v0: float,
    v1: float,
    a_start: float,
    a_mid: float,
    d_mid: float,
    d_end: float,
    jerk: float,
) -> tuple[list[tuple[float, float]], float]:
    """Time-optimal pieces over the phase from speed v0 to (at most) v1; returns the end speed.

    Plateaus of the velocity limit curve are where the lower envelope of jerk-limited
    acceleration and braking curves (from every cell's limit and from both ends) touches the
    limit; each plateau is driven at its limit and Ruckig joins neighbours with constant limits
    (the lowest limit between them), which keeps every sample under the curve.
    """
    length = phase.length
    cells = [(a, b, min(lim, vmax)) for a, b, lim in phase.cells]
    # The end speed cannot exceed what the phase lets the robot reach from v0.
    v1 = min(v1, float(_reachable_speed(v0, np.array([length]), a_start, jerk)[0]))
    lims = {c[2] for c in cells}
    if len(lims) == 1:
        lim = cells[0][2]
        return _ruckig_pieces(v0, v1, length, lim, a_start, d_end, jerk), v1
    n = max(50, min(20000, math.ceil(length / _GRID)))
    edges = sorted({0.0, length, *(c[0] for c in cells), *(c[1] for c in cells)})
    grid = np.unique(np.concatenate([np.linspace(0.0, length, n + 1), np.array(edges)]))
    lim_at = np.full(grid.shape, np.inf)
    for a, b, lim in cells:
        inside = (grid >= a - 1e-12) & (grid <= b + 1e-12)
        lim_at[inside] = np.minimum(lim_at[inside], lim)
    env = lim_at.copy()
    env = np.minimum(env, _reachable_speed(v0, grid, a_start, jerk))
    env = np.minimum(env, _reachable_speed(v1, length - grid, d_end, jerk))
    for a, b, lim in cells:
        after = grid > b
        if after.any():
            env[after] = np.minimum(env[after], _reachable_speed(lim, grid[after] - b, a_mid, jerk))
        before = grid < a
        if before.any():
            env[before] = np.minimum(env[before], _reachable_speed(lim, a - grid[before], d_mid, jerk))
    touching = env >= lim_at * (1.0 - 1e-9)
    # Anchors: (s, speed) of plateau ends, with the phase's ends always included.
    anchors: list[tuple[float, float]] = [(0.0, v0)]
    i = 0
    while i < len(grid):
        if touching[i]:
            k = i
            while k + 1 < len(grid) and touching[k + 1]:
                k += 1
            speed = float(np.min(env[i : k + 1]))
            for s in (float(grid[i]), float(grid[k])):
                if anchors[-1][0] < s - 1e-12:
                    anchors.append((s, speed))
            i = k + 1
        else:
            i += 1
    if anchors[-1][0] < length - 1e-12:
        anchors.append((length, v1))
    else:
        anchors[-1] = (length, v1)
    # Grid rounding can leave neighbouring anchors a hair inconsistent; a backward and a forward
    # pass make every join feasible with the limits Ruckig will use (speeds only ever drop).
    last = len(anchors) - 1
    for idx in range(last - 1, 0, -1):
        (sa, va), (sb, vb) = anchors[idx], anchors[idx + 1]
        dmax = d_end if idx == last - 1 else d_mid
        if va > vb:
            brake = float(_reachable_speed(vb, np.array([sb - sa]), dmax, jerk)[0])
            anchors[idx] = (sa, min(va, max(vb, brake * (1.0 - 1e-9))))
    pieces: list[tuple[float, float]] = []
    for idx in range(len(anchors) - 1):
        (sa, va), (sb, vb) = anchors[idx], anchors[idx + 1]
        if sb - sa <= _TINY:
            anchors[idx + 1] = (sb, va)
            continue
        between = (grid > sa + 1e-12) & (grid < sb - 1e-12)
        low = float(np.min(lim_at[between])) if between.any() else min(va, vb)
        if va > 0.0 and abs(va - vb) <= 1e-12 and low >= va - 1e-12:
            pieces.append(((sb - sa) / va, 0.0))  # a plateau: cruise
            continue
        amax = a_start if idx == 0 else a_mid
        dmax = d_end if idx == len(anchors) - 2 else d_mid
        if vb > va:
            # Rounding in the envelope can leave a climb a hair out of reach: take what is
            # reachable (the next join then starts from it, which only makes it easier).
            reach = float(_reachable_speed(va, np.array([sb - sa]), amax, jerk)[0])
            if reach < vb:
                vb = max(va, reach * (1.0 - 1e-9))
                anchors[idx + 1] = (sb, vb)
        # First try Ruckig with the ends' own speeds allowed throughout (usually the limit curve
        # is far above the transition) and check it against the limit at every grid point; if it
        # crosses the curve, keep to the lowest limit between the anchors instead.
        high = max(low, va, vb)
        trial = _ruckig_pieces(va, vb, sb - sa, high, amax, dmax, jerk)
        if high > low + 1e-12:
            ts, vs = _sample_pieces(trial, va)
            if np.any(np.interp(grid[between] - sa, ts, vs) > lim_at[between] * (1.0 + 1e-9)):
                # If even that is infeasible, the crossing is within rounding: keep the first.
                with contextlib.suppress(RuntimeError, RuckigError):
                    trial = _joined(va, vb, sb - sa, low, amax, dmax, jerk)
        pieces.extend(trial)
    return pieces, anchors[-1][1]


def _joined(
    va: float, vb: float, distance: float, cap: float, amax: float, dmax: float, jerk: float
) -> list[tuple[float, float]]:
    """Pieces from va to vb over ``distance``, at most ``cap`` once away from the ends.

    Where ``va`` is above ``cap`` (the limit drops just beyond a plateau) Ruckig first brakes
    into the limit without pausing at zero acceleration; where ``vb`` is above it, a shortest
    transition at the very end climbs to the next plateau.
    """
    post: list[tuple[float, float]] = []
    rest = distance
    if vb > cap + 1e-12:
        post = _transition(cap, vb, amax, jerk)
        rest -= _min_transition_time(vb - cap, amax, jerk) * (vb + cap) / 2.0
        vb = cap
    if rest <= 1e-12:
        return post
    return _ruckig_pieces(va, vb, rest, cap, amax, dmax, jerk) + post


# --- shaped phases ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Shape:
    pieces: list[tuple[float, float]]
    intervals: list[tuple[float, float, str]]
    end_speed: float


def _shape(
    plan: ControlPlan,
    length: float,
    levels: Sequence[float],
    scale: float,
    v0: float,
    v1: float,
    accel: tuple[float, float, float],
    jerk: float,
) -> _Shape | None:
    """The shaped pieces at speed ``scale`` (None if the string does not fit the path).

    ``levels`` are the speeds before the first interval and after each one; ``accel`` is
    (normal acceleration, normal deceleration, physical bound).
    """
    a_norm, d_norm, a_phys = accel
    u = [scale * x for x in levels]
    a_start = a_phys if plan.start == "hard" else (a_norm if u[0] >= v0 else d_norm)
    end_speed = min(v1, u[-1]) if plan.end == "handover" else 0.0
    d_end = a_phys if plan.end == "hard" else d_norm
    start = _transition(v0, u[0], a_start, jerk)
    end = _transition(u[-1], end_speed, d_end, jerk)
    t_start = math.fsum(d for d, _ in start)
    t_end = math.fsum(d for d, _ in end)
    fixed = t_start * (v0 + u[0]) / 2.0 + t_end * (u[-1] + end_speed) / 2.0
    per_tau = 0.0
    tau_min = 0.0
    dips: list[float] = []
    for i, kind in enumerate(plan.intervals):
        ua, ub = u[i], u[i + 1]
        per_tau += (ua + ub) / 2.0
        if kind in ("rise", "fall"):
            tau_min = max(tau_min, _min_transition_time(ub - ua, a_phys, jerk))
        elif kind == "jump":
            t_dip = 2.0 * _min_transition_time(ua, a_phys, jerk)
            dips.append(t_dip)
            tau_min = max(tau_min, t_dip)
            # The dip covers half the distance of holding for its time.
            fixed -= t_dip * ua / 2.0
    if per_tau <= 0.0:
        return None
    tau = (length - fixed) / per_tau
    if tau < tau_min - 1e-12 or tau <= 0.0:
        return None
    tau = max(tau, tau_min)
    track = _Track()
    track.extend(start)
    intervals: list[tuple[float, float, str]] = []
    t = t_start
    for i, kind in enumerate(plan.intervals):
        ua, ub = u[i], u[i + 1]
        if kind in ("rise", "fall"):
            track.extend(_transition(ua, ub, a_phys, jerk, tau))
        elif kind == "jump":
            t_dip = 2.0 * _min_transition_time(ua, a_phys, jerk)
            side = (tau - t_dip) / 2.0
            track.add(side, 0.0)
            track.extend(_transition(ua, 0.0, a_phys, jerk))
            track.extend(_transition(0.0, ua, a_phys, jerk))
            track.add(side, 0.0)
        else:
            track.add(tau, 0.0)
        intervals.append((t, t + tau, kind))
        t += tau
    track.extend(end)
    return _Shape(track.pieces, intervals, end_speed)


def _shaped_phase(
    plan: ControlPlan,
    phase: _Phase,
    base: float,
    v0: float,
    v1: float,
    accel: tuple[float, float, float],
    jerk: float,
) -> tuple[_Shape | None, float, bool]:
    """Shape the phase by its plan; returns (shape, scale, whether levels were clamped)."""
    top = phase.top
    wanted = [base * SPEED_STEP**level for level in (0, *plan.levels)]
    levels = [min(w, top) for w in wanted]
    clamped = any(w > top * (1.0 + 1e-9) and lv > 0 for w, lv in zip(wanted, (0, *plan.levels), strict=True))
    shape = _shape(plan, phase.length, levels, 1.0, v0, v1, accel, jerk)
    if shape is not None:
        return shape, 1.0, clamped
    lo, hi = 0.0, 1.0
    best: _Shape | None = None
    for _ in range(48):
        mid = 0.5 * (lo + hi)
        trial = _shape(plan, phase.length, levels, mid, v0, v1, accel, jerk)
        if trial is None:
            hi = mid
        else:
            lo, best = mid, trial
    return best, lo, clamped


# --- segments and chains ---------------------------------------------------------------------


def profile_segment(
    segment: Segment,
    path: Path,
    rtype: RobotType,
    v_in: float = 0.0,
    v_out: float = 0.0,
) -> SegmentProfile:
    """Profile one move along ``path``, starting at ``v_in`` and ending at (at most) ``v_out``.

    ``v_in`` is used only when the control string starts with ``=``, ``v_out`` only when it
    ends with ``=``; the caller (:func:`profile_chain`) keeps both within the joint's limits.
    """
    plan = parse_control(segment.control)
    phases = _phases(path, rtype)
    if not phases:
        return SegmentProfile(Profile.still(0.0))
    diagnostics: list[Diagnostic] = []
    plans = plan.split([p.length for p in phases])
    jerk = rtype.max_jerk
    pieces: list[tuple[float, float]] = []
    intervals: list[tuple[float, float, str]] = []
    scale_min = 1.0
    clamped_any = False
    start_speed = v_in if plan.start == "carry" else 0.0
    t_offset = 0.0
    for n, (phase, sub) in enumerate(zip(phases, plans, strict=True)):
        first, last = n == 0, n == len(phases) - 1
        v0 = start_speed if first else 0.0
        v1 = v_out if (last and sub.end == "handover") else 0.0
        a_phys = phase.accel
        a_norm = min(segment.speed.acceleration, a_phys)
        d_norm = min(segment.speed.deceleration, a_phys)
        base = min(segment.speed.max_speed, phase.top)
        if sub.shapeless:
            a_start = a_phys if sub.start == "hard" else a_norm
            d_end = a_phys if sub.end == "hard" else d_norm
            phase_pieces, _ = _optimal_phase(
                phase, segment.speed.max_speed, v0, v1, a_start, a_norm, d_norm, d_end, jerk
            )
        else:
            shape, scale, clamped = _shaped_phase(sub, phase, base, v0, v1, (a_norm, d_norm, a_phys), jerk)
            clamped_any = clamped_any or clamped
            if shape is None:
                scale_min = 0.0
                a_start = a_phys if sub.start == "hard" else a_norm
                phase_pieces, _ = _optimal_phase(phase, base, v0, v1, a_start, a_norm, d_norm, d_norm, jerk)
            else:
                scale_min = min(scale_min, scale)
                phase_pieces = shape.pieces
                intervals.extend((t_offset + a, t_offset + b, k) for a, b, k in shape.intervals)
        pieces.extend(p for p in phase_pieces if p[0] > _TINY)
        t_offset = math.fsum(d for d, _ in pieces)
    profile = _evaluate(pieces, start_speed, path.length)
    where = f"control string {plan.text!r} of {segment.kind}"
    if clamped_any:
        diagnostics.append(
            warning(
                "limit",
                f"{where} asks for more speed than {segment.robot} can drive on this path "
                f"({min(p.top for p in phases):.2f} m/s at most); the faster levels are clamped",
                segment.src,
                (segment.robot,),
            )
        )
    if scale_min < 1.0 - 1e-6:
        diagnostics.append(
            warning(
                "limit",
                f"{where} does not fit a {path.length:.2f} m move at the set speed and "
                f"acceleration; its speeds are scaled down to {100.0 * scale_min:.0f} %",
                segment.src,
                (segment.robot,),
            )
        )
    return SegmentProfile(profile, tuple(diagnostics), tuple(intervals), scale_min)


def _end_state(path: Path) -> tuple[float, int]:
    """Curvature and gear at the end of a path."""
    for piece in reversed(path.pieces):
        if piece.length > 0.0:
            return piece.k_end, piece.gear
    return 0.0, 1


def _start_state(path: Path) -> tuple[float, int]:
    """Curvature and gear at the start of a path."""
    for piece in path.pieces:
        if piece.length > 0.0:
            return piece.k_start, piece.gear
    return 0.0, 1


def _handover_speed(before: Segment, path_before: Path, after: Segment, path_after: Path, rtype: RobotType) -> float:
    """The highest speed (m/s, > 0) at which ``before`` may hand over to ``after`` with ``=``."""
    k0, g0 = _end_state(path_before)
    k1, g1 = _start_state(path_after)
    if g0 != g1:
        return 0.0
    cap = min(
        wheel_speed_limit(rtype, k0),
        wheel_speed_limit(rtype, k1),
        joint_speed_limit(rtype, k0, k1),
    )
    nxt = _phases(path_after, rtype)[0]
    # A shapeless next move holds at most its own maxSpeed; a shaped one may carry any level.
    cruise = after.speed.max_speed if parse_control(after.control).shapeless else math.inf
    cap = min(cap, cruise, nxt.top)
    # The next move must still be able to stop within its first phase at its own deceleration.
    decel = min(after.speed.deceleration, nxt.accel)
    stop = float(_reachable_speed(0.0, np.array([0.5 * nxt.length]), decel, rtype.max_jerk)[0])
    return min(cap, stop)


def profile_chain(
    segments: Sequence[Segment],
    paths: Sequence[Path | None],
    rtype: RobotType,
    stops_after: Sequence[bool],
) -> tuple[list[Profile], list[Diagnostic]]:
    """Speed profiles for one robot's segments, in order.

    ``paths[i]`` is ``None`` for a wait; ``stops_after[i]`` is True when a barrier follows
    segment i, so the robot must stand still there.  A trailing ``=`` hands the speed over to
    the next segment when that one starts with ``=``, drives on in the same gear and no barrier
    or wait comes between; otherwise the move stops normally.
    """
    profiles: list[Profile] = []
    diagnostics: list[Diagnostic] = []
    carry = 0.0
    for i, seg in enumerate(segments):
        path = paths[i]
        if path is None or seg.is_wait or path.length <= 0.0:
            duration = getattr(seg.spec, "duration", 0.0) if seg.is_wait else 0.0
            profiles.append(Profile.still(float(duration)))
            carry = 0.0
            continue
        plan = parse_control(seg.control)
        v_out = 0.0
        if plan.end == "handover" and i + 1 < len(segments) and not stops_after[i]:
            nxt, nxt_path = segments[i + 1], paths[i + 1]
            if (
                nxt_path is not None
                and not nxt.is_wait
                and nxt_path.length > 0.0
                and parse_control(nxt.control).start == "carry"
            ):
                v_out = _handover_speed(seg, path, nxt, nxt_path, rtype)
        result = profile_segment(seg, path, rtype, v_in=carry, v_out=v_out)
        profiles.append(result.profile)
        diagnostics.extend(result.diagnostics)
        carry = result.profile.end_speed if v_out > 0.0 else 0.0
    return profiles, diagnostics
