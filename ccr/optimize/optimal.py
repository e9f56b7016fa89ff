"""Time-optimal gear phases: follow the velocity limit curve under the jerk limit.

The steps of :func:`optimal_phase`:

1. **envelope**: the lower envelope of jerk-limited acceleration and braking curves from both
   ends and from every cell's limit (:meth:`_Planner.envelope`);
2. **anchors**: where the envelope touches the limit are plateaus; their ends, with the phase's
   ends, are the anchors ``(s, speed)`` the profile passes through (:func:`plateau_anchors`);
3. **settle**: a backward pass lowers anchors that a brake could not quite leave in time (grid
   rounding) (:meth:`_Planner.settle`);
4. **drive**: plateaus are cruised; one Ruckig trajectory joins neighbouring anchors with the
   acceleration bound of the stretch it drives (:meth:`_Planner.join`).  A join that would cross
   the curve becomes the quicker of a join under the highest constant cap that keeps below it
   (:meth:`_Planner.capped_join`) and a single brake started earlier
   (:meth:`_Planner.earlier_brake`) or climb ended later (:meth:`_Planner.later_climb`) that
   passes under it, so a falling limit is followed closely;
5. **check**: the result is checked against the limit as a whole; if it crosses, the phase is
   planned again with more conservative bounds (:data:`TIERS`), and the last resort is one move
   under the phase's lowest limit.

On lines and arcs this is a single Ruckig call, which is time-optimal under the jerk limit.

**Holds at curvature jumps.**  Where curvature jumps while the robot moves, one wheel's speed
steps by ``v |dk| b/2``; the jump's cap (:func:`ccr.optimize.limits.joint_speed_limit`) lets
that step use one control period's whole acceleration, so the profile must not accelerate in the
same period.  Each jump inside a phase therefore gets a *hold*: a stretch of one control period's
travel on either side where the speed is constant (:func:`_holds`); an ``=`` hand-over across a
jump holds the hand-over speed for a period at the end of the phase before it and at the start
of the one after (``hold``).  A hold is a flat cell whose limit is lowered to the lowest speed the
envelope allows over it (:meth:`_Planner.held`), so the envelope touches it and its ends become
the anchors of a plateau that is cruised; the cell's own acceleration bound never binds, so the
running minimum of the envelope does not spread it to what follows (a hold is a stretch of
constant speed, not a window of reduced acceleration).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from ruckig import RuckigError

from ccr.defaults import CONTROL_PERIOD
from ccr.ir import FloatArray
from ccr.ir.motion import evaluate_pieces, with_accelerations
from ccr.optimize.jerk import (
    TINY,
    JerkPiece,
    duration_of,
    min_transition_time,
    reachable_speed,
    reachable_within,
    ruckig_pieces,
    transition,
    transition_distance,
)
from ccr.optimize.limits import Cell, LimitCurve, Phase, run_min

#: Relative room left below the speed a join could just reach, so Ruckig's own tolerances never
#: find the join a hair too short (it then cruises for a few micrometres instead).
_ROOM = 1e-6
#: Bisection steps for the highest constant cap of a join that would otherwise cross the limit.
_CAP_STEPS = 10

#: Rounds of lowering holds to the envelope (each round only lowers them; they settle in one or
#: two unless holds interact).
_HOLD_ROUNDS = 6
#: A hold the envelope allows less than this speed (m/s) cannot be cruised (it touches a
#: standstill at a phase end); it is dropped and the jump keeps only its cap.
_HOLD_MIN_SPEED = 1e-6

#: A hold is kept where the acceleration stays below this (m/s^2): rounding only.
_HOLD_ACCEL = 1e-6

#: An anchor of the profile: (local s m, speed m/s).
Anchor = tuple[float, float]
#: A hold: (begin s, end s, speed cap m/s), local to the phase.
Hold = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Bounds:
    """The requested acceleration bounds of a phase (m/s^2; ``math.inf`` = as hard as the robot
    can) and the jerk limit (m/s^3).  Every stretch is driven with the lower of these and the
    physical bound of the cells it crosses."""

    #: leaving the phase's start
    start: float
    #: speeding up anywhere else
    accel: float
    #: slowing down anywhere but into the end
    decel: float
    #: braking into the phase's end
    stop: float
    jerk: float


@dataclass(frozen=True, slots=True)
class Tier:
    """Which of accelerating (``up``) and braking (``down``) use the local acceleration bounds
    (else the phase's lowest bound, which always fits)."""

    up: bool
    down: bool


#: From the quickest to the one that always fits.
TIERS = (Tier(True, True), Tier(True, False), Tier(False, True), Tier(False, False))


@dataclass(frozen=True, slots=True)
class _Join:
    """One stretch between two anchors that is not a plateau, with the bounds it is driven by."""

    index: int
    sa: float
    va: float
    sb: float
    vb: float
    #: the lowest limit strictly between the anchors
    low: float
    #: the fastest the join may be (its ends' speeds allowed throughout)
    high: float
    #: the fastest the stretch is driven, at which the acceleration bounds are evaluated
    top: float
    amax: float
    dmax: float


def optimal_phase(
    phase: Phase, vmax: float, v0: float, v1: float, bounds: Bounds, hold: tuple[float, float] = (0.0, 0.0)
) -> tuple[list[JerkPiece], float]:
    """Time-optimal pieces over the phase from speed v0 to (at most) v1; returns the end speed.

    ``hold`` is how long (s) the start speed v0 and the end speed are held at the phase's start
    and end: a control period where an ``=`` hand-over crosses a curvature jump, else 0.
    """
    curve = LimitCurve(phase, vmax)
    length, acc_all, jerk = curve.length, curve.uniform_accel, bounds.jerk
    # The end speed cannot exceed what the phase lets the robot reach from v0.
    v1 = min(v1, reachable_within(v0, length, min(bounds.start, acc_all), jerk))
    holds = _holds(curve, v0, v1, hold)
    if curve.distinct_limits == 1 and not holds:
        lim = curve.cells[0].limit
        return ruckig_pieces(v0, v1, length, lim, min(bounds.start, acc_all), min(bounds.stop, acc_all), jerk), v1
    for tier in TIERS:
        planner = _Planner(curve, bounds, tier)
        if holds:
            planner.held(phase, vmax, v0, v1, holds)
        pieces, end = planner.plan(v0, v1)
        if not planner.curve.crosses(pieces, v0, 0.0, length) and planner.holds_kept(pieces, v0):
            return pieces, end
    # The last resort, always within the limits: one move under the phase's lowest limit.
    top = min(c.limit for c in curve.cells)
    v1 = min(v1, top)
    return ruckig_pieces(min(v0, top), v1, length, top, min(bounds.start, acc_all), min(bounds.stop, acc_all), jerk), v1


def _merged(holds: list[Hold]) -> list[Hold]:
    """Holds sorted, overlapping ones merged (one constant speed over both, the lower cap)."""
    out: list[Hold] = []
    for b, e, cap in sorted(holds):
        if out and b <= out[-1][1] + 1e-12:
            pb, pe, pc = out[-1]
            out[-1] = (pb, max(pe, e), min(pc, cap))
        else:
            out.append((b, e, cap))
    return out


@dataclass(slots=True)
class _HoldSource:
    """What asks for a hold: a jump at ``at`` (held for ``period`` on both sides) or a held
    phase start (``side`` -1) or end (+1), with the speed it is held at so far."""

    at: float
    side: int
    period: float
    speed: float

    def stretch(self, length: float) -> Hold:
        """Where the speed is held: one period's travel at the hold's speed."""
        d = self.period * self.speed
        if self.side < 0:
            return (0.0, min(length / 4.0, d), self.speed)
        if self.side > 0:
            return (length - min(length / 4.0, d), length, self.speed)
        return (max(0.0, self.at - d), min(length, self.at + d), self.speed)


def _near_standstill(src: _HoldSource, env: FloatArray, grid: FloatArray, length: float) -> float:
    """The fastest speed v at or below a jump's hold speed whose stretch (one period's travel at
    v on both sides) the envelope allows throughout (bisection; 0 if none).

    Lowering a hold to the envelope's minimum over its stretch drops it where the stretch reaches
    a phase end at rest (the envelope is 0 there); a slower hold has a shorter stretch, which
    stays clear of the standstill for every jump strictly inside the phase.
    """
    lo, hi = 0.0, src.speed
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        b, e, _ = _HoldSource(src.at, 0, src.period, mid).stretch(length)
        inside = (grid >= b - 1e-12) & (grid <= e + 1e-12)
        ok = b > 0.0 and e < length and (not inside.any() or float(np.min(env[inside])) >= mid)
        lo, hi = (mid, hi) if ok else (lo, mid)
    return lo


def _holds(curve: LimitCurve, v0: float, v1: float, hold: tuple[float, float]) -> list[_HoldSource]:
    """What asks a phase for stretches of constant speed: every curvature jump inside it (at its
    cap at first; :meth:`_Planner.held` lowers it to the speed it is driven at), and the held
    start and end speeds."""
    length = curve.length
    out = [
        _HoldSource(c.begin, 0, CONTROL_PERIOD, c.limit)
        for c in curve.cells
        if c.begin == c.end and 0.0 < c.begin < length
    ]
    t_in, t_out = hold
    if t_in > 0.0 and v0 > 0.0:
        out.append(_HoldSource(0.0, -1, t_in, v0))
    if t_out > 0.0 and v1 > 0.0:
        out.append(_HoldSource(length, 1, t_out, v1))
    return out


def plateau_anchors(grid: FloatArray, envelope: FloatArray, lim: FloatArray, v0: float, v1: float) -> list[Anchor]:
    """(s, speed) of the ends of every plateau (where the envelope touches the limit), with the
    phase's ends always included."""
    touching = envelope >= lim * (1.0 - 1e-9)
    length = float(grid[-1])
    anchors: list[Anchor] = [(0.0, v0)]
    i = 0
    while i < len(grid):
        if not touching[i]:
            i += 1
            continue
        k = i
        while k + 1 < len(grid) and touching[k + 1]:
            k += 1
        speed = float(np.min(envelope[i : k + 1]))
        for s in (float(grid[i]), float(grid[k])):
            if anchors[-1][0] < s - 1e-12:
                anchors.append((s, speed))
        i = k + 1
    if anchors[-1][0] < length - 1e-12:
        anchors.append((length, v1))
    else:
        anchors[-1] = (length, v1)
    return anchors


def _joined(
    va: float, vb: float, distance: float, cap: float, amax: float, dmax: float, jerk: float
) -> list[JerkPiece]:
    """Pieces from va to vb over ``distance``, at most ``cap`` once away from the ends.

    Where ``va`` is above ``cap`` (the limit drops just beyond a plateau) Ruckig first brakes
    into the limit without pausing at zero acceleration; where ``vb`` is above it, a shortest
    transition at the very end climbs to the next plateau.
    """
    post: list[JerkPiece] = []
    rest = distance
    if vb > cap + 1e-12:
        post = transition(cap, vb, amax, jerk)
        rest -= transition_distance(cap, vb, amax, jerk)
        vb = cap
    if rest <= 1e-12:
        return post
    return ruckig_pieces(va, vb, rest, cap, amax, dmax, jerk) + post


def _step(va: float, vb: float, s_from: float, at: float, s_to: float, acc: float, jerk: float) -> list[JerkPiece]:
    """Cruise at va from s_from, one shortest transition to vb starting at ``at``, cruise on to s_to.

    Both speeds are above zero (a cruise at zero covers nothing).
    """
    d_tr = min_transition_time(vb - va, acc, jerk) * (va + vb) / 2.0
    out = [((at - s_from) / va, 0.0)] if at > s_from + TINY and va > 0.0 else []
    out += transition(va, vb, acc, jerk)
    rest = s_to - at - d_tr
    if rest > TINY and vb > 0.0:
        out.append((rest / vb, 0.0))
    return out


@dataclass(slots=True)
class _Planner:
    """One attempt at a phase under one :class:`Tier`: the steps of :func:`optimal_phase`."""

    curve: LimitCurve
    bounds: Bounds
    tier: Tier
    pieces: list[JerkPiece] = field(default_factory=list)
    #: (index in pieces, start s) of the plateau just driven, if the last stretch was one
    cruise: tuple[int, float] | None = None
    #: The stretches held at constant speed (see the module's notes), sorted.
    holds: list[Hold] = field(default_factory=list)
    #: The envelope the anchors were taken from (set by :meth:`plan`).
    envelope_cache: FloatArray | None = None

    def held(self, phase: Phase, vmax: float, v0: float, v1: float, sources: list[_HoldSource]) -> None:
        """Plan on the phase with its holds: each a flat cell at the lowest speed the envelope
        allows over it, one period's travel at that speed wide.

        Lowering one hold can lower the envelope over another, so this repeats until nothing
        drops.  A hold of the start or end speed that cannot be kept at it, and a jump's hold
        the envelope brings to a standstill, are dropped.
        """
        live = [replace(src) for src in sources]  # each tier lowers its own copies
        base = self.curve
        for _ in range(_HOLD_ROUNDS):
            holds = _merged([src.stretch(base.length) for src in live])
            cells = tuple(Cell(b, e, cap, math.inf, 1.0, 0.0) for b, e, cap in holds)
            self.curve = LimitCurve(Phase(phase.s0, phase.length, phase.cells + cells, phase.top,
                                          phase.accel, phase.motor), vmax)
            env = self.envelope(v0, v1)
            changed = False
            kept: list[_HoldSource] = []
            for src in live:
                b, e, _ = src.stretch(base.length)
                inside = (self.curve.grid >= b - 1e-12) & (self.curve.grid <= e + 1e-12)
                low = float(np.min(env[inside])) if inside.any() else src.speed
                if low < src.speed * (1.0 - 1e-9):
                    changed = True
                    if src.side != 0:
                        continue  # the end speed itself cannot be held
                    if low < _HOLD_MIN_SPEED:
                        # The stretch reaches a standstill at a phase end: hold at the fastest
                        # speed whose (shorter) stretch the envelope allows throughout instead.
                        low = _near_standstill(src, env, self.curve.grid, base.length)
                        if low < _HOLD_MIN_SPEED:
                            continue
                    src.speed = low
                kept.append(src)
            live = kept
            if not changed:
                break
        self.holds = _merged([src.stretch(base.length) for src in live])
        cells = tuple(Cell(b, e, cap, math.inf, 1.0, 0.0) for b, e, cap in self.holds)
        self.curve = LimitCurve(Phase(phase.s0, phase.length, phase.cells + cells, phase.top,
                                      phase.accel, phase.motor), vmax)

    def _rises(self, sa: float, sb: float, speed: float) -> bool:
        """Whether the envelope rises above ``speed`` between two anchors at that speed, of which
        one ends a hold (a hold at a phase end is no plateau of the limit: between it and the
        next anchor the robot may speed up).  Without holds two anchors at one speed are the
        ends of plateaus and the stretch between them is cruised, as before holds existed."""
        if self.envelope_cache is None or not any(
            abs(sa - e) <= 1e-12 or abs(sb - b) <= 1e-12 for b, e, _ in self.holds
        ):
            return False
        inner = self.curve.strictly_between(sa, sb)
        return bool(inner.any() and np.max(self.envelope_cache[inner]) > speed * (1.0 + 1e-9))

    def _is_held(self, sa: float, sb: float) -> bool:
        """Whether the stretch [sa, sb] overlaps a hold."""
        return any(sa < e - 1e-12 and sb > b + 1e-12 for b, e, _ in self.holds)

    def holds_kept(self, pieces: Sequence[JerkPiece], v0: float) -> bool:
        """Whether the pieces drive every hold at zero acceleration (checked every millisecond)."""
        if not self.holds:
            return True
        full = with_accelerations(pieces)
        tk = np.concatenate([[0.0], np.cumsum([p[0] for p in full])])
        t = np.union1d(np.arange(0.0, tk[-1], 0.001), tk)
        s, _, a = evaluate_pieces(full, v0, t)
        for b, e, _ in self.holds:
            inside = (s > b + 1e-9) & (s < e - 1e-9)
            if np.any(np.abs(a[inside]) > _HOLD_ACCEL):
                return False
        return True

    def plan(self, v0: float, v1: float) -> tuple[list[JerkPiece], float]:
        """Envelope, anchors, settle, drive; returns the pieces and the end speed."""
        self.envelope_cache = self.envelope(v0, v1)
        anchors = plateau_anchors(self.curve.grid, self.envelope_cache, self.curve.lim, v0, v1)
        self.settle(anchors)
        self.drive(anchors)
        return self.pieces, anchors[-1][1]

    def _accel(self, sa: float, sb: float, vtop: float, braking: bool) -> float:
        return self.curve.local_accel(sa, sb, vtop, self.tier.down if braking else self.tier.up)

    def envelope(self, v0: float, v1: float) -> FloatArray:
        """The lowest of the limit and the jerk-limited curves from both ends and every cell."""
        c, b = self.curve, self.bounds
        grid, acc_all = c.grid, c.uniform_accel
        acc_up, acc_dn = c.accel_profile(self.tier.up), c.accel_profile(self.tier.down)
        env = c.lim.copy()
        env = np.minimum(env, reachable_speed(v0, grid, run_min(acc_up, b.start), b.jerk))
        env = np.minimum(env, reachable_speed(v1, c.length - grid, run_min(acc_dn[::-1], b.stop)[::-1], b.jerk))
        for cell in c.cells:
            # The bound of the cell itself too: a brake that reaches the cell's limit there goes
            # on braking across it if the limit keeps falling (a clothoid's cells).
            after = grid > cell.end
            if after.any():
                acc_f = np.minimum(run_min(acc_up[after], b.accel), cell.accel if self.tier.up else acc_all)
                env[after] = np.minimum(env[after], reachable_speed(cell.limit, grid[after] - cell.end, acc_f, b.jerk))
            before = grid < cell.begin
            if before.any():
                acc_b = np.minimum(
                    run_min(acc_dn[before][::-1], b.decel)[::-1], cell.accel if self.tier.down else acc_all
                )
                env[before] = np.minimum(
                    env[before], reachable_speed(cell.limit, cell.begin - grid[before], acc_b, b.jerk)
                )
        return np.asarray(env, dtype=np.float64)

    def settle(self, anchors: list[Anchor]) -> None:
        """Grid rounding can leave neighbouring anchors a hair inconsistent; a backward pass makes
        every brake feasible with the limits Ruckig will use (speeds only ever drop)."""
        last = len(anchors) - 1
        for idx in range(last - 1, 0, -1):
            (sa, va), (sb, vb) = anchors[idx], anchors[idx + 1]
            if va <= vb:
                continue
            # The same bound the join will use (its fastest speed is at most top).
            top = max(self.curve.lowest_between(sa, sb, min(va, vb)), va, vb)
            dmax = min(self.bounds.stop if idx == last - 1 else self.bounds.decel, self._accel(sa, sb, top, True))
            brake = reachable_within(vb, sb - sa, dmax, self.bounds.jerk)
            anchors[idx] = (sa, min(va, max(vb, brake * (1.0 - _ROOM))))

    def drive(self, anchors: list[Anchor]) -> None:
        """Cruise the plateaus and join the anchors between them, in order."""
        for idx in range(len(anchors) - 1):
            (sa, va), (sb, vb) = anchors[idx], anchors[idx + 1]
            if sb - sa <= TINY:
                anchors[idx + 1] = (sb, va)
                continue
            low = self.curve.lowest_between(sa, sb, min(va, vb))
            if va > 0.0 and abs(va - vb) <= 1e-12 and low >= va - 1e-12 and not self._rises(sa, sb, va):
                self.pieces.append(((sb - sa) / va, 0.0))  # a plateau: cruise
                # A brake that starts earlier may not start inside a hold.
                self.cruise = None if self._is_held(sa, sb) else (len(self.pieces) - 1, sa)
                continue
            prev_cruise, self.cruise = self.cruise, None
            self.join(anchors, idx, low, prev_cruise)

    def _bounded_join(self, anchors: list[Anchor], idx: int, low: float) -> _Join:
        """The join's acceleration bounds, with its end lowered to what is reachable."""
        (sa, va), (sb, vb) = anchors[idx], anchors[idx + 1]
        b = self.bounds
        # Bounded by the fastest this join can be: Ruckig keeps it at or below max(low, va, vb)
        # (and below the limit at every point, which the checks enforce).
        top = max(low, va, vb)
        amax = min(b.start if idx == 0 else b.accel, self._accel(sa, sb, top, False))
        dmax = min(b.stop if idx == len(anchors) - 2 else b.decel, self._accel(sa, sb, top, True))
        if vb > va:
            # Rounding in the envelope can leave a climb a hair out of reach: take what is
            # reachable (the next join then starts from it, which only makes it easier).
            reach = reachable_within(va, sb - sa, amax, b.jerk)
            if reach < vb:
                vb = max(va, reach * (1.0 - _ROOM))
                anchors[idx + 1] = (sb, vb)
        return _Join(idx, sa, va, sb, vb, low, max(low, va, vb), top, amax, dmax)

    def join(self, anchors: list[Anchor], idx: int, low: float, prev_cruise: tuple[int, float] | None) -> None:
        """Drive from anchor ``idx`` to the next; the quickest way that keeps below the limit."""
        j = self._bounded_join(anchors, idx, low)
        # First try Ruckig with the ends' own speeds allowed throughout (usually the limit curve
        # is far above the transition) and check it against the limit.
        trial = ruckig_pieces(j.va, j.vb, j.sb - j.sa, j.high, j.amax, j.dmax, self.bounds.jerk)
        if not (j.high > j.low + 1e-12 and self.curve.crosses(trial, j.va, j.sa, j.sb)):
            self.pieces.extend(trial)
            return
        # It crosses the curve.  Two remedies, the quicker wins (checked at every piece
        # boundary, where a touching plateau begins, and every millisecond).
        best = self.capped_join(j)
        best_from = j.sa
        if j.va > j.vb > 0.0:  # (a stop has to end exactly at its anchor: no family)
            best, best_from = self.earlier_brake(j, prev_cruise, best)
        elif j.vb > j.va > 0.0:
            best = self.later_climb(anchors, j, best)
        if best is None:
            best = trial  # nothing keeps below: the crossing is within rounding
        if best_from < j.sa and prev_cruise is not None:
            del self.pieces[prev_cruise[0] :]  # the brake starts inside the plateau just driven
        self.pieces.extend(best)

    def capped_join(self, j: _Join) -> list[JerkPiece] | None:
        """The join under the highest constant cap between the lowest limit and ``high`` that
        keeps below the curve (bisection), or None if none does."""
        distance, jerk = j.sb - j.sa, self.bounds.jerk
        best: list[JerkPiece] | None = None
        with contextlib.suppress(RuntimeError, RuckigError):
            best = _joined(j.va, j.vb, distance, j.low, j.amax, j.dmax, jerk)
            if self.curve.crosses(best, j.va, j.sa, j.sb):
                best = None
        lo_c, hi_c = j.low, j.high
        for _ in range(_CAP_STEPS):
            mid = 0.5 * (lo_c + hi_c)
            try:
                cand = _joined(j.va, j.vb, distance, mid, j.amax, j.dmax, jerk)
            except (RuntimeError, RuckigError):
                hi_c = mid
                continue
            if self.curve.crosses(cand, j.va, j.sa, j.sb):
                hi_c = mid
            else:
                lo_c, best = mid, cand
        return best

    def earlier_brake(
        self, j: _Join, prev_cruise: tuple[int, float] | None, best: list[JerkPiece] | None
    ) -> tuple[list[JerkPiece] | None, float]:
        """A single brake started earlier (into the plateau before, if one was just driven): the
        latest brake that passes under the curve (bisection), if quicker than ``best``.

        Returns the pieces and where they start.  This follows a falling limit closely where
        the cells' braking envelopes, each from zero acceleration, cannot.
        """
        va, vb, jerk = j.va, j.vb, self.bounds.jerk
        acc = j.dmax
        s_from = prev_cruise[1] if prev_cruise is not None else j.sa
        if prev_cruise is not None:
            acc = min(acc, self._accel(s_from, j.sb, j.top, True))
        d_tr = transition_distance(va, vb, acc, jerk)
        if j.sb - s_from < d_tr:
            return best, j.sa
        found = _step(va, vb, s_from, s_from, j.sb, acc, jerk)
        if self.curve.crosses(found, va, s_from, j.sb):
            return best, j.sa
        lo_s, hi_s = s_from, j.sb - d_tr
        for _ in range(_CAP_STEPS + 4):
            mid = 0.5 * (lo_s + hi_s)
            cand = _step(va, vb, s_from, mid, j.sb, acc, jerk)
            if self.curve.crosses(cand, va, s_from, j.sb):
                hi_s = mid
            else:
                lo_s, found = mid, cand
        old = duration_of(best) + (j.sa - s_from) / va if best is not None else math.inf
        if duration_of(found) < old:
            return found, s_from
        return best, j.sa

    def _climb_end(self, anchors: list[Anchor], j: _Join) -> float:
        """Where a climb may end at the latest: inside the next stretch if that is a plateau at vb."""
        nxt = anchors[j.index + 2] if j.index + 2 < len(anchors) else None
        if (
            nxt is not None
            and not self._is_held(j.sb, nxt[0])
            and abs(nxt[1] - j.vb) <= 1e-12
            and self.curve.lowest_between(j.sb, nxt[0], math.inf) >= j.vb - 1e-12
        ):
            return nxt[0]
        return j.sb

    def later_climb(self, anchors: list[Anchor], j: _Join, best: list[JerkPiece] | None) -> list[JerkPiece] | None:
        """A single climb ended later (into the plateau after): the earliest end that passes under
        the curve (bisection), if quicker than ``best``; moves the next anchor if it ends there."""
        va, vb, sa, jerk = j.va, j.vb, j.sa, self.bounds.jerk
        s_to = self._climb_end(anchors, j)
        acc = min(j.amax, self._accel(sa, s_to, j.top, False))
        d_tr = transition_distance(va, vb, acc, jerk)
        if s_to - sa < d_tr:
            return best
        found = _step(va, vb, sa, s_to - d_tr, s_to, acc, jerk)
        if self.curve.crosses(found, va, sa, s_to):
            return best
        lo_e, hi_e = sa + d_tr, s_to
        for _ in range(_CAP_STEPS + 4):
            mid = 0.5 * (lo_e + hi_e)
            cand = _step(va, vb, sa, mid - d_tr, mid, acc, jerk)
            if self.curve.crosses(cand, va, sa, mid):
                lo_e = mid
            else:
                hi_e, found = mid, cand
        if hi_e <= j.sb + TINY:
            found = _step(va, vb, sa, hi_e - d_tr, j.sb, acc, jerk)
            return found if best is None or duration_of(found) < duration_of(best) else best
        old = duration_of(best) + (hi_e - j.sb) / vb if best is not None else math.inf
        if duration_of(found) < old:
            anchors[j.index + 1] = (hi_e, vb)  # the plateau after starts later
            return found
        return best
