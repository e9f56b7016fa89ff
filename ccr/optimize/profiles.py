"""Speed profiles: time-parameterise each path within the robot's wheel limits.

``profile_chain`` profiles one robot's segments in order (``=`` hand-overs link neighbours).
Each path is split into gear phases (the robot stops at every cusp) and each phase is driven
either

* time-optimally (no control string, or one whose intervals only hold): a velocity limit curve
  ``v_lim(s) = min(maxSpeed, W / (1 + |k(s)| b/2))`` (W the wheel rim speed limit, b the track
  width), whose plateaus are found with jerk-limited braking and acceleration envelopes; between
  consecutive plateaus one Ruckig trajectory joins them exactly, with the acceleration bound of
  the stretch it drives.  A join that would cross the curve becomes the quicker of a join under
  the highest constant cap that keeps below it and a single brake started earlier (or climb
  ended later) that passes under it, so a falling limit is followed closely.  The result is
  checked against the limit as a whole, with more conservative tiers as the fallback.  On lines
  and arcs this is a single Ruckig call, which is time-optimal under the jerk limit; or
* shaped by its control string (see :mod:`ccr.ir`): start ramp, n intervals of
  equal time, end ramp, built from the same symmetric jerk-limited speed transitions that Ruckig
  produces, with the interval length solved so that the move covers its path exactly and each
  level clamped by the limit where it is driven.

Everything is represented as pieces of constant jerk, so accelerations are continuous and the
tabulated samples are exact evaluations of a cubic, not integrations.

Wheel acceleration on a curve is ``a (1 + k b/2) + v^2 (dk/ds) b/2``; the path acceleration is
bounded per stretch (per phase for shaped moves) so that this stays within the motor's limit.
Where curvature jumps while the robot moves (at an ``=`` joint between two moves, or inside a
path with a corner in curvature) one wheel's speed changes stepwise by ``v |dk| b/2``: the
speed there is limited so that this step is at most what the motor can follow in one 20 ms
control period, ``max_wheel_acceleration * 0.02`` (linear at the rim).  Where that cap slows
an ``=`` hand-over by more than 10 %, :func:`profile_chain` warns (``limit``).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from ruckig import InputParameter, Result, Ruckig, RuckigError, Trajectory

from ccr.defaults import CONTROL_PERIOD, SIGMA_SHARE
from ccr.diagnostics import Diagnostic, warning
from ccr.ir import SPEED_STEP, ControlPlan, FloatArray, Path, PathPiece, Profile, RobotType, Segment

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
#: Relative room left below the speed a join could just reach, so Ruckig's own tolerances never
#: find the join a hair too short (it then cruises for a few micrometres instead).
_ROOM = 1e-6
#: Bisection steps for the highest constant cap of a join that would otherwise cross the limit.
_CAP_STEPS = 10
#: Rounds of clamping a shaped move's levels to the limit where they are driven.
_LEVEL_ROUNDS = 30
#: Resolution (m) of the velocity-limit grid on which plateaus are located.
_GRID = 0.002
_TINY = 1e-12


@dataclass(frozen=True, slots=True)
class _Phase:
    """One gear phase of a path with its limits (m/s, m/s^2)."""

    s0: float
    length: float
    #: (s_begin, s_end, speed limit, bound on |path acceleration| at that limit, 1 + |k|_max b/2,
    #: |sigma| b/2) in local s; a cell with s_begin == s_end is the speed cap at a curvature jump
    #: (no acceleration bound of its own).
    cells: tuple[tuple[float, float, float, float, float, float], ...]
    top: float  # the lowest wheel limit on the phase (what a held speed may be everywhere)
    accel: float  # the lowest acceleration bound on the phase (what holds everywhere on it)
    motor: float  # the wheels' acceleration limit (m/s^2 at the rim)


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


def _reachable_speed(u: float, d: FloatArray, amax: float | FloatArray, jerk: float) -> FloatArray:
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


def _knots(
    pieces: Sequence[tuple[float, float]], v0: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Times, progress, speed, acceleration and jerk at the start of every constant-jerk piece
    (starting at s=0, v=v0, a=0); one more knot than pieces closes the last one."""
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
    return tk, sk, vk, ak, jk


def _at_times(
    knots: tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray], t: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(s, v, a) at times ``t`` from the knots of constant-jerk pieces."""
    tk, sk, vk, ak, jk = knots
    n = tk.size - 1
    idx = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, max(n - 1, 0))
    u = t - tk[idx]
    jt = jk[idx]
    s = sk[idx] + vk[idx] * u + ak[idx] * u * u / 2.0 + jt * u**3 / 6.0
    v = vk[idx] + ak[idx] * u + jt * u * u / 2.0
    a = ak[idx] + jt * u
    return s, v, a


def _sample_pieces(pieces: Sequence[tuple[float, float]], v0: float) -> tuple[FloatArray, FloatArray]:
    """(s, v) at every piece boundary and every millisecond between: for checks against limits."""
    knots = _knots(pieces, v0)
    tk = knots[0]
    t = np.union1d(np.arange(0.0, tk[-1], 0.001), tk)
    s, v, _ = _at_times(knots, t)
    return s, v


def _evaluate(pieces: Sequence[tuple[float, float]], v0: float, length: float) -> Profile:
    """The exact profile of constant-jerk pieces starting at s=0, v=v0, a=0."""
    return Profile.from_jerks(pieces, v0, length)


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
    """Split the path into gear phases with their speed-limit cells and acceleration bounds.

    Each cell carries the speed limit of its worst point and the path acceleration that keeps
    both wheels within the motor's limit there: ``|a| (1 + |k| b/2) + v^2 |sigma| b/2 <= A``
    with v at the cell's limit, so ``(A - lim^2 |sigma| b/2) / (1 + |k|_max b/2)``.
    """
    half_b = rtype.track_width / 2.0
    amax = rtype.max_acceleration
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
        cells: list[tuple[float, float, float, float, float, float]] = []
        s = 0.0
        for i, piece in enumerate(group):
            if i > 0:
                prev = group[i - 1]
                cap = joint_speed_limit(rtype, prev.k_end, piece.k_start)
                if math.isfinite(cap):
                    cells.append((s, s, cap, math.inf, 1.0, 0.0))
            if piece.k_start == piece.k_end:
                k = abs(piece.k_start)
                kf = 1.0 + k * half_b
                cells.append((s, s + piece.length, wheel_speed_limit(rtype, k), amax / kf, kf, 0.0))
            else:
                sigma = abs(piece.k_end - piece.k_start) / piece.length
                # The curvature change alone asks v^2 sigma b/2 of a wheel: keep it within
                # SIGMA_SHARE of the motor's acceleration so the rest is left for the profile.
                load = sigma * half_b
                sigma_cap = math.sqrt(SIGMA_SHARE * amax / load) if load > 0 else math.inf
                cell = min(_CELL, max(_CELL_MIN, _CELL_DK / sigma)) if sigma > 0 else _CELL
                m = max(1, math.ceil(piece.length / cell))
                edges = np.linspace(0.0, piece.length, m + 1)
                ks = piece.curvature_at(edges)
                for c in range(m):
                    # |k| is linear on a cell, so its worst value is at one end.
                    worst = max(abs(float(ks[c])), abs(float(ks[c + 1])))
                    lim = min(wheel_speed_limit(rtype, worst), sigma_cap)
                    kf = 1.0 + worst * half_b
                    cells.append((s + edges[c], s + edges[c + 1], lim, (amax - lim * lim * load) / kf, kf, load))
            s += piece.length
        top = min(c[2] for c in cells)
        out.append(_Phase(s0, s, tuple(cells), top, min(c[3] for c in cells), amax))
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
    local: tuple[bool, bool] = (True, True),
) -> tuple[list[tuple[float, float]], float]:
    """Time-optimal pieces over the phase from speed v0 to (at most) v1; returns the end speed.

    ``a_*`` and ``d_*`` are the requested acceleration bounds (``math.inf`` for "as hard as the
    robot can"); every stretch is driven with the lower of them and the physical bound of the
    cells it crosses, so a straight before a sharp clothoid accelerates at the straight's bound.

    Plateaus of the velocity limit curve are where the lower envelope of jerk-limited
    acceleration and braking curves (from every cell's limit and from both ends) touches the
    limit; each plateau is driven at its limit and Ruckig joins neighbours.  A join that would
    cross the curve is driven under the highest constant cap that keeps it below (bisection),
    not under the lowest limit between the plateaus.

    The plateaus come from braking envelopes of single cells; where the limit falls steeply
    (a straight into the sharpest clothoid) a brake that starts at zero acceleration may not
    pass under all of them at the local acceleration bounds.  The result is therefore checked
    as a whole, and if it crosses the limit anywhere the phase is planned again with the
    phase's lowest bound for braking, then for accelerating, then for both (``local`` says
    which of acceleration and braking use local bounds); the gentler envelopes start braking
    (or accelerating) early enough, and the last tier is the uniform bound that always fits.
    """
    length = phase.length
    cells = [(c[0], c[1], min(c[2], vmax), c[3], c[4], c[5]) for c in phase.cells]
    acc_all = phase.accel
    # The end speed cannot exceed what the phase lets the robot reach from v0.
    v1 = min(v1, float(_reachable_speed(v0, np.array([length]), min(a_start, acc_all), jerk)[0]))
    lims = {c[2] for c in cells}
    if len(lims) == 1:
        lim = cells[0][2]
        return _ruckig_pieces(v0, v1, length, lim, min(a_start, acc_all), min(d_end, acc_all), jerk), v1
    n = max(50, min(20000, math.ceil(length / _GRID)))
    edges = sorted({0.0, length, *(c[0] for c in cells), *(c[1] for c in cells)})
    grid = np.unique(np.concatenate([np.linspace(0.0, length, n + 1), np.array(edges)]))
    lim_at = np.full(grid.shape, np.inf)
    acc_at = np.full(grid.shape, np.inf)
    kf_at = np.ones(grid.shape)
    load_at = np.zeros(grid.shape)
    for a, b, lim, acc, kf, load in cells:
        inside = (grid >= a - 1e-12) & (grid <= b + 1e-12)
        lim_at[inside] = np.minimum(lim_at[inside], lim)
        acc_at[inside] = np.minimum(acc_at[inside], acc)
        kf_at[inside] = np.maximum(kf_at[inside], kf)
        load_at[inside] = np.maximum(load_at[inside], load)
    acc_at = np.minimum(acc_at, 2.0 * acc_all + 1.0)  # joint points only: finite, never binding
    uniform = np.full(grid.shape, acc_all)
    acc_up = acc_at if local[0] else uniform
    acc_dn = acc_at if local[1] else uniform
    # The limit between grid points, piecewise constant over the cells (for sample checks).
    bounds = np.array(edges)
    mids = 0.5 * (bounds[:-1] + bounds[1:])
    lim_seg = np.full(mids.shape, np.inf)
    for a, b, lim, *_ in cells:
        if b > a:
            inside = (mids > a) & (mids < b)
            lim_seg[inside] = np.minimum(lim_seg[inside], lim)

    def run_min(values: FloatArray, cap: float) -> FloatArray:
        return np.asarray(np.minimum.accumulate(np.minimum(values, cap)), dtype=np.float64)

    env = lim_at.copy()
    env = np.minimum(env, _reachable_speed(v0, grid, run_min(acc_up, a_start), jerk))
    env = np.minimum(env, _reachable_speed(v1, length - grid, run_min(acc_dn[::-1], d_end)[::-1], jerk))
    for a, b, lim, acc, *_ in cells:
        # The bound of the cell itself too: a brake that reaches the cell's limit there goes on
        # braking across it if the limit keeps falling (a clothoid's cells).
        after = grid > b
        if after.any():
            acc_f = np.minimum(run_min(acc_up[after], a_mid), acc if local[0] else acc_all)
            env[after] = np.minimum(env[after], _reachable_speed(lim, grid[after] - b, acc_f, jerk))
        before = grid < a
        if before.any():
            acc_b = np.minimum(run_min(acc_dn[before][::-1], d_mid)[::-1], acc if local[1] else acc_all)
            env[before] = np.minimum(env[before], _reachable_speed(lim, a - grid[before], acc_b, jerk))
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

    def local_acc(sa: float, sb: float, vtop: float = math.inf, braking: bool = False) -> float:
        """The path acceleration that keeps both wheels within the motor's limit on [sa, sb].

        At speeds up to ``vtop`` (at most each point's limit) the curvature change asks
        v^2 |sigma| b/2 of a wheel, so the bound is (A - v^2 |sigma| b/2) / (1 + |k| b/2).
        """
        span = (grid >= sa - 1e-12) & (grid <= sb + 1e-12)
        if not span.any():
            return acc_all
        if not local[1 if braking else 0]:
            return acc_all
        if not math.isfinite(vtop):
            return float(np.min(acc_at[span]))
        v = np.minimum(lim_at[span], vtop)
        return float(np.min(np.minimum((phase.motor - v * v * load_at[span]) / kf_at[span], 2.0 * acc_all + 1.0)))

    # Grid rounding can leave neighbouring anchors a hair inconsistent; a backward and a forward
    # pass make every join feasible with the limits Ruckig will use (speeds only ever drop).
    last = len(anchors) - 1
    for idx in range(last - 1, 0, -1):
        (sa, va), (sb, vb) = anchors[idx], anchors[idx + 1]
        # The same bound the join will use (its fastest speed is at most top).
        inner = (grid > sa + 1e-12) & (grid < sb - 1e-12)
        top = max(float(np.min(lim_at[inner])) if inner.any() else min(va, vb), va, vb)
        dmax = min(d_end if idx == last - 1 else d_mid, local_acc(sa, sb, top, braking=True))
        if va > vb:
            brake = float(_reachable_speed(vb, np.array([sb - sa]), dmax, jerk)[0])
            anchors[idx] = (sa, min(va, max(vb, brake * (1.0 - _ROOM))))

    def crosses(trial: list[tuple[float, float]], va: float, sa: float, sb: float, margin: float) -> bool:
        """Whether the pieces (from sa at va) exceed the limit: at grid points and 1 ms samples."""
        ts, vs = _sample_pieces(trial, va)
        between = (grid > sa + 1e-12) & (grid < sb - 1e-12)
        if np.any(np.interp(grid[between] - sa, ts, vs) > lim_at[between] * (1.0 + margin)):
            return True
        where = np.clip(np.searchsorted(bounds, sa + ts, side="right") - 1, 0, len(lim_seg) - 1)
        return bool(np.any(vs > lim_seg[where] * (1.0 + margin)))

    def step(va: float, vb: float, s_from: float, at: float, s_to: float, acc: float) -> list[tuple[float, float]]:
        """Cruise at va from s_from, one shortest transition to vb starting at ``at``, cruise on.

        Both speeds are above zero (a cruise at zero covers nothing).
        """
        d_tr = _min_transition_time(vb - va, acc, jerk) * (va + vb) / 2.0
        out = [((at - s_from) / va, 0.0)] if at > s_from + _TINY and va > 0.0 else []
        out += _transition(va, vb, acc, jerk)
        rest = s_to - at - d_tr
        if rest > _TINY and vb > 0.0:
            out.append((rest / vb, 0.0))
        return out

    def duration(trial: list[tuple[float, float]]) -> float:
        return math.fsum(d for d, _ in trial)

    pieces: list[tuple[float, float]] = []
    cruise: tuple[int, float] | None = None  # (index in pieces, start s) of a plateau just driven
    for idx in range(len(anchors) - 1):
        (sa, va), (sb, vb) = anchors[idx], anchors[idx + 1]
        if sb - sa <= _TINY:
            anchors[idx + 1] = (sb, va)
            continue
        between = (grid > sa + 1e-12) & (grid < sb - 1e-12)
        low = float(np.min(lim_at[between])) if between.any() else min(va, vb)
        if va > 0.0 and abs(va - vb) <= 1e-12 and low >= va - 1e-12:
            pieces.append(((sb - sa) / va, 0.0))  # a plateau: cruise
            cruise = (len(pieces) - 1, sa)
            continue
        prev_cruise, cruise = cruise, None
        # Bounded by the fastest this join can be: Ruckig keeps it at or below max(low, va, vb)
        # (and below the limit at every point, which the checks below enforce).
        top_here = max(low, va, vb)
        amax = min(a_start if idx == 0 else a_mid, local_acc(sa, sb, top_here))
        dmax = min(d_end if idx == len(anchors) - 2 else d_mid, local_acc(sa, sb, top_here, braking=True))
        if vb > va:
            # Rounding in the envelope can leave a climb a hair out of reach: take what is
            # reachable (the next join then starts from it, which only makes it easier).
            reach = float(_reachable_speed(va, np.array([sb - sa]), amax, jerk)[0])
            if reach < vb:
                vb = max(va, reach * (1.0 - _ROOM))
                anchors[idx + 1] = (sb, vb)
        # First try Ruckig with the ends' own speeds allowed throughout (usually the limit curve
        # is far above the transition) and check it against the limit.
        high = max(low, va, vb)
        trial = _ruckig_pieces(va, vb, sb - sa, high, amax, dmax, jerk)
        if not (high > low + 1e-12 and crosses(trial, va, sa, sb, 1e-9)):
            pieces.extend(trial)
            continue
        # It crosses the curve.  Two remedies, the quicker wins (checked at every piece
        # boundary, where a touching plateau begins, and every millisecond):
        # (1) the highest constant cap between the lowest limit and that speed (bisection);
        best: list[tuple[float, float]] | None = None
        with contextlib.suppress(RuntimeError, RuckigError):
            best = _joined(va, vb, sb - sa, low, amax, dmax, jerk)
            if crosses(best, va, sa, sb, 1e-9):
                best = None
        lo_c, hi_c = low, high
        for _ in range(_CAP_STEPS):
            mid = 0.5 * (lo_c + hi_c)
            try:
                cand = _joined(va, vb, sb - sa, mid, amax, dmax, jerk)
            except (RuntimeError, RuckigError):
                hi_c = mid
                continue
            if crosses(cand, va, sa, sb, 1e-9):
                hi_c = mid
            else:
                lo_c, best = mid, cand
        best_from = sa
        # (2) a single brake started earlier (into the plateau before, if one was just driven),
        # or a single climb ended later (into the plateau after): the latest brake / earliest
        # end that passes under the curve (bisection).  This follows a falling limit closely
        # where the cells' braking envelopes, each from zero acceleration, cannot.
        if va > vb > 0.0:  # (a stop has to end exactly at its anchor: no family)
            acc = dmax
            s_from = prev_cruise[1] if prev_cruise is not None else sa
            if prev_cruise is not None:
                acc = min(acc, local_acc(s_from, sb, top_here, braking=True))
            d_tr = _min_transition_time(va - vb, acc, jerk) * (va + vb) / 2.0
            if sb - s_from >= d_tr:
                first = step(va, vb, s_from, s_from, sb, acc)
                if not crosses(first, va, s_from, sb, 1e-9):
                    lo_s, hi_s, found = s_from, sb - d_tr, first
                    for _ in range(_CAP_STEPS + 4):
                        mid = 0.5 * (lo_s + hi_s)
                        cand = step(va, vb, s_from, mid, sb, acc)
                        if crosses(cand, va, s_from, sb, 1e-9):
                            hi_s = mid
                        else:
                            lo_s, found = mid, cand
                    old = duration(best) + (sa - s_from) / va if best is not None else math.inf
                    if duration(found) < old:
                        best, best_from = found, s_from
        elif vb > va > 0.0:
            nxt = anchors[idx + 2] if idx + 2 < len(anchors) else None
            s_to = sb
            if nxt is not None and abs(nxt[1] - vb) <= 1e-12:
                ahead = (grid > sb + 1e-12) & (grid < nxt[0] - 1e-12)
                if not ahead.any() or float(np.min(lim_at[ahead])) >= vb - 1e-12:
                    s_to = nxt[0]  # the next stretch is a plateau at vb: the climb may end in it
            acc = min(amax, local_acc(sa, s_to, top_here))
            d_tr = _min_transition_time(vb - va, acc, jerk) * (va + vb) / 2.0
            if s_to - sa >= d_tr:
                last_ = step(va, vb, sa, s_to - d_tr, s_to, acc)
                if not crosses(last_, va, sa, s_to, 1e-9):
                    lo_e, hi_e, found = sa + d_tr, s_to, last_
                    for _ in range(_CAP_STEPS + 4):
                        mid = 0.5 * (lo_e + hi_e)
                        cand = step(va, vb, sa, mid - d_tr, mid, acc)
                        if crosses(cand, va, sa, mid, 1e-9):
                            lo_e = mid
                        else:
                            hi_e, found = mid, cand
                    end = hi_e
                    if end <= sb + _TINY:
                        found = step(va, vb, sa, end - d_tr, sb, acc)
                        if best is None or duration(found) < duration(best):
                            best = found
                    else:
                        old = duration(best) + (end - sb) / vb if best is not None else math.inf
                        if duration(found) < old:
                            best = found
                            anchors[idx + 1] = (end, vb)  # the plateau after starts later
        if best is None:
            best = trial  # nothing keeps below: the crossing is within rounding
        if best_from < sa and prev_cruise is not None:
            del pieces[prev_cruise[0] :]  # the brake starts inside the plateau just driven
        pieces.extend(best)
    tiers = [(True, True), (True, False), (False, True), (False, False)]
    if crosses(pieces, v0, 0.0, length, 1e-9):
        if local != tiers[-1]:
            nxt = tiers[tiers.index(local) + 1]
            return _optimal_phase(phase, vmax, v0, v1, a_start, a_mid, d_mid, d_end, jerk, local=nxt)
        # The last resort, always within the limits: one move under the phase's lowest limit.
        top = min(c[2] for c in cells)
        v1 = min(v1, top)
        return _ruckig_pieces(min(v0, top), v1, length, top, min(a_start, acc_all), min(d_end, acc_all), jerk), v1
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


def _positions(pieces: Sequence[tuple[float, float]], v0: float, times: Sequence[float]) -> list[float]:
    """Distance covered (m) by the pieces (from speed v0, a = 0) at each of ``times`` (s)."""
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


def _cap_over(phase: _Phase, sa: float, sb: float) -> float:
    """The lowest speed limit of the phase's cells on [sa, sb] (m/s)."""
    caps = [c[2] for c in phase.cells if c[0] <= sb + 1e-9 and c[1] >= sa - 1e-9]
    return min(caps) if caps else phase.top


def _consistent(plan: ControlPlan, levels: list[float]) -> list[float]:
    """Lower levels until every interval keeps its kind: a rise never falls, a fall never rises.

    A rise whose end was clamped below its start lowers the start (and so on backwards); a
    fall whose end would be above its start is lowered to it; hold and jump keep one level.
    Levels only ever drop, so the fixed point is reached in at most n passes.
    """
    u = list(levels)
    for _ in range(len(u) + 1):
        changed = False
        for i, kind in enumerate(plan.intervals):
            if kind == "rise" and u[i] > u[i + 1]:
                u[i], changed = u[i + 1], True
            elif kind == "fall" and u[i + 1] > u[i]:
                u[i + 1], changed = u[i], True
            elif kind in ("hold", "jump") and u[i] != u[i + 1]:
                u[i] = u[i + 1] = min(u[i], u[i + 1])
                changed = True
        if not changed:
            break
    return u


def _local_levels(
    plan: ControlPlan,
    phase: _Phase,
    wanted: list[float],
    v0: float,
    v1: float,
    accel: tuple[float, float, float],
    jerk: float,
) -> tuple[_Shape, list[float]] | None:
    """Levels clamped by the limit where each one is driven (None if they do not settle).

    Each interval's top speed (its level for hold and jump, its end for a rise, its start for a
    fall) must be within the lowest limit over the stretch the interval covers, the start
    ramp's level within the limit over the ramp, the last level within the limit over the end
    ramp.  Where the intervals lie depends on the levels (tau is solved for the path length),
    so clamp, reshape and repeat; levels only drop, so this settles, and the result is checked.
    """
    highest = max(c[2] for c in phase.cells)
    levels = _consistent(plan, [min(w, highest) for w in wanted])
    for _ in range(_LEVEL_ROUNDS):
        shape = _shape(plan, phase.length, levels, 1.0, v0, v1, accel, jerk)
        if shape is None:
            return None
        t0 = shape.intervals[0][0] if shape.intervals else 0.0
        times = [t0, *(b for _a, b, _k in shape.intervals)]
        at = _positions(shape.pieces, v0, times)
        caps = [math.inf] * len(levels)
        caps[0] = _cap_over(phase, 0.0, at[0])
        for i, kind in enumerate(plan.intervals):
            cap = _cap_over(phase, at[i], at[i + 1])
            # The interval's fastest point: the end of a rise, the start of a fall, else both.
            if kind != "fall":
                caps[i + 1] = min(caps[i + 1], cap)
            if kind != "rise":
                caps[i] = min(caps[i], cap)
        caps[-1] = min(caps[-1], _cap_over(phase, at[-1], phase.length))
        new = _consistent(plan, [min(u, c) for u, c in zip(levels, caps, strict=True)])
        if all(abs(x - y) <= 1e-12 for x, y in zip(new, levels, strict=True)):
            return shape, levels
        levels = new
    return None


def _shaped_phase(
    plan: ControlPlan,
    phase: _Phase,
    base: float,
    v0: float,
    v1: float,
    accel: tuple[float, float, float],
    jerk: float,
) -> tuple[_Shape | None, float, bool]:
    """Shape the phase by its plan; returns (shape, scale, whether levels were clamped).

    Levels are clamped by the limit where they are driven (:func:`_local_levels`).  If that
    does not settle, or the string does not fit the path at its speeds, every level is clamped
    to the phase's lowest limit and the string is scaled down as a whole.
    """
    steps = (0, *plan.levels)
    wanted = [base * SPEED_STEP**level for level in steps]
    local = _local_levels(plan, phase, wanted, v0, v1, accel, jerk)
    if local is not None:
        settled, settled_levels = local
        clamped = any(u < w * (1.0 - 1e-9) and lv > 0 for u, w, lv in zip(settled_levels, wanted, steps, strict=True))
        return settled, 1.0, clamped
    top = phase.top
    levels = [min(w, top) for w in wanted]
    clamped = any(w > top * (1.0 + 1e-9) and lv > 0 for w, lv in zip(wanted, steps, strict=True))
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
    plan = segment.control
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
        # Level 0 is the move's standard speed; each level is clamped where it is driven.
        base = segment.speed.max_speed
        if sub.shapeless:
            # Requested bounds only: each stretch adds the physical bound of where it drives.
            a_req, d_req = segment.speed.acceleration, segment.speed.deceleration
            a_start = math.inf if sub.start == "hard" else a_req
            d_end = math.inf if sub.end == "hard" else d_req
            phase_pieces, _ = _optimal_phase(phase, segment.speed.max_speed, v0, v1, a_start, a_req, d_req, d_end, jerk)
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
                f"{where} asks for more speed than {segment.robot} can drive where its faster "
                "levels fall on this path; they are clamped to the speed limit there "
                f"({min(p.top for p in phases):.2f} m/s at the path's slowest point)",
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
    cruise = after.speed.max_speed if after.control.shapeless else math.inf
    cap = min(cap, cruise, nxt.top)
    # The next move must still be able to stop within its first phase at its own deceleration.
    decel = min(after.speed.deceleration, nxt.accel)
    stop = float(_reachable_speed(0.0, np.array([0.5 * nxt.length]), decel, rtype.max_jerk)[0])
    return min(cap, stop)


#: A hand-over this much below its requested speed because of a curvature jump gets a warning.
SLOW_JOINT = 0.9


def _slow_joint(
    before: Segment, path_before: Path, after: Segment, path_after: Path, rtype: RobotType, v_out: float
) -> Diagnostic | None:
    """A ``limit`` warning when a curvature jump at an ``=`` joint slows the hand-over noticeably.

    The requested speed is the level the first move's string ends on (its standard speed for a
    string that only holds); the warning is given only when the joint's cap is what binds.
    """
    k0, _ = _end_state(path_before)
    k1, _ = _start_state(path_after)
    cap = joint_speed_limit(rtype, k0, k1)
    if not math.isfinite(cap) or v_out <= 0.0 or v_out < cap * (1.0 - 1e-9):
        return None
    plan = before.control
    requested = before.speed.max_speed * SPEED_STEP ** (plan.levels[-1] if plan.levels else 0)
    requested = min(requested, wheel_speed_limit(rtype, k0), wheel_speed_limit(rtype, k1))
    if v_out >= SLOW_JOINT * requested:
        return None
    step = rtype.max_acceleration * CONTROL_PERIOD
    return warning(
        "limit",
        f"the '=' hand-over from {before.kind} to {after.kind} runs at {v_out:.3f} m/s, "
        f"{100.0 * (1.0 - v_out / requested):.0f} % below the requested {requested:.2f} m/s: the "
        f"curvature jumps from {k0:.2f} to {k1:.2f} 1/m at the joint, and a wheel's speed may step "
        f"by only {step:.3f} m/s there (what the motor follows in {1000 * CONTROL_PERIOD:.0f} ms); "
        "to keep the speed, reach the circle through a moveTo (it gets a continuous-curvature "
        "path) or join moves of closer curvature",
        before.src,
        (before.robot,),
    )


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
        plan = seg.control
        v_out = 0.0
        if plan.end == "handover" and i + 1 < len(segments) and not stops_after[i]:
            nxt, nxt_path = segments[i + 1], paths[i + 1]
            if (
                nxt_path is not None
                and not nxt.is_wait
                and nxt_path.length > 0.0
                and nxt.control.start == "carry"
            ):
                v_out = _handover_speed(seg, path, nxt, nxt_path, rtype)
                slow = _slow_joint(seg, path, nxt, nxt_path, rtype, v_out)
                if slow is not None:
                    diagnostics.append(slow)
        result = profile_segment(seg, path, rtype, v_in=carry, v_out=v_out)
        profiles.append(result.profile)
        diagnostics.extend(result.diagnostics)
        carry = result.profile.end_speed if v_out > 0.0 else 0.0
    return profiles, diagnostics
