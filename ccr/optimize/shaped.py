"""Control-string shapes: a phase driven by its string's levels and intervals.

See :mod:`ccr.ir.control` for what a string asks for and ``docs/control-strings.md`` for the
interpretation with plots.  The string's n intervals partition the phase's whole time: the
start ramp lies at the beginning of the first interval, the end ramp at the end of the last,
and each character's change of speed fills what the ramps leave of its interval (a
:class:`_Window`).  The string's highest level drives at ``maxSpeed``.  The shape is built from
the same symmetric jerk-limited speed transitions that Ruckig produces, with the interval
length solved so that the move covers its path exactly (:func:`_solve_tau`) and each level
clamped by the limit where it is driven (:func:`_local_levels`).

Where curvature jumps while the robot moves, the speed is held for a control period on both
sides (:class:`Holds`; the reason is in :mod:`ccr.optimize.optimal`, "Holds"): a ramp pauses at
the speed it passes the jump with (:func:`_held_ramp`, which lengthens it), and a window pauses
without changing its length or its distance (:func:`_held_window`), so the intervals stay equal
and every level stays where the string puts it.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

from ccr.defaults import CONTROL_PERIOD
from ccr.ir import ControlPlan
from ccr.ir.motion import with_accelerations
from ccr.optimize.jerk import TINY, JerkPiece, Track, duration_of, min_transition_time, positions, transition
from ccr.optimize.limits import Phase

#: Rounds of clamping a shaped move's levels to the limit where they are driven.
_LEVEL_ROUNDS = 30


@dataclass(frozen=True, slots=True)
class Holds:
    """Where a shaped phase holds its speed for a control period (see ``docs/control-strings.md``,
    "Curvature jumps"): on both sides of every curvature jump inside it (local s, sorted), and at
    its start and end for ``t_in`` and ``t_out`` s where an ``=`` hand-over crosses a jump."""

    jumps: tuple[float, ...]
    t_in: float = 0.0
    t_out: float = 0.0

    @classmethod
    def of(cls, phase: Phase, hold: tuple[float, float]) -> Holds | None:
        """The holds of a phase (None where it has none: the shape is built as without holds)."""
        jumps = tuple(sorted(c.begin for c in phase.cells if c.begin == c.end and 0.0 < c.begin < phase.length))
        if not jumps and hold == (0.0, 0.0):
            return None
        return cls(jumps, *hold)


Interval = tuple[float, float, str]


@dataclass(frozen=True, slots=True)
class _Window:
    """Where the speed follows the string within one interval: the interval less the part a
    ramp covers.  ``first`` and ``last`` index the levels it goes between; a ramp that covers
    whole intervals hands their change of level to the first (last) window it leaves, so
    ``last - first`` may exceed 1 there.  A jump dips where its window starts and ends at one
    speed."""

    begin: float
    end: float
    first: int
    last: int
    jump: bool

    @property
    def length(self) -> float:
        return self.end - self.begin


@dataclass(frozen=True, slots=True)
class Shape:
    """A phase shaped by its string: the pieces, the string's intervals ``(t_begin, t_end,
    kind)`` (they partition the phase's time), the two ramps ``(t_begin, t_end)`` and the speed
    the phase ends with."""

    pieces: list[JerkPiece]
    intervals: list[Interval]
    windows: list[_Window]
    ramps: tuple[tuple[float, float], tuple[float, float]]
    end_speed: float


@dataclass(frozen=True, slots=True)
class _Ramps:
    """The start and end ramps of a shape at fixed levels: their pieces, durations, distances."""

    start: list[JerkPiece]
    end: list[JerkPiece]
    t_start: float
    t_end: float
    distance: float
    end_speed: float
    #: The jumps (local s) the ramps do not hold: the windows hold them.
    free: tuple[float, ...] = ()


def _ramps(
    plan: ControlPlan,
    u: Sequence[float],
    v0: float,
    v1: float,
    accel: tuple[float, float, float],
    jerk: float,
    holds: Holds | None = None,
    length: float = 0.0,
) -> _Ramps:
    """The start ramp from v0 to the first level and the end ramp from the last level to the end
    speed (a standstill, or the hand-over speed), at the normal or (with ``!``) physical bound.

    With ``holds`` each ramp also holds its speed for a control period around the curvature
    jumps it owns and, at an ``=`` hand-over across a jump, the hand-over speed at its outer end
    (:func:`_held_ramp`); ``length`` is the phase's length (for the end ramp's distances).
    """
    a_norm, d_norm, a_phys = accel
    a_start = a_phys if plan.start == "hard" else (a_norm if u[0] >= v0 else d_norm)
    end_speed = min(v1, u[-1]) if plan.end == "handover" else 0.0
    d_end = a_phys if plan.end == "hard" else d_norm
    if holds is not None:
        top = max(u)
        n = len(holds.jumps)
        start, d_start, n_start = _held_ramp(v0, u[0], a_start, jerk, holds.jumps, holds.t_in, top)
        back = [length - s for s in reversed(holds.jumps)]
        rev, d_stop, n_end = _held_ramp(end_speed, u[-1], d_end, jerk, back, holds.t_out, top)
        end = rev[::-1]  # the same jerks in reverse order drive the ramp backwards in time
        free = holds.jumps[n_start : max(n_start, n - n_end)]
        return _Ramps(start, end, duration_of(start), duration_of(end), d_start + d_stop, end_speed, free)
    start = transition(v0, u[0], a_start, jerk)
    end = transition(u[-1], end_speed, d_end, jerk)
    t_start, t_end = duration_of(start), duration_of(end)
    distance = t_start * (v0 + u[0]) / 2.0 + t_end * (u[-1] + end_speed) / 2.0
    return _Ramps(start, end, t_start, t_end, distance, end_speed)


def _held_ramp(
    va: float, vb: float, acc: float, jerk: float, marks: Sequence[float], lead: float, top: float
) -> tuple[list[JerkPiece], float, int]:
    """A ramp from va to vb that holds one speed for a control period on both sides of every
    mark (a jump, as a distance from the ramp's outer end, sorted) it owns, and for ``lead`` s at va
    where it starts (an ``=`` hand-over across a jump); returns its pieces, distance and how
    many marks it owns (always the first ones).

    A ramp owns the marks within one period's travel at the string's top speed ``top`` of its
    inner end, so every jump it does not own is at least a period into the windows.  The held
    speed vh is where the ramp's first transition ends just one period's travel before the
    first mark (bisection between va and vb; vb if that is not enough): the ramp becomes
    va -> vh, held, vh -> vb, each change the shortest at ``acc``, and only gets longer.
    """
    base = transition(va, vb, acc, jerk)
    dist = duration_of(base) * (va + vb) / 2.0
    period = CONTROL_PERIOD
    lead_on = lead > 0.0 and va > 0.0
    pieces = base
    owned: int | None = None
    # Owning a mark lengthens the ramp, which may bring the next one within reach: repeat.
    for _ in range(len(marks) + 2):
        now = sum(1 for m in marks if m < dist + period * top)
        if now == owned:
            break
        owned = now
        if not owned and not lead_on:
            return base, dist, 0
        first = 0.0 if lead_on else marks[0]
        last = marks[owned - 1] if owned else 0.0

        def short(vh: float) -> float:
            return min_transition_time(vh - va, acc, jerk) * (va + vh) / 2.0

        vh = vb
        if short(vb) > first - period * vb:
            # vh = va + x (vb - va); below the root the first change ends before the hold must
            # begin (short(vh) < first - T vh), which is the side taken.
            lo, hi = 0.0, 1.0
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                v = va + mid * (vb - va)
                lo, hi = (mid, hi) if short(v) < max(0.0, first - period * v) else (lo, mid)
            vh = va + lo * (vb - va)
        held_from = short(vh)
        held_to = max(last + period * vh, lead * va if lead_on else 0.0, held_from)
        track = Track()
        track.extend(transition(va, vh, acc, jerk))
        if vh > 0.0:
            track.add((held_to - held_from) / vh, 0.0)
        track.extend(transition(vh, vb, acc, jerk))
        pieces = track.pieces
        dist = held_to + min_transition_time(vb - vh, acc, jerk) * (vh + vb) / 2.0
    return pieces, dist, owned or 0


def _covered(n: int, tau: float, ramps: _Ramps) -> tuple[int, int]:
    """The first and last interval (1-based) with time outside the ramps at interval length tau."""
    m = math.floor(ramps.t_start / tau) + 1 if tau > 0.0 else n
    k = n - math.floor(ramps.t_end / tau) if tau > 0.0 else 1
    return min(m, n), max(k, 1)


def _windows(
    plan: ControlPlan, u: Sequence[float], tau: float, ramps: _Ramps, covered: tuple[int, int]
) -> list[_Window]:
    """The windows of intervals ``covered[0]..covered[1]`` at interval length tau."""
    n = len(plan.intervals)
    m, k = covered
    out: list[_Window] = []
    for i in range(m, k + 1):
        begin = ramps.t_start if i == m else (i - 1) * tau
        end = n * tau - ramps.t_end if i == k else i * tau
        first = 0 if i == m else i - 1
        last = n if i == k else i
        jump = plan.intervals[i - 1] == "jump" and u[first] == u[last]
        out.append(_Window(begin, end, first, last, jump))
    return out


def _span(i: int, covered: tuple[int, int], n: int, ramps: _Ramps) -> tuple[float, float]:
    """Window i's length as ``alpha * tau + beta``."""
    m, k = covered
    if m == k:
        return float(n), -ramps.t_start - ramps.t_end
    if i == m:
        return float(m), -ramps.t_start
    if i == k:
        return float(n - k + 1), -ramps.t_end
    return 1.0, 0.0


def _dip(speed: float, a_phys: float, jerk: float) -> float:
    """Duration (s) of a jump's dip: the hardest stop from ``speed`` and the hardest start back."""
    return 2.0 * min_transition_time(speed, a_phys, jerk)


def _feasible(windows: Sequence[_Window], u: Sequence[float], a_phys: float, jerk: float) -> bool:
    """Whether every window is long enough for its change of speed (or its dip)."""
    for w in windows:
        need = _dip(u[w.first], a_phys, jerk) if w.jump else min_transition_time(u[w.last] - u[w.first], a_phys, jerk)
        if w.length < need - 1e-12 or w.length < 0.0:
            return False
    return True


def _regimes(n: int, ramps: _Ramps) -> list[tuple[float, float]]:
    """Ranges (lo, hi) of the interval length in which the same intervals are covered, longest
    first: the breakpoints are where a ramp ends exactly on an interval boundary."""
    lowest = (ramps.t_start + ramps.t_end) / n
    points = {t / j for t in (ramps.t_start, ramps.t_end) if t > 0.0 for j in range(1, n + 1)}
    cuts = sorted((p for p in points if p > lowest), reverse=True)
    bounds = [math.inf, *cuts, lowest]
    return [(lo, hi) for hi, lo in itertools.pairwise(bounds)]


def _solve_tau(
    plan: ControlPlan, u: Sequence[float], length: float, ramps: _Ramps, a_phys: float, jerk: float
) -> tuple[float, list[_Window]] | None:
    """The interval length at which the shape covers ``length`` exactly, and its windows.

    Within one regime the distance is linear in tau; the longest tau that fits is taken (the
    one that leaves the most of the string outside the ramps).
    """
    n = len(plan.intervals)
    for lo, hi in _regimes(n, ramps):
        probe = 2.0 * lo + 1.0 if math.isinf(hi) else 0.5 * (lo + hi)
        covered = _covered(n, probe, ramps)
        if covered[0] > covered[1]:
            continue
        fixed, per_tau = ramps.distance, 0.0
        for i, w in zip(range(covered[0], covered[1] + 1), _windows(plan, u, probe, ramps, covered), strict=True):
            alpha, beta = _span(i, covered, n, ramps)
            mean = (u[w.first] + u[w.last]) / 2.0
            per_tau += alpha * mean
            fixed += beta * mean
            if w.jump:
                # The dip covers half the distance of holding for its time.
                fixed -= _dip(u[w.first], a_phys, jerk) * u[w.first] / 2.0
        if per_tau <= 0.0:
            continue
        tau = (length - fixed) / per_tau
        if not (lo * (1.0 - 1e-12) <= tau <= hi * (1.0 + 1e-12)) or tau <= 0.0:
            continue
        tau = min(max(tau, lo), hi)
        windows = _windows(plan, u, tau, ramps, covered)
        if _feasible(windows, u, a_phys, jerk):
            return tau, windows
    return None


def _shape(
    plan: ControlPlan,
    length: float,
    levels: Sequence[float],
    scale: float,
    v0: float,
    v1: float,
    accel: tuple[float, float, float],
    jerk: float,
    holds: Holds | None = None,
) -> Shape | None:
    """The shaped pieces at speed ``scale`` (None if the string does not fit the path).

    ``levels`` are the speeds before the first interval and after each one; ``accel`` is
    (normal acceleration, normal deceleration, physical bound).  The n intervals partition the
    whole phase: the start ramp lies at the beginning of the first, the end ramp at the end of
    the last, and the string's changes of speed fill the rest of their intervals.
    """
    a_phys = accel[2]
    u = [scale * x for x in levels]
    ramps = _ramps(plan, u, v0, v1, accel, jerk, holds, length)
    solved = _solve_tau(plan, u, length, ramps, a_phys, jerk)
    if solved is None:
        return None
    tau, windows = solved
    pieces = _pieces(ramps, windows, u, a_phys, jerk, {})
    if ramps.free:
        held = _held_windows(ramps, windows, u, v0, a_phys, jerk, pieces)
        if held is None:
            return None  # the string does not fit with its holds at these levels
        pieces = held
    if holds is not None and holds.jumps and not _held(pieces, _times_at(pieces, v0, holds.jumps)):
        return None  # a ramp's hold missed its jump (a ramp down from a carried speed): as above
    n = len(plan.intervals)
    intervals: list[Interval] = [((i - 1) * tau, i * tau, str(kind)) for i, kind in enumerate(plan.intervals, start=1)]
    t_total = n * tau
    return Shape(pieces, intervals, windows, ((0.0, ramps.t_start), (t_total - ramps.t_end, t_total)), ramps.end_speed)


#: A window's stretches (start, end; s from the window's start) where the speed must be held.
Cuts = dict[int, list[tuple[float, float]]]
#: Rounds of placing the windows' holds where the jumps fall (the jumps move with the holds).
_HOLD_ROUNDS = 40
#: What a held stretch may still accelerate (m/s^2): rounding only.
_HOLD_ACCEL = 1e-6


def _pieces(
    ramps: _Ramps, windows: Sequence[_Window], u: Sequence[float], a_phys: float, jerk: float, cuts: Cuts
) -> list[JerkPiece]:
    """The shape's pieces: the ramps and every window, those in ``cuts`` with their holds."""
    track = Track()
    track.extend(ramps.start)
    for i, w in enumerate(windows):
        ua, ub = u[w.first], u[w.last]
        if i in cuts:
            track.extend(_held_window(w, ua, ub, a_phys, jerk, cuts[i]))
        elif w.jump:
            side = (w.length - _dip(ua, a_phys, jerk)) / 2.0
            track.add(side, 0.0)
            track.extend(transition(ua, 0.0, a_phys, jerk))
            track.extend(transition(0.0, ua, a_phys, jerk))
            track.add(side, 0.0)
        elif abs(ub - ua) > 0.0:
            track.extend(transition(ua, ub, a_phys, jerk, w.length))
        else:
            track.add(w.length, 0.0)
    track.extend(ramps.end)
    return track.pieces


class _UnheldError(Exception):
    """A window cannot hold its speed where a jump needs it (too short for the change around it)."""


def _held_window(
    w: _Window, ua: float, ub: float, a_phys: float, jerk: float, cuts: Sequence[tuple[float, float]]
) -> list[JerkPiece]:
    """One window's pieces with the speed held on ``cuts`` (times from the window's start).

    Each keeps the window's length and distance, so nothing outside it moves: a change of speed
    held in its middle pauses at the speed that keeps the distance (a weighted mean of its ends);
    one held at an end holds both ends for as long and changes in between; a dip moves within
    its window off the holds (its sides hold one speed, so where it lies changes no distance).
    """
    length = w.length
    c0 = max(0.0, min(c[0] for c in cuts))
    c1 = min(length, max(c[1] for c in cuts))
    if w.jump:
        dip = _dip(ua, a_phys, jerk)
        room = length - dip
        centre = room / 2.0

        def clear(x: float) -> bool:
            return all(x + dip <= b + 1e-12 or x >= e - 1e-12 for b, e in cuts)

        candidates = (centre, *(b - dip for b, _ in cuts), *(e for _, e in cuts))
        spots = [x for x in candidates if 0.0 <= x <= room and clear(x)]
        if not spots:
            raise _UnheldError
        x = min(spots, key=lambda s: (abs(s - centre), s))
        return [(x, 0.0), *transition(ua, 0.0, a_phys, jerk), *transition(0.0, ua, a_phys, jerk), (room - x, 0.0)]
    if abs(ub - ua) <= 0.0:
        return [(length, 0.0)]
    need = min_transition_time(ub - ua, a_phys, jerk)
    at_start = [e for b, e in cuts if b <= TINY]
    at_end = [b for b, e in cuts if e >= length - TINY]
    if at_start or at_end:
        if len(at_start) + len(at_end) < len(cuts):
            raise _UnheldError  # a hold at an end and one inside: not both in one change
        side = max(max(at_start, default=0.0), length - min(at_end, default=length))
        if length - 2.0 * side < need - 1e-12:
            raise _UnheldError
        return [(side, 0.0), *transition(ua, ub, a_phys, jerk, length - 2.0 * side), (side, 0.0)]
    pause, t1, t2 = c1 - c0, c0, length - c1
    vh = ((pause + t2) * ua + (pause + t1) * ub) / (length + pause)
    short = min_transition_time(vh - ua, a_phys, jerk), min_transition_time(ub - vh, a_phys, jerk)
    if t1 < short[0] - 1e-12 or t2 < short[1] - 1e-12:
        raise _UnheldError
    return [*transition(ua, vh, a_phys, jerk, t1), (pause, 0.0), *transition(vh, ub, a_phys, jerk, t2)]


def _times_at(pieces: Sequence[JerkPiece], v0: float, marks: Sequence[float]) -> list[float]:
    """The times (s) the pieces (from v0) pass each of the sorted distances ``marks`` (bisection
    in the piece that reaches it)."""
    out: list[float] = []
    t, s, v, a = 0.0, 0.0, v0, 0.0
    it = iter(marks)
    want = next(it, None)
    for d, j in pieces:
        s_end = s + v * d + a * d * d / 2.0 + j * d**3 / 6.0
        while want is not None and want <= s_end:
            lo, hi = 0.0, d
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if s + v * mid + a * mid * mid / 2.0 + j * mid**3 / 6.0 < want else (lo, mid)
            out.append(t + 0.5 * (lo + hi))
            want = next(it, None)
        t, s, v, a = t + d, s_end, v + a * d + j * d * d / 2.0, a + j * d
    while want is not None:
        out.append(t)
        want = next(it, None)
    return out


def _cuts(windows: Sequence[_Window], times: Sequence[float]) -> Cuts:
    """Where each window must hold: one control period on both sides of every jump's time (a
    hair wider, so the converged placement covers the exact times)."""
    cuts: Cuts = {}
    margin = 1e-9
    for t in times:
        b, e = t - CONTROL_PERIOD - margin, t + CONTROL_PERIOD + margin
        for i, w in enumerate(windows):
            if b < w.end and e > w.begin:
                cuts.setdefault(i, []).append((b - w.begin, e - w.begin))
    return cuts


def _settled(cuts: Cuts, placed: Cuts) -> bool:
    """Whether the holds found at the jumps' times are where they were placed (to 1e-12 s)."""
    if cuts.keys() != placed.keys() or any(len(cuts[i]) != len(placed[i]) for i in cuts):
        return False
    return all(
        abs(c[0] - d[0]) <= 1e-12 and abs(c[1] - d[1]) <= 1e-12
        for i in cuts
        for c, d in zip(cuts[i], placed[i], strict=True)
    )


def _held(pieces: Sequence[JerkPiece], times: Sequence[float]) -> bool:
    """Whether the pieces drive a control period on both sides of each of ``times`` at zero
    acceleration (exactly: every piece overlapping there has no jerk and starts at rest)."""
    t = 0.0
    for d, a, j in with_accelerations(pieces):
        for tj in times:
            if t < tj + CONTROL_PERIOD and t + d > tj - CONTROL_PERIOD and (j != 0.0 or abs(a) > _HOLD_ACCEL):
                return False
        t += d
    return True


def _held_windows(
    ramps: _Ramps, windows: Sequence[_Window], u: Sequence[float], v0: float, a_phys: float, jerk: float,
    unheld: list[JerkPiece],
) -> list[JerkPiece] | None:
    """The shape with the windows holding their speed around the jumps the ramps do not hold.

    Where the jumps fall in time depends on the holds (a held change of speed passes the jump at
    a different time), so the holds are placed, the times found again and the holds placed again
    until they settle.  None if they do not, or a window is too short to hold (a dip that fills
    its window, a change of speed that needs all of it): the string does not fit with its holds
    at these levels, and :func:`shaped_phase` lowers them as for a string too long for its path.
    """
    pieces = unheld
    placed: Cuts = {}
    for _ in range(_HOLD_ROUNDS):
        times = _times_at(pieces, v0, ramps.free)
        cuts = _cuts(windows, times)
        if placed and _settled(cuts, placed):
            break
        placed = cuts
        try:
            pieces = _pieces(ramps, windows, u, a_phys, jerk, placed)
        except _UnheldError:
            return None
    return pieces if _held(pieces, _times_at(pieces, v0, ramps.free)) else None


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


def _caps(
    shape: Shape, windows_of: Sequence[tuple[float, float, int, int]], phase: Phase, v0: float, n: int
) -> list[float]:
    """The highest each level may be: the lowest limit where it is driven.

    A window's fastest point is its higher end (both ends when it holds or jumps); the first
    level is driven at the end of the start ramp, the last at the start of the end ramp.
    """
    (_, ramp_end), (stop_begin, _) = shape.ramps
    times = sorted({ramp_end, stop_begin, *(t for w in windows_of for t in w[:2])})
    at = dict(zip(times, positions(shape.pieces, v0, times), strict=True))
    caps = [math.inf] * (n + 1)
    caps[0] = phase.cap_over(0.0, at[ramp_end])
    caps[n] = phase.cap_over(at[stop_begin], phase.length)
    for begin, end, first, last in windows_of:
        cap = phase.cap_over(at[begin], at[end])
        caps[first] = min(caps[first], cap)
        caps[last] = min(caps[last], cap)
    return caps


def _local_levels(
    plan: ControlPlan,
    phase: Phase,
    wanted: list[float],
    v0: float,
    v1: float,
    accel: tuple[float, float, float],
    jerk: float,
    holds: Holds | None = None,
) -> tuple[Shape, list[float]] | None:
    """Levels clamped by the limit where each one is driven (None if they do not settle).

    Each window's top speed must be within the lowest limit over the stretch the window covers,
    the first level within the limit over the start ramp, the last level within the limit over
    the end ramp.  Where the intervals lie depends on the levels (tau is solved for the path
    length), so clamp, reshape and repeat; levels only drop, so this settles.
    """
    levels = _consistent(plan, [min(w, phase.highest) for w in wanted])
    for _ in range(_LEVEL_ROUNDS):
        shape = _shape(plan, phase.length, levels, 1.0, v0, v1, accel, jerk, holds)
        if shape is None:
            return None
        caps = _caps(shape, _driven(shape, levels), phase, v0, len(plan.intervals))
        new = _consistent(plan, [min(u, c) for u, c in zip(levels, caps, strict=True)])
        if all(abs(x - y) <= 1e-12 for x, y in zip(new, levels, strict=True)):
            return shape, levels
        levels = new
    return None


def _driven(shape: Shape, levels: Sequence[float]) -> list[tuple[float, float, int, int]]:
    """(t_begin, t_end, first, last) of each window: the level indices a cap applies to there,
    the higher end only for a change of speed, both for a hold or a dip."""
    out: list[tuple[float, float, int, int]] = []
    for w in shape.windows:
        ua, ub = levels[w.first], levels[w.last]
        first = w.first if ua >= ub else w.last
        last = w.last if ub >= ua else w.first
        out.append((w.begin, w.end, first, last))
    return out


def shaped_phase(
    plan: ControlPlan,
    phase: Phase,
    max_speed: float,
    v0: float,
    v1: float,
    accel: tuple[float, float, float],
    jerk: float,
    holds: Holds | None = None,
) -> tuple[Shape | None, float, bool]:
    """Shape the phase by its plan; returns (shape, scale, whether levels were clamped).

    The string's highest level drives at ``max_speed`` (:meth:`ControlPlan.speeds`).  Levels
    are clamped by the limit where they are driven (:func:`_local_levels`); a clamp counts when
    it changes the string's shape (its levels were not all one speed).  If that does not
    settle, or the string does not fit the path at its speeds, every level is clamped to the
    phase's lowest limit and the string is scaled down as a whole.
    """
    wanted = list(plan.speeds(max_speed))
    shaped = len(set(wanted)) > 1
    local = _local_levels(plan, phase, wanted, v0, v1, accel, jerk, holds)
    if local is not None:
        settled, settled_levels = local
        clamped = shaped and any(u < w * (1.0 - 1e-9) for u, w in zip(settled_levels, wanted, strict=True))
        return settled, 1.0, clamped
    top = phase.top
    levels = [min(w, top) for w in wanted]
    clamped = shaped and any(w > top * (1.0 + 1e-9) for w in wanted)
    shape = _shape(plan, phase.length, levels, 1.0, v0, v1, accel, jerk, holds)
    if shape is not None:
        return shape, 1.0, clamped
    lo, hi = 0.0, 1.0
    best: Shape | None = None
    for _ in range(48):
        mid = 0.5 * (lo + hi)
        trial = _shape(plan, phase.length, levels, mid, v0, v1, accel, jerk, holds)
        if trial is None:
            hi = mid
        else:
            lo, best = mid, trial
    return best, lo, clamped
