"""Control-string shapes: a phase driven by its string's levels and intervals.

See :mod:`ccr.ir.control` for what a string asks for and ``docs/control-strings.md`` for the
interpretation with plots.  The shape is built from the same symmetric jerk-limited speed
transitions that Ruckig produces, with the interval length solved so that the move covers its
path exactly and each level clamped by the limit where it is driven.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from ccr.ir import SPEED_STEP, ControlPlan
from ccr.optimize.jerk import JerkPiece, Track, min_transition_time, positions, transition
from ccr.optimize.limits import Phase

#: Rounds of clamping a shaped move's levels to the limit where they are driven.
_LEVEL_ROUNDS = 30


@dataclass(frozen=True, slots=True)
class _Shape:
    pieces: list[JerkPiece]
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
    start = transition(v0, u[0], a_start, jerk)
    end = transition(u[-1], end_speed, d_end, jerk)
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
            tau_min = max(tau_min, min_transition_time(ub - ua, a_phys, jerk))
        elif kind == "jump":
            t_dip = 2.0 * min_transition_time(ua, a_phys, jerk)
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
    track = Track()
    track.extend(start)
    intervals: list[tuple[float, float, str]] = []
    t = t_start
    for i, kind in enumerate(plan.intervals):
        ua, ub = u[i], u[i + 1]
        if kind in ("rise", "fall"):
            track.extend(transition(ua, ub, a_phys, jerk, tau))
        elif kind == "jump":
            t_dip = 2.0 * min_transition_time(ua, a_phys, jerk)
            side = (tau - t_dip) / 2.0
            track.add(side, 0.0)
            track.extend(transition(ua, 0.0, a_phys, jerk))
            track.extend(transition(0.0, ua, a_phys, jerk))
            track.add(side, 0.0)
        else:
            track.add(tau, 0.0)
        intervals.append((t, t + tau, kind))
        t += tau
    track.extend(end)
    return _Shape(track.pieces, intervals, end_speed)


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
    phase: Phase,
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
    highest = phase.highest
    levels = _consistent(plan, [min(w, highest) for w in wanted])
    for _ in range(_LEVEL_ROUNDS):
        shape = _shape(plan, phase.length, levels, 1.0, v0, v1, accel, jerk)
        if shape is None:
            return None
        t0 = shape.intervals[0][0] if shape.intervals else 0.0
        times = [t0, *(b for _a, b, _k in shape.intervals)]
        at = positions(shape.pieces, v0, times)
        caps = [math.inf] * len(levels)
        caps[0] = phase.cap_over(0.0, at[0])
        for i, kind in enumerate(plan.intervals):
            cap = phase.cap_over(at[i], at[i + 1])
            # The interval's fastest point: the end of a rise, the start of a fall, else both.
            if kind != "fall":
                caps[i + 1] = min(caps[i + 1], cap)
            if kind != "rise":
                caps[i] = min(caps[i], cap)
        caps[-1] = min(caps[-1], phase.cap_over(at[-1], phase.length))
        new = _consistent(plan, [min(u, c) for u, c in zip(levels, caps, strict=True)])
        if all(abs(x - y) <= 1e-12 for x, y in zip(new, levels, strict=True)):
            return shape, levels
        levels = new
    return None


def shaped_phase(
    plan: ControlPlan,
    phase: Phase,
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
