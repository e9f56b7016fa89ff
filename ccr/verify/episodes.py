"""Episodes: the maximal time windows in which a distance stays below a threshold.

``find_episodes`` runs on exact values at sample times plus a bound on how much the value can
change between them (the motion bound of :class:`~ccr.verify.motion.RobotMotion`), so nothing
deeper than :data:`LENGTH_TOLERANCE` between two samples is missed (``docs/verification.md``,
"Geometry", steps 3 and 4).  Geometry verification finds its collisions, forbidden-area entries
and stage exits with it; timing verification asks :func:`pair_episodes` whether two robots touch
in the plan itself, so it leaves out exactly what geometry reports.
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
import numpy.typing as npt

from ccr.verify.footprint import FloatArray, rect_separation, rect_signed_distance
from ccr.verify.motion import RobotMotion

__all__ = [
    "LENGTH_TOLERANCE",
    "Episode",
    "PairTouch",
    "Query",
    "Search",
    "exact_needed",
    "find_episodes",
    "has_episode",
    "pair_episodes",
    "pair_touch",
    "run_search",
    "search_episodes",
    "search_threshold",
]

#: Contacts shallower than this (m) may be missed between samples; nothing deeper is.
LENGTH_TOLERANCE = 1e-5
#: Numerical slack (m): exactly touching (distance == clearance) is not a contact.
_EPS = 1e-9
#: Rounds of 16-section when refining an episode boundary: a sample step / 16**3.
_REFINE_ROUNDS = 3
_SECTIONS = 16
#: The inner points of a bracket's 16-section, as fractions of its width.
_FRACTIONS = np.linspace(0.0, 1.0, _SECTIONS + 1)[1:-1]
#: Upper bound on the bisection frontier, so a pathological exact graze stays bounded.
_MAX_FRONTIER = 200_000

DistanceFn = Callable[[FloatArray], FloatArray]
BoundFn = Callable[[FloatArray, FloatArray], FloatArray]
BoolArray = npt.NDArray[np.bool_]
_Result = TypeVar("_Result")


@dataclass(frozen=True, slots=True)
class Episode:
    """A maximal time window where a distance stayed below its threshold.

    ``extreme`` is the smallest distance seen (negative: minus the deepest penetration), at
    ``t_extreme``.
    """

    t_start: float
    t_end: float
    extreme: float
    t_extreme: float


#: What a search asks its driver: ``(times, None)`` for the exact values at ``times``,
#: ``(ta, tb)`` for the motion bounds over the windows ``[ta, tb]`` (elementwise).
Query = tuple[FloatArray, FloatArray | None]
#: A running episode search: yields queries, receives their answers, returns the episodes.
Search = Generator[Query, FloatArray, list[Episode]]


def _refine(
    tl: FloatArray, tr: FloatArray, left_state: BoolArray, thr: float
) -> Generator[Query, FloatArray, tuple[FloatArray, FloatArray, list[FloatArray], list[FloatArray]]]:
    """Narrow brackets [tl, tr] where ``f < thr`` changes from ``left_state`` (vectorised).

    Returns the new brackets plus every evaluated time and value, one array per round.
    """
    seen_t: list[FloatArray] = []
    seen_f: list[FloatArray] = []
    if tl.size == 0:
        return tl, tr, seen_t, seen_f
    n = tl.size
    inner = _SECTIONS - 1
    # Per bracket: its left end, the inner points, its right end (one row each); the state
    # change is looked for in the inner points, with a last column that always "changes" so that
    # argmax finds the right end where none does.
    ext = np.empty((n, _SECTIONS + 1))
    changed = np.ones((n, _SECTIONS), dtype=bool)
    base = np.arange(n) * (_SECTIONS + 1)
    for _ in range(_REFINE_ROUNDS):
        pts = tl[:, None] + (tr - tl)[:, None] * _FRACTIONS[None, :]
        flat = pts.ravel()
        vals = yield (flat, None)
        seen_t.append(flat)
        seen_f.append(vals)
        np.not_equal(vals.reshape(n, inner) < thr, left_state[:, None], out=changed[:, :inner])
        first = base + changed.argmax(axis=1)
        ext[:, 0] = tl
        ext[:, 1:-1] = pts
        ext[:, -1] = tr
        tl, tr = ext.ravel()[first], ext.ravel()[first + 1]
    return tl, tr, seen_t, seen_f


def _hidden_contacts(
    t: FloatArray, f: FloatArray, delta: FloatArray, thr: float
) -> Generator[Query, FloatArray, tuple[list[FloatArray], list[FloatArray], bool]]:
    """Bisect the sample intervals where both ends are clear but the motion bound cannot rule
    out a dip below ``thr`` between them.

    Returns every evaluated (times, values) and whether any of them is a contact.
    """
    contact = f < thr
    extra_t: list[FloatArray] = []
    extra_f: list[FloatArray] = []
    lb = 0.5 * (f[:-1] + f[1:] - delta)
    cand = ~contact[:-1] & ~contact[1:] & (lb < thr)
    ta, tb = t[:-1][cand], t[1:][cand]
    fa, fb = f[:-1][cand], f[1:][cand]
    found_any = False
    while ta.size:
        mid = 0.5 * (ta + tb)
        fm = yield (mid, None)
        extra_t.append(mid)
        extra_f.append(fm)
        hit = fm < thr
        found_any = found_any or bool(hit.any())
        keep = ~hit
        ta, tb, fa, fb, mid, fm = ta[keep], tb[keep], fa[keep], fb[keep], mid[keep], fm[keep]
        lt = np.concatenate([ta, mid])
        rt = np.concatenate([mid, tb])
        lf = np.concatenate([fa, fm])
        rf = np.concatenate([fm, fb])
        d = yield (lt, rt)
        go = (0.5 * (lf + rf - d) < thr) & (d > LENGTH_TOLERANCE)
        ta, tb, fa, fb = lt[go], rt[go], lf[go], rf[go]
        if ta.size > _MAX_FRONTIER:
            # A graze at exactly the threshold along a long stretch: report it rather than
            # spend unbounded time (conservative).
            extra_t.append(ta)
            extra_f.append(np.full(ta.shape, thr - LENGTH_TOLERANCE))
            break
    return extra_t, extra_f, found_any


def _refined_runs(
    all_t: FloatArray, inside: BoolArray, thr: float
) -> Generator[Query, FloatArray, tuple[FloatArray, FloatArray, FloatArray, FloatArray]]:
    """Runs of consecutive contact points with both ends refined on exact values.

    Returns the runs' start and end times and every time and value evaluated while refining
    (the left boundaries' evaluations first).  Both ends are refined together, in one query
    per round: each bracket is narrowed on its own, so this is two searches in one.
    """
    edges = np.diff(np.concatenate([[False], inside, [False]]).astype(np.int8))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    # Left boundaries: from the clear point before the run to its first contact point; right
    # boundaries: from the run's last contact point to the clear point after it.
    has_left = starts > 0
    has_right = ends < all_t.size - 1
    n_left = int(has_left.sum())
    tl = np.concatenate([all_t[starts[has_left] - 1], all_t[ends[has_right]]])
    tr = np.concatenate([all_t[starts[has_left]], all_t[ends[has_right] + 1]])
    state = np.arange(tl.size) >= n_left
    tl, tr, seen_t, seen_f = yield from _refine(tl, tr, state, thr)
    # The evaluations in the order of refining the left ends, then the right ends.
    per_round = (_SECTIONS - 1) * n_left
    ref_t = np.concatenate([np.zeros(0)] + [a[:per_round] for a in seen_t] + [a[per_round:] for a in seen_t])
    ref_f = np.concatenate([np.zeros(0)] + [a[:per_round] for a in seen_f] + [a[per_round:] for a in seen_f])
    t_start = all_t[starts].copy()
    t_start[has_left] = 0.5 * (tl[:n_left] + tr[:n_left])
    t_end = all_t[ends].copy()
    t_end[has_right] = 0.5 * (tl[n_left:] + tr[n_left:])
    return t_start, t_end, ref_t, ref_f


def search_threshold(threshold: float) -> float:
    """The value a search compares distances with: exactly touching is not a contact."""
    return threshold - _EPS


def search_episodes(t: FloatArray, f: FloatArray, delta: FloatArray, threshold: float) -> Search:
    """The episode search of :func:`find_episodes` as a generator that asks for what it needs.

    It yields :data:`Query` tuples (exact values at times, motion bounds over windows), is sent
    each answer, and returns the episodes.  A driver can so run many searches in lockstep and
    answer all their queries of one round with one vectorised evaluation per robot
    (``ccr.verify.geometry`` does); :func:`run_search` drives one search with two functions.
    """
    thr = search_threshold(threshold)
    extra_t, extra_f, found_any = yield from _hidden_contacts(t, f, delta, thr)
    if not (f < thr).any() and not found_any:
        return []
    all_t = np.concatenate([t, *extra_t])
    all_f = np.concatenate([f, *extra_f])
    order = np.argsort(all_t, kind="stable")
    all_t, all_f = all_t[order], all_f[order]
    inside = all_f < thr
    if not inside.any():
        return []
    t_start, t_end, ref_t, ref_f = yield from _refined_runs(all_t, inside, thr)
    seen_t = np.concatenate([all_t, ref_t])
    seen_f = np.concatenate([all_f, ref_f])
    out: list[Episode] = []
    below = seen_f < thr
    for a, b in zip(t_start.tolist(), t_end.tolist(), strict=True):
        m = (seen_t >= a) & (seen_t <= b) & below
        if m.any():
            idx = np.flatnonzero(m)[np.argmin(seen_f[m])]
            out.append(Episode(float(a), float(b), float(seen_f[idx]), float(seen_t[idx])))
        else:
            out.append(Episode(float(a), float(b), float(threshold), float(a)))
    return out


def run_search(search: Generator[Query, FloatArray, _Result], f_at: DistanceFn, delta_between: BoundFn) -> _Result:
    """Drive one search (:func:`search_episodes`, or any generator of :data:`Query`) to its
    result: ``f_at`` answers value queries, ``delta_between`` bound queries."""
    try:
        query = next(search)
        while True:
            a, b = query
            query = search.send(f_at(a) if b is None else delta_between(a, b))
    except StopIteration as stop:
        result: _Result = stop.value
        return result


def find_episodes(
    t: FloatArray,
    f: FloatArray,
    delta: FloatArray,
    f_at: DistanceFn,
    delta_between: BoundFn,
    threshold: float,
) -> list[Episode]:
    """Maximal windows where ``f < threshold``, for a 1-Lipschitz-in-motion ``f``.

    ``t``/``f``: a contiguous run of sample times and exact values; ``delta[i]`` bounds the
    change of ``f`` over ``[t[i], t[i+1]]``; ``f_at`` evaluates exactly, ``delta_between`` bounds
    the change over arbitrary windows.  No contact deeper than :data:`LENGTH_TOLERANCE` between
    the samples is missed.
    """
    return run_search(search_episodes(t, f, delta, threshold), f_at, delta_between)


def has_episode(
    t: FloatArray,
    f: FloatArray,
    delta: FloatArray,
    f_at: DistanceFn,
    delta_between: BoundFn,
    threshold: float,
) -> bool:
    """``bool(find_episodes(...))`` with the same arguments, without measuring the episodes.

    A contact at a sample decides it at once; otherwise the same search between samples does.
    (Refining both ends of every episode is most of what :func:`find_episodes` costs, and a
    caller that asks only *whether* there is one does not need it.)
    """
    thr = threshold - _EPS
    if (f < thr).any():
        return True
    return run_search(_hidden_contacts(t, f, delta, thr), f_at, delta_between)[2]


@dataclass(frozen=True, slots=True)
class _PairInputs:
    """What an episode search of two robots at equal times starts from (samples ``s0..s1``)."""

    t: FloatArray
    f: FloatArray
    delta: FloatArray
    dist_at: DistanceFn
    bound: BoundFn


def _pair_inputs(a: RobotMotion, b: RobotMotion, s0: int, s1: int) -> _PairInputs:
    """Exact distances at the samples, their motion bounds, and the functions that evaluate both
    between samples, for robots ``a`` and ``b`` between samples ``s0`` and ``s1`` (inclusive)."""

    def dist_at(times: FloatArray) -> FloatArray:
        return rect_signed_distance(a.corners_at(times), b.corners_at(times))

    def bound(ta: FloatArray, tb: FloatArray) -> FloatArray:
        return a.delta_between(ta, tb) + b.delta_between(ta, tb)

    sl = slice(s0, s1 + 1)
    f = rect_signed_distance(a.corners[sl], b.corners[sl])
    delta = a.delta[s0:s1] + b.delta[s0:s1]
    return _PairInputs(a.grid[sl], f, delta, dist_at, bound)


def pair_episodes(a: RobotMotion, b: RobotMotion, s0: int, s1: int, clearance: float) -> list[Episode]:
    """Episodes in which robots ``a`` and ``b`` come closer than ``clearance`` at equal times,
    between samples ``s0`` and ``s1`` (inclusive) of their common grid."""
    p = _pair_inputs(a, b, s0, s1)
    return find_episodes(p.t, p.f, p.delta, p.dist_at, p.bound, clearance)


def pair_touch(a: RobotMotion, b: RobotMotion, s0: int, s1: int, clearance: float) -> bool:
    """``bool(pair_episodes(a, b, s0, s1, clearance))``, answered by :func:`has_episode`."""
    p = _pair_inputs(a, b, s0, s1)
    return has_episode(p.t, p.f, p.delta, p.dist_at, p.bound, clearance)


#: Samples whose separations :class:`PairTouch` computes at once (a block on first use).
_TOUCH_BLOCK = 128
#: How far (m) an exact distance may fall below the separating-axis gap by rounding, at most:
#: mathematically never (a projection on a unit normal never increases distances); rounding in
#: either is below 1e-12 m for stage coordinates, so a micrometre is far on the safe side.
_GAP_ROUNDING = 1e-6


def exact_needed(sep: FloatArray, delta: FloatArray, thr: float) -> tuple[BoolArray, BoolArray]:
    """Where an episode search needs the exact distance, given the separating-axis gaps ``sep``
    at the samples (``delta[i]``: the motion bound over sample interval ``i``; ``-inf`` marks an
    interval the search never examines, between two searches' samples laid end to end), for a
    search at ``thr`` (its threshold less the slack): the apart samples near the threshold and
    both ends of the intervals the search between samples could examine.  Returns that and
    those intervals.

    Elsewhere the gap changes none of the search's decisions (see :class:`PairTouch`): a gap is
    a lower bound on the distance (up to rounding far below :data:`_GAP_ROUNDING`) and, where it
    is not positive, the exact distance itself.
    """
    apart = sep > 0.0
    near = 0.5 * (sep[:-1] + sep[1:] - delta) < thr + _GAP_ROUNDING
    need = apart & (sep < thr + _GAP_ROUNDING)
    need[:-1] |= near
    need[1:] |= near
    need &= apart
    return need, near


class PairTouch:
    """:func:`pair_touch` of two robots on many windows of the same grid, answering from
    separating-axis gaps computed once per block of :data:`_TOUCH_BLOCK` samples, with exact
    distances only at the samples where they can change the answer.

    The timing analysis asks whether two robots touch in the plan on thousands of short,
    overlapping windows, most of them at a contact of the plan, and once per episode on its
    whole window.  :func:`pair_touch` evaluated the exact distances on every sample of each
    window (the vertex-to-edge distances are most of its cost).  But:

    - at a sample whose gap is not positive the exact distance *is* the gap
      (:func:`~ccr.verify.footprint.rect_signed_distance`), and the gaps are elementwise in the
      samples, so a block's values are the window's to the last bit;
    - a positive gap is a lower bound on the exact distance, so a sample whose gap clears the
      threshold is no contact, and a sample interval whose gaps clear the search's bound
      (:func:`_hidden_contacts`: half the ends' sum less the motion between them) is no
      candidate of the search between samples, with either value.

    So the exact distances are needed only at the other samples; elsewhere the search gets the
    gaps, which change none of its decisions: every answer is :func:`pair_touch`'s.
    """

    def __init__(self, a: RobotMotion, b: RobotMotion, clearance: float) -> None:
        self.a, self.b = a, b
        self.clearance = clearance
        self._thr = clearance - _EPS
        self._blocks: dict[int, FloatArray] = {}

        def dist_at(times: FloatArray) -> FloatArray:
            return rect_signed_distance(a.corners_at(times), b.corners_at(times))

        def bound(ta: FloatArray, tb: FloatArray) -> FloatArray:
            return a.delta_between(ta, tb) + b.delta_between(ta, tb)

        self._dist_at, self._bound = dist_at, bound

    def _block(self, k: int) -> FloatArray:
        """The separating-axis gaps of block ``k``'s samples."""
        got = self._blocks.get(k)
        if got is None:
            sl = slice(k * _TOUCH_BLOCK, (k + 1) * _TOUCH_BLOCK)
            got = self._blocks[k] = rect_separation(self.a.corners[sl], self.b.corners[sl])
        return got

    def separations(self, s0: int, s1: int) -> FloatArray:
        """The separating-axis gaps at samples ``s0..s1`` (inclusive)."""
        k0, k1 = s0 // _TOUCH_BLOCK, s1 // _TOUCH_BLOCK
        lo = s0 - k0 * _TOUCH_BLOCK
        if k0 == k1:
            return self._block(k0)[lo : lo + s1 - s0 + 1]
        return np.concatenate([self._block(k) for k in range(k0, k1 + 1)])[lo : lo + s1 - s0 + 1]

    def __call__(self, s0: int, s1: int) -> bool:
        """``pair_touch(a, b, s0, s1, clearance)``."""
        thr = self._thr
        sep = self.separations(s0, s1)
        apart = sep > 0.0
        if (~apart & (sep < thr)).any():
            return True  # a sample overlapping deeper than the threshold
        delta = self.a.delta[s0:s1] + self.b.delta[s0:s1]
        need, near = exact_needed(sep, delta, thr)
        f = sep
        if need.any():
            f = sep.copy()
            idx = np.flatnonzero(need)
            f[idx] = rect_signed_distance(self.a.corners[s0 + idx], self.b.corners[s0 + idx])
            if (f < thr).any():
                return True
        if not near.any():
            return False  # no contact at a sample, no interval for the search to examine
        t = self.a.grid[s0 : s1 + 1]
        return run_search(_hidden_contacts(t, f, delta, thr), self._dist_at, self._bound)[2]
