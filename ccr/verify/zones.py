"""A zone-graph explorer for the network of timed automata of a show (the general engine).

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
checking on canonical DBMs (:mod:`ccr.verify.dbm`).  Successors follow Bengtsson & Yi:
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
from dataclasses import dataclass, field
from typing import Literal, TypeVar

from ccr.verify.dbm import DBM, INF
from ccr.verify.stn import TimingNetwork

__all__ = ["ZoneResult", "explore"]

Extrapolation = Literal["guards", "horizon", "none"]
#: A joint location of two robots: (robot a, location of a, robot b, location of b).
PairLoc = tuple[str, int, str, int]
K = TypeVar("K")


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
    robots = net.robots
    nr = len(robots)
    clock = {r: i + 1 for i, r in enumerate(robots)}
    tclk = nr + 1
    chains = net.chains
    lengths = [len(chains[r]) for r in robots]
    lo = [net.lo[r] for r in robots]
    hi = [net.hi[r] for r in robots]
    if extrapolation == "none":
        kvec = [0.0] + [INF] * (nr + 1)
    else:
        horizon = net.latest.finish if extrapolation == "horizon" else 0.0
        kvec = [0.0]
        for i in range(nr):
            consts = hi[i].max() if lengths[i] else 0.0
            kvec.append(float(max(consts, horizon)))
        kvec.append(INF)  # T is never extrapolated: its values are what we report
    res = ZoneResult()
    release = res.release
    finish = res.finish

    def bar_at(i: int, loc: int) -> int | None:
        if loc >= lengths[i]:
            return None
        return chains[robots[i]][loc].barrier

    def settle(locs: list[int], d: DBM, entered: list[int]) -> None:
        """Fire every barrier whose participants are all there (cascading), in place."""
        changed = True
        while changed and not d.empty:
            changed = False
            for i in range(nr):
                b = bar_at(i, locs[i])
                if b is None:
                    continue
                parts = net.barpos[b]
                if all(locs[robots.index(c)] == s for c, s in parts.items()):
                    t_lo, _ = d.lower(tclk)
                    t_hi, _ = d.upper(tclk)
                    _widen(release, b, t_lo, t_hi)
                    for c, s in parts.items():
                        w, _ = d.upper(clock[c])
                        key = (b, c)
                        res.max_wait[key] = max(res.max_wait.get(key, 0.0), w)
                        j = robots.index(c)
                        locs[j] = s + 1
                        d.reset(clock[c])
                        entered.append(j)
                    changed = True
                    break

    def close_state(locs: list[int], d: DBM, entered: list[int]) -> DBM:
        for j in entered:
            if locs[j] >= lengths[j]:
                _widen(finish, robots[j], d.lower(tclk)[0], d.upper(tclk)[0])
        d.up()
        for i in range(nr):
            if locs[i] < lengths[i] and chains[robots[i]][locs[i]].barrier is None:
                d.constrain(clock[robots[i]], 0, float(hi[i][locs[i]]))
        if extrapolation != "none" and not d.empty:
            d.extrapolate(kvec)
        return d

    init_locs = [0] * nr
    d0 = DBM.zero(nr + 1)
    entered0: list[int] = list(range(nr))
    settle(init_locs, d0, entered0)
    d0 = close_state(init_locs, d0, entered0)
    passed: dict[tuple[int, ...], list[DBM]] = {}
    waiting: deque[tuple[tuple[int, ...], DBM]] = deque()

    def push(locs: tuple[int, ...], d: DBM) -> None:
        if d.empty:
            return
        bucket = passed.setdefault(locs, [])
        for old in bucket:
            if old.includes(d):
                return
        bucket[:] = [old for old in bucket if not d.includes(old)]
        bucket.append(d)
        waiting.append((locs, d))

    push(tuple(init_locs), d0)
    while waiting:
        locs_t, d = waiting.popleft()
        res.states += 1
        if max_states is not None and res.states > max_states:
            raise RuntimeError(f"zone graph exceeds {max_states} states")
        if pairs:
            for i in range(nr):
                ci = clock[robots[i]]
                di = d.copy().constrain(0, ci, 0.0, strict=True)
                if di.empty:
                    continue
                for j in range(i + 1, nr):
                    key = (robots[i], locs_t[i], robots[j], locs_t[j])
                    if key in res.overlaps:
                        continue
                    if di.satisfiable_with(0, clock[robots[j]], 0.0, strict=True):
                        res.overlaps.add(key)
        for i in range(nr):
            loc = locs_t[i]
            if loc >= lengths[i] or chains[robots[i]][loc].barrier is not None:
                continue
            ci = clock[robots[i]]
            nd = d.copy().constrain(0, ci, -float(lo[i][loc]))
            if nd.empty:
                continue
            nd.reset(ci)
            locs = list(locs_t)
            locs[i] = loc + 1
            entered = [i]
            settle(locs, nd, entered)
            push(tuple(locs), close_state(locs, nd, entered))
    res.seconds = time.perf_counter() - t0
    return res
