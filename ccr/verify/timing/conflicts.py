"""Step 4 of the timing analysis: conflicts merged into episodes, and each episode measured.

Adjacent conflicting pieces form one episode and one ``drift-collision`` error, with the planned
time gap, the smallest drift that closes it (bisection on the exact decision), and where a
``synchronize`` rules it out.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

from ccr.verify.stn import Span, TimingNetwork, Witness
from ccr.verify.timing.candidates import Hit
from ccr.verify.timing.nominal import NominalGeometry
from ccr.verify.timing.pieces import RobotPieces

__all__ = ["DRIFT_BISECTION_STEPS", "Conflict", "episodes"]

#: Bisection steps for the smallest drift that closes a gap (resolution drift / 2**steps).
DRIFT_BISECTION_STEPS = 12


@dataclass(frozen=True)
class Conflict:
    """A drift collision: ``first`` is planned to leave the place ``gap`` s before ``second``.

    ``span_first``/``span_second`` are chain boundary spans in the analysis' network (the
    episode's closest pair of pieces); ``segments_*`` the plan segments the episode covers.
    """

    index: int
    first: str
    second: str
    span_first: Span
    span_second: Span
    segments_first: tuple[int, ...]
    segments_second: tuple[int, ...]
    gap: float
    min_drift: float
    witness: Witness
    t_start: float
    t_end: float
    sync_after: tuple[str, int] | None  # (robot, segment): a synchronize after it rules it out
    sync_before: tuple[str, int]  # (robot, segment) that must come after that synchronize


def _adjacent_groups(hits: list[Hit]) -> Iterator[list[Hit]]:
    """The hits of one robot pair grouped by adjacency of their pieces (8-neighbourhood)."""
    by_key: dict[tuple[int, int], list[Hit]] = {}
    for h in hits:
        by_key.setdefault((h.ia, h.ib), []).append(h)
    seen: set[tuple[int, int]] = set()
    for key0 in sorted(by_key):
        if key0 in seen:
            continue
        group: list[Hit] = []
        todo = [key0]
        seen.add(key0)
        while todo:
            key = todo.pop()
            group.extend(by_key[key])
            for da in (-1, 0, 1):
                for db in (-1, 0, 1):
                    nb = (key[0] + da, key[1] + db)
                    if nb in by_key and nb not in seen:
                        seen.add(nb)
                        todo.append(nb)
        yield group


def episodes(
    hits: list[Hit], net: TimingNetwork, pieces: dict[str, RobotPieces], geo: NominalGeometry
) -> list[Conflict]:
    """Merge conflicting pairs of adjacent pieces into episodes; measure each one.

    An episode during which the two robots touch in the plan is the geometric checker's
    ``collision`` already (the cells beside a contact can always be pushed into it): it is not
    reported a second time as a ``drift-collision``.
    """
    by_pair: dict[tuple[str, str], list[Hit]] = {}
    for h in hits:
        by_pair.setdefault((h.a, h.b), []).append(h)
    out: list[Conflict] = []
    cache: dict[float, TimingNetwork] = {}
    for (a, b), hs in sorted(by_pair.items()):
        for group in _adjacent_groups(hs):
            starts = [t for h in group for t in (h.ta[0], h.tb[0])]
            ends = [t for h in group for t in (h.ta[1], h.tb[1]) if math.isfinite(t)]
            t_lo = min(starts)
            t_hi = max(ends, default=t_lo)
            if geo.touch(a, b, t_lo, max(t_hi, t_lo)):
                continue
            out.append(_measure(len(out), a, b, group, net, pieces, cache))
    out.sort(key=lambda c: c.t_start)
    return [Conflict(**{**c.__dict__, "index": k}) for k, c in enumerate(out)]


def _gap(h: Hit) -> tuple[float, bool]:
    """Planned gap of a pair and whether robot ``a`` goes first."""
    g_ab = h.tb[0] - h.ta[1]  # a leaves before b enters
    g_ba = h.ta[0] - h.tb[1]
    return (g_ab, True) if g_ab >= g_ba else (g_ba, False)


#: Bisection scales kept between episodes: dyadic fractions with this denominator or less.
_SHARED_SCALE_DENOMINATOR = 32


def _scaled_overlap(net: TimingNetwork, scale: float, h: Hit, cache: dict[float, TimingNetwork]) -> bool:
    """Can the pair of ``h`` meet when every robot's drift is ``scale`` times its own?

    Bisections all start from [0, 1] and halve, so their first scales are the same few dyadic
    fractions for every episode: those networks (their bands per robot) are built once and
    shared.  Only yes or no matters here, so every scale asks the exact search alone: the
    prefilter's simulations of the whole show (earliest, latest and shifted timings) are what
    finds witnesses cheaply, and no witness is kept.
    """
    shared = (scale * _SHARED_SCALE_DENOMINATOR).is_integer()
    scaled = cache.get(scale) if shared else None
    if scaled is None:
        scaled = net.with_drift({r: e * scale for r, e in net.drift.items()})
        if shared:
            cache[scale] = scaled
    pa, pb = h.positions
    return scaled.can_overlap_at(h.a, pa, h.b, pb, prefilter=False) is not None


def _min_drift(net: TimingNetwork, h: Hit, cache: dict[float, TimingNetwork]) -> float:
    """The smallest common scale of every robot's drift at which the pair can meet (bisection)."""
    lo, hi = 0.0, 1.0
    for _ in range(DRIFT_BISECTION_STEPS):
        mid = (lo + hi) / 2.0
        if _scaled_overlap(net, mid, h, cache):
            hi = mid
        else:
            lo = mid
    return hi


def _measure(
    k: int,
    a: str,
    b: str,
    group: list[Hit],
    net: TimingNetwork,
    robots: dict[str, RobotPieces],
    cache: dict[float, TimingNetwork],
) -> Conflict:
    gaps = sorted(group, key=lambda h: _gap(h)[0])
    closest = gaps[0]
    gap, a_first = _gap(closest)
    # The drift that closes the episode: the least over its closest pairs (the bisection is exact
    # per pair; three pairs with the smallest gaps stand for the episode).
    scale = min(_min_drift(net, h, cache) for h in gaps[:3])
    base = max(net.drift[a], net.drift[b])
    first, second = (a, b) if a_first else (b, a)
    mf, ms = robots[first], robots[second]
    segs_a = sorted({robots[a].pieces[h.ia].segment for h in group})
    segs_b = sorted({robots[b].pieces[h.ib].segment for h in group})
    pf = [mf.pieces[h.ia if a_first else h.ib] for h in group]
    psec = [ms.pieces[h.ib if a_first else h.ia] for h in group]
    last_f = max(pf, key=lambda p: p.index)
    first_s = min(psec, key=lambda p: p.index)
    # The first robot must have left: a sync after the segment in which it leaves the place.
    sync_after: tuple[str, int] | None
    if last_f.kind == "rest":
        sync_after = None
    elif last_f.kind == "barrier":
        nxt = last_f.segment + 1
        sync_after = (first, nxt) if nxt < len(mf.plan.segments) else None
    else:
        sync_after = (first, last_f.segment)
    before_seg = first_s.segment + 1 if first_s.kind in ("barrier", "rest") else first_s.segment
    if first_s.kind == "barrier":
        before_seg = max(0, first_s.segment)
    span_f = closest.span_a if a_first else closest.span_b
    span_s = closest.span_b if a_first else closest.span_a
    t_start = min(*(h.ta[0] for h in group), *(h.tb[0] for h in group))
    t_end = max(*(h.ta[1] for h in group), *(h.tb[1] for h in group))
    return Conflict(
        index=k,
        first=first,
        second=second,
        span_first=span_f,
        span_second=span_s,
        segments_first=tuple(segs_a if a_first else segs_b),
        segments_second=tuple(segs_b if a_first else segs_a),
        gap=max(gap, 0.0),
        min_drift=scale * base,
        witness=closest.witness_on(net),
        t_start=t_start,
        # A robot at rest after its last move is in the place until the show ends: the window
        # then closes at the latest the show can end under drift, not where it opened.
        t_end=t_end if math.isfinite(t_end) else max(net.latest.finish, t_start),
        sync_after=sync_after,
        sync_before=(second, before_seg),
    )
