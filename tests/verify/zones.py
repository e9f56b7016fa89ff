"""The zone-graph checker: an independent reference for the temporal network (``ccr.verify.stn``).

``test_zones.py`` checks on random small shows that it and the network agree on every
overlap, every release and finish bound and every longest wait; ``benchmarks/bench_timing.py``
measures its speed.  Nothing in CCR itself calls it: the product decides timing on the temporal
network, and outside checkers read the same automata from the UPPAAL / TChecker exports.
It shares only the canonical DBM (closure and constraints, ``ccr.verify.dbm``) with the
network; the zone operations (delay, reset, inclusion, extrapolation) are here.

The network of timed automata of a show:

One automaton per robot (``docs/verification.md``, "Timing"):

- a location per step of its chain, and ``done`` after the last;
- one clock ``x_r`` per robot, reset on entering every location, so it always reads the time
  since the robot entered its current location;
- a timed step ``[lo, hi]`` has the invariant ``x_r <= hi`` and leaves with the guard
  ``x_r >= lo``;
- a barrier step is a waiting location without invariant.  The barrier is an n-party
  synchronisation that fires *at once* when its last participant arrives (the UPPAAL export does
  the same with a committed location), resetting every participant's clock;
- a global clock ``T`` (never reset) is the show time.

The explorer keeps a waiting list and a passed list per location vector, with inclusion
checking on canonical zones (:class:`Zone`).  Successors follow Bengtsson & Yi:
``(l, D) -> (l', up(reset(D and g)) and I(l'))``, then k-extrapolation.  With ``"guards"``
extrapolation the constant of ``x_r`` is its largest guard or invariant constant (enough for
reachability); ``"horizon"`` raises it to the latest finish of the show, so that clock values up
to then (waits, show times) stay exact.  The automata are acyclic, so exploration always ends.

What it answers, for every pair of robots and every pair of their locations: whether both can
be there at once for a positive duration (reachability of a zone with ``x_a > 0`` and
``x_b > 0``); and the earliest and latest show time of every barrier release and robot finish,
and the longest wait at every barrier.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal, TypeVar

import numpy as np

from ccr.verify.dbm import DBM, EPS, INF, less_bound
from ccr.verify.stn import TimingNetwork

__all__ = ["Zone", "ZoneResult", "explore"]

Extrapolation = Literal["guards", "horizon", "none"]
#: A joint location of two robots: (robot a, location of a, robot b, location of b).
PairLoc = tuple[str, int, str, int]
K = TypeVar("K")


class Zone(DBM):
    """A canonical DBM with the zone operations of Bengtsson & Yi (2004) that exploration needs."""

    __slots__ = ()

    @classmethod
    def zero(cls, n_clocks: int) -> Zone:
        """The zone where every clock is 0 (``n_clocks`` real clocks plus the reference)."""
        n = n_clocks + 1
        return cls(np.zeros((n, n)), np.zeros((n, n), dtype=np.bool_))

    @classmethod
    def universe(cls, n_clocks: int) -> Zone:
        """All non-negative valuations."""
        n = n_clocks + 1
        v = np.full((n, n), INF)
        v[0, :] = 0.0
        np.fill_diagonal(v, 0.0)
        return cls(v, np.zeros((n, n), dtype=np.bool_))

    def copy(self) -> Zone:
        """An independent copy."""
        return Zone(self.v.copy(), self.s.copy(), self.empty)

    def constrain(self, i: int, j: int, c: float, strict: bool = False) -> Zone:
        """Intersect with ``x_i - x_j <= c`` (``<`` if ``strict``), staying canonical."""
        super().constrain(i, j, c, strict)
        return self

    def up(self) -> Zone:
        """Delay (the future): drop every upper bound ``x_i - x_0``; canonical stays canonical."""
        if not self.empty:
            self.v[1:, 0] = INF
            self.s[1:, 0] = False
        return self

    def reset(self, x: int, value: float = 0.0) -> Zone:
        """``x := value``: clock ``x`` takes the reference's bounds shifted by ``value``."""
        if self.empty:
            return self
        v, s = self.v, self.s
        v[x, :] = value + v[0, :]
        s[x, :] = s[0, :]
        v[:, x] = v[:, 0] - value
        s[:, x] = s[:, 0]
        v[x, x] = 0.0
        s[x, x] = False
        return self

    def includes(self, other: Zone) -> bool:
        """``other`` is a subset of this zone (both canonical): entrywise comparison."""
        if other.empty:
            return True
        if self.empty:
            return False
        return not bool(less_bound(self.v, self.s, other.v, other.s).any())

    def extrapolate(self, k: Sequence[float]) -> Zone:
        """k-normalisation: forget bounds beyond each clock's largest constant ``k[i]``.

        Entries above ``(k_i, <=)`` become ``inf``; entries below ``(-k_j, <)`` become
        ``(-k_j, <)``; then re-close.  ``k[0]`` is 0; ``inf`` disables it for a clock.
        """
        if self.empty:
            return self
        kk = np.asarray(k, dtype=np.float64)
        v, s = self.v, self.s
        above = v > kk[:, None] + EPS
        below = v < -kk[None, :] - EPS
        np.fill_diagonal(above, False)
        np.fill_diagonal(below, False)
        v[above] = INF
        s[above] = False
        lim = np.broadcast_to(-kk[None, :], v.shape)
        v[below] = lim[below]
        s[below] = True
        self.canonicalize()
        return self

    def upper(self, x: int) -> tuple[float, bool]:
        """The upper bound of clock ``x``: (value, strict)."""
        return float(self.v[x, 0]), bool(self.s[x, 0])

    def lower(self, x: int) -> tuple[float, bool]:
        """The lower bound of clock ``x``: (value, strict)."""
        return float(-self.v[0, x]), bool(self.s[0, x])

    def satisfiable_with(self, i: int, j: int, c: float, strict: bool = False) -> bool:
        """Whether the zone meets ``x_i - x_j <= c`` (``<``) somewhere, without changing it."""
        if self.empty:
            return False
        tot = self.v[j, i] + c
        return not (tot < -EPS or (abs(tot) <= EPS and (bool(self.s[j, i]) or strict)))


@dataclass
class ZoneResult:
    """What one exploration found.  Locations are step indices (``len(chain)`` is ``done``)."""

    overlaps: set[PairLoc] = field(default_factory=set)
    release: dict[int, tuple[float, float]] = field(default_factory=dict)
    finish: dict[str, tuple[float, float]] = field(default_factory=dict)
    max_wait: dict[tuple[int, str], float] = field(default_factory=dict)
    states: int = 0
    seconds: float = 0.0

    def can_overlap(self, a: str, loc_a: int, b: str, loc_b: int) -> bool:
        """Both robots in those locations at once for a positive time, in some run."""
        return (a, loc_a, b, loc_b) in self.overlaps or (b, loc_b, a, loc_a) in self.overlaps

    @property
    def states_per_second(self) -> float:
        """Symbolic states explored per second of wall time."""
        return self.states / self.seconds if self.seconds > 0 else float("inf")


def _widen(rng: dict[K, tuple[float, float]], key: K, lo: float, hi: float) -> None:
    old = rng.get(key)
    rng[key] = (lo, hi) if old is None else (min(old[0], lo), max(old[1], hi))


class _Explorer:
    """The automata of one network and the passed and waiting lists of its exploration."""

    def __init__(self, net: TimingNetwork, extrapolation: Extrapolation) -> None:
        self.net = net
        self.robots = robots = net.robots
        self.nr = nr = len(robots)
        self.clock = {r: i + 1 for i, r in enumerate(robots)}
        self.tclk = nr + 1
        self.lengths = [len(net.chains[r]) for r in robots]
        self.lo = [net.lo[r] for r in robots]
        self.hi = [net.hi[r] for r in robots]
        self.extrapolation = extrapolation
        if extrapolation == "none":
            self.kvec = [0.0] + [INF] * (nr + 1)
        else:
            horizon = net.latest.finish if extrapolation == "horizon" else 0.0
            self.kvec = [0.0]
            for i in range(nr):
                consts = self.hi[i].max() if self.lengths[i] else 0.0
                self.kvec.append(float(max(consts, horizon)))
            self.kvec.append(INF)  # T is never extrapolated: its values are what we report
        self.res = ZoneResult()
        self.passed: dict[tuple[int, ...], list[Zone]] = {}
        self.waiting: deque[tuple[tuple[int, ...], Zone]] = deque()

    def bar_at(self, i: int, loc: int) -> int | None:
        """The barrier robot ``i`` waits at in location ``loc``, if any."""
        if loc >= self.lengths[i]:
            return None
        return self.net.chains[self.robots[i]][loc].barrier

    def _fire(self, b: int, locs: list[int], d: Zone, entered: list[int]) -> None:
        """Release barrier ``b``: record its time and waits, move and reset its participants."""
        res = self.res
        parts = self.net.barpos[b]
        t_lo, _ = d.lower(self.tclk)
        t_hi, _ = d.upper(self.tclk)
        _widen(res.release, b, t_lo, t_hi)
        for c, s in parts.items():
            w, _ = d.upper(self.clock[c])
            key = (b, c)
            res.max_wait[key] = max(res.max_wait.get(key, 0.0), w)
            j = self.robots.index(c)
            locs[j] = s + 1
            d.reset(self.clock[c])
            entered.append(j)

    def settle(self, locs: list[int], d: Zone, entered: list[int]) -> None:
        """Fire every barrier whose participants are all there (cascading), in place."""
        changed = True
        while changed and not d.empty:
            changed = False
            for i in range(self.nr):
                b = self.bar_at(i, locs[i])
                if b is None:
                    continue
                if all(locs[self.robots.index(c)] == s for c, s in self.net.barpos[b].items()):
                    self._fire(b, locs, d, entered)
                    changed = True
                    break

    def close_state(self, locs: list[int], d: Zone, entered: list[int]) -> Zone:
        """Record finishes, let time pass under the invariants, extrapolate."""
        for j in entered:
            if locs[j] >= self.lengths[j]:
                _widen(self.res.finish, self.robots[j], d.lower(self.tclk)[0], d.upper(self.tclk)[0])
        d.up()
        for i in range(self.nr):
            if locs[i] < self.lengths[i] and self.bar_at(i, locs[i]) is None:
                d.constrain(self.clock[self.robots[i]], 0, float(self.hi[i][locs[i]]))
        if self.extrapolation != "none" and not d.empty:
            d.extrapolate(self.kvec)
        return d

    def push(self, locs: tuple[int, ...], d: Zone) -> None:
        """Queue a state unless a passed zone of the same locations includes it."""
        if d.empty:
            return
        bucket = self.passed.setdefault(locs, [])
        for old in bucket:
            if old.includes(d):
                return
        bucket[:] = [old for old in bucket if not d.includes(old)]
        bucket.append(d)
        self.waiting.append((locs, d))

    def record_pairs(self, locs_t: tuple[int, ...], d: Zone) -> None:
        """Every pair of robots that can be in its locations together for a positive time."""
        robots, clock = self.robots, self.clock
        for i in range(self.nr):
            di = d.copy().constrain(0, clock[robots[i]], 0.0, strict=True)
            if di.empty:
                continue
            for j in range(i + 1, self.nr):
                key = (robots[i], locs_t[i], robots[j], locs_t[j])
                if key in self.res.overlaps:
                    continue
                if di.satisfiable_with(0, clock[robots[j]], 0.0, strict=True):
                    self.res.overlaps.add(key)

    def successors(self, locs_t: tuple[int, ...], d: Zone) -> None:
        """Each robot in a timed location leaves it (guard ``x >= lo``), then barriers settle."""
        for i in range(self.nr):
            loc = locs_t[i]
            if loc >= self.lengths[i] or self.bar_at(i, loc) is not None:
                continue
            ci = self.clock[self.robots[i]]
            nd = d.copy().constrain(0, ci, -float(self.lo[i][loc]))
            if nd.empty:
                continue
            nd.reset(ci)
            locs = list(locs_t)
            locs[i] = loc + 1
            entered = [i]
            self.settle(locs, nd, entered)
            self.push(tuple(locs), self.close_state(locs, nd, entered))


def explore(
    net: TimingNetwork,
    extrapolation: Extrapolation = "horizon",
    pairs: bool = True,
    max_states: int | None = None,
) -> ZoneResult:
    """Explore the zone graph of ``net``'s automata; see the module docstring for what it finds.

    ``pairs=False`` skips the pairwise-overlap bookkeeping (for benchmarks of the bare engine).
    Raises ``RuntimeError`` beyond ``max_states`` symbolic states.
    """
    t0 = time.perf_counter()
    ex = _Explorer(net, extrapolation)
    init_locs = [0] * ex.nr
    d0 = Zone.zero(ex.nr + 1)
    entered0: list[int] = list(range(ex.nr))
    ex.settle(init_locs, d0, entered0)
    ex.push(tuple(init_locs), ex.close_state(init_locs, d0, entered0))
    res = ex.res
    while ex.waiting:
        locs_t, d = ex.waiting.popleft()
        res.states += 1
        if max_states is not None and res.states > max_states:
            raise RuntimeError(f"zone graph exceeds {max_states} states")
        if pairs:
            ex.record_pairs(locs_t, d)
        ex.successors(locs_t, d)
    res.seconds = time.perf_counter() - t0
    return res
