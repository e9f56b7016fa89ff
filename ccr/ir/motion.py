"""Speed profiles and motions: a segment's path together with how it is driven in time."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from ccr.defaults import PROFILE_STEP
from ccr.diagnostics import Diagnostic
from ccr.ir.core import Segment
from ccr.ir.path import FloatArray, Path

#: One piece of a profile: (duration s, acceleration at its start m/s^2, jerk m/s^3).
ProfilePiece = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Profile:
    """Progress along a path in time, exactly: piecewise-cubic s(t) from s = 0 at speed ``v0``.

    ``pieces`` is the exact representation (what ``plan.json`` stores, so a loaded plan drives
    exactly like the compiled one).  The profile is driven through its tabulation at about
    :data:`~ccr.defaults.PROFILE_STEP` (:meth:`tabulation`: s non-decreasing from 0 to ``length``
    exactly, ``v = ds/dt >= 0``), interpolated by :meth:`at`.  The sign of the robot's velocity
    comes from the path's gear.

    The tabulation is not kept: at 200 samples a second it outweighed the plan's own samples
    (167 MB for 8 robots x 800 instructions).  :meth:`at` computes just the stretch of it around
    the times asked for, which gives the very numbers the whole table would.
    """

    pieces: tuple[ProfilePiece, ...]
    v0: float
    length: float
    #: Running maxima of the clamped progress at every :data:`_CHECKPOINT`-th sample (computed on
    #: first need): where a stretch of the tabulation starts its non-decreasing clean-up.
    _checkpoints: FloatArray | None = field(default=None, init=False, repr=False, compare=False)
    _duration: float = field(default=0.0, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_duration", float(sum(p[0] for p in self.pieces)))

    @staticmethod
    def from_jerks(jerk_pieces: Sequence[tuple[float, float]], v0: float, length: float) -> Profile:
        """The profile of constant-jerk pieces ``(duration, jerk)`` starting at zero acceleration,
        the acceleration carried continuously from piece to piece."""
        return Profile(with_accelerations(jerk_pieces), float(v0), float(length))

    @staticmethod
    def still(duration: float) -> Profile:
        """Standing still for ``duration`` seconds (a wait, or a zero-length move)."""
        return Profile(((float(duration), 0.0, 0.0),) if duration > 0.0 else (), 0.0, 0.0)

    @property
    def duration(self) -> float:
        """Seconds from start to standstill (or to the hand-over to the next move)."""
        return self._duration

    @property
    def end_speed(self) -> float:
        """Speed at the end (m/s): 0 unless the move ends with ``=``."""
        count = self._count()
        v_end = float(
            np.maximum(evaluate_pieces(self.pieces, self.v0, _grid(self.duration, count, count - 1, count))[1], 0.0)[0]
        )
        return v_end if v_end > 1e-9 else 0.0  # as the tabulation's last speed (see _stretch)

    def at(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(s, v) at times ``t`` (clipped to [0, duration]), interpolated in the tabulation."""
        tc = np.clip(t, 0.0, self.duration)
        if tc.size == 0:
            return np.zeros(tc.shape), np.zeros(tc.shape)
        count = self._count()
        step = _grid_step(self.duration, count)
        lo, hi = 0, count
        if step > 0.0:
            # One sample of margin either side: the table's own times, not the division, decide.
            lo = max(0, math.floor(float(tc.min()) / step) - 1)
            # Near the start, a few more samples cost less than finding the running maximum.
            lo = 0 if lo < _NEAR_START else lo
            hi = min(count, math.ceil(float(tc.max()) / step) + 2)
        tt, ss, vv, _ = self._stretch(lo, hi)
        return np.interp(tc, tt, ss), np.interp(tc, tt, vv)

    def tabulation(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(t, s, v, a)`` at about PROFILE_STEP over the whole profile (computed on each call)."""
        return self._stretch(0, self._count())

    @property
    def t(self) -> FloatArray:
        """The tabulation's times (see :meth:`tabulation`)."""
        return self.tabulation()[0]

    @property
    def s(self) -> FloatArray:
        """The tabulation's progress (see :meth:`tabulation`)."""
        return self.tabulation()[1]

    @property
    def v(self) -> FloatArray:
        """The tabulation's speeds (see :meth:`tabulation`)."""
        return self.tabulation()[2]

    @property
    def a(self) -> FloatArray:
        """The tabulation's accelerations (see :meth:`tabulation`)."""
        return self.tabulation()[3]

    def to_json(self) -> dict[str, object]:
        """The plan's ``profile`` object: exact, so floats are written in full."""
        return {"v0": self.v0, "length": self.length, "pieces": [list(p) for p in self.pieces]}

    def _count(self) -> int:
        return max(2, math.ceil(self.duration / PROFILE_STEP - 1e-9) + 1)

    def _stretch(self, lo: int, hi: int) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Samples ``lo:hi`` of the tabulation, exactly as the whole table has them."""
        duration = self.duration
        count = self._count()
        t = _grid(duration, count, lo, hi)
        s, v, a = evaluate_pieces(self.pieces, self.v0, t)
        s = np.maximum(s, 0.0)
        if lo > 0:
            # Progress is made non-decreasing from the start: carry the maximum before ``lo``.
            s[0] = max(float(s[0]), self._running_max_before(lo))
        s = np.minimum(np.maximum.accumulate(s), self.length)
        v = np.maximum(v, 0.0)
        if hi == count:
            s[-1] = self.length
            # Rounding leaves a stop a few 1e-12 m/s short of zero on long moves; a hand-over
            # speed is never that small (it is at least a joint's cap, centimetres per second).
            v_end = float(v[-1])
            v[-1] = v_end if v_end > 1e-9 else 0.0
            a[-1] = 0.0
        return t, s, v, a

    def _running_max_before(self, index: int) -> float:
        """The largest clamped progress among the samples before ``index``."""
        checkpoints = self._checkpoints
        if checkpoints is None:
            checkpoints = self._compute_checkpoints()
            object.__setattr__(self, "_checkpoints", checkpoints)
        block = index // _CHECKPOINT
        best = float(checkpoints[block])
        start = block * _CHECKPOINT
        if start < index:
            raw = evaluate_pieces(self.pieces, self.v0, _grid(self.duration, self._count(), start, index))[0]
            best = max(best, float(raw.max()))
        return best

    def _compute_checkpoints(self) -> FloatArray:
        count = self._count()
        blocks = count // _CHECKPOINT + 1
        out = np.zeros(blocks)
        best = 0.0
        for b in range(1, blocks):
            raw = evaluate_pieces(
                self.pieces, self.v0, _grid(self.duration, count, (b - 1) * _CHECKPOINT, b * _CHECKPOINT)
            )[0]
            best = max(best, float(raw.max()))
            out[b] = best
        return out


#: Samples between two of a profile's stored running maxima (a stretch costs at most this many more).
_CHECKPOINT = 4096


#: A stretch that would start before this sample starts at the first (see :meth:`Profile.at`).
_NEAR_START = 256


def _grid_step(duration: float, count: int) -> float:
    """The spacing ``np.linspace(0, duration, count)`` uses."""
    return float(np.float64(duration) / (count - 1))


def _grid(duration: float, count: int, lo: int, hi: int) -> FloatArray:
    """``np.linspace(0.0, duration, count)[lo:hi]``, computed as linspace does, without the rest."""
    step = _grid_step(duration, count)
    t = np.arange(lo, hi, dtype=np.float64)
    if step == 0.0:
        t /= count - 1
        t *= duration
    else:
        t *= step
    t += 0.0
    if hi == count and hi > lo:
        t[-1] = duration
    return t


def with_accelerations(jerk_pieces: Sequence[tuple[float, float]]) -> tuple[ProfilePiece, ...]:
    """Constant-jerk pieces ``(duration, jerk)`` from zero acceleration as profile pieces, the
    acceleration carried continuously from piece to piece."""
    pieces: list[ProfilePiece] = []
    acc = 0.0
    for duration, jerk in jerk_pieces:
        pieces.append((float(duration), acc, float(jerk)))
        acc += jerk * duration
        if abs(acc) < 1e-12:
            # Pieces are built to return to zero acceleration; drop the rounding residue.
            acc = 0.0
    return tuple(pieces)


def _knots(
    pieces: Sequence[ProfilePiece], v0: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Time, progress, speed, acceleration and jerk at the start of every piece (one more knot
    than pieces closes the last one): :func:`_knots_list` as arrays (rows of one block)."""
    tk, sk, vk, ak, jk = np.array(_knots_list(pieces, v0), dtype=np.float64)
    return tk, sk, vk, ak, jk


def evaluate_pieces(
    pieces: Sequence[ProfilePiece], v0: float, t: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(s, v, a) of the pieces at times ``t`` (exact cubic evaluation, no clipping)."""
    tk, sk, vk, ak, jk = _knots(pieces, v0)
    n = tk.size - 1
    idx = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, max(n - 1, 0))
    u = t - tk[idx]
    jt = jk[idx]
    s = sk[idx] + vk[idx] * u + ak[idx] * u * u / 2.0 + jt * u**3 / 6.0
    v = vk[idx] + ak[idx] * u + jt * u * u / 2.0
    a = ak[idx] + jt * u
    return s, v, a


@dataclass(frozen=True, slots=True)
class Motion:
    """One segment as it will be driven: ``path`` is ``None`` for a wait."""

    segment: Segment
    path: Path | None
    profile: Profile
    diagnostics: tuple[Diagnostic, ...] = field(default=())

    @property
    def duration(self) -> float:
        """Seconds the segment takes."""
        return self.profile.duration


class ProfileTables:
    """Many profiles' whole tabulations, computed together and flattened; :meth:`at` is
    :meth:`Profile.at` for many (profile, time) pairs in one numpy pass.

    A robot of a long show has tens of thousands of segments, and one :meth:`Profile.at` or
    :meth:`Profile.tabulation` call each costs tens of numpy calls of a few samples: most of
    loading and verifying a 100,000-instruction plan was that overhead.  Here every step of
    :meth:`Profile._stretch` over ``0:count`` (the grid, the cubic pieces, the clean-up of
    progress and speed) runs elementwise over all tables at once with the same floating-point
    operations, so ``t``, ``s`` and ``v`` equal each profile's own :meth:`Profile.tabulation` bit
    for bit, and :meth:`at` repeats ``np.interp``'s arithmetic (``tests/ir/test_motion.py``).
    Rows ``first[i] : first[i] + size[i]`` belong to ``profiles[i]``.
    """

    def __init__(self, profiles: Sequence[Profile], speeds: bool = True) -> None:
        n = len(profiles)
        self.duration = np.array([p.duration for p in profiles], dtype=np.float64)
        self.length = np.array([p.length for p in profiles], dtype=np.float64)
        self.size = np.array([p._count() for p in profiles], dtype=np.intp)
        self.first = np.zeros(n, dtype=np.intp)
        if n:
            np.cumsum(self.size[:-1], out=self.first[1:])
        self.last = self.first + self.size - 1
        # Tabulated a chunk of profiles at a time: the intermediate arrays are several times the
        # tables, and a long show's tables are millions of samples.
        parts: list[tuple[FloatArray, FloatArray, FloatArray]] = []
        a = 0
        while a < n:
            b = a + 1
            budget = int(self.size[a])
            while b < n and budget + int(self.size[b]) <= _TABLE_CHUNK:
                budget += int(self.size[b])
                b += 1
            parts.append(self._tabulate(profiles[a:b], a, b))
            a = b
        self.t = np.concatenate([p[0] for p in parts]) if parts else np.zeros(0)
        self.s = np.concatenate([p[1] for p in parts]) if parts else np.zeros(0)
        #: Speeds (``speeds=False`` leaves them out: geometry needs progress only).
        self.v = np.concatenate([p[2] for p in parts]) if parts and speeds else np.zeros(0)

    def _tabulate(self, profiles: Sequence[Profile], a: int, b: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The tables of profiles ``a:b`` (``profiles`` is that slice), concatenated."""
        n = b - a
        size = self.size[a:b]
        duration = self.duration[a:b]
        first = self.first[a:b] - self.first[a]
        last = first + size - 1
        total = int(size.sum())
        group = np.repeat(np.arange(n, dtype=np.intp), size)
        t = (np.arange(total, dtype=np.intp) - first[group]).astype(np.float64)  # index in its table
        steps = duration / (size - 1).astype(np.float64)  # as _grid_step
        flat = steps == 0.0
        if flat.any():
            # _grid's other branch: (i / (count - 1)) * duration.
            rows = flat[group]
            t[rows] = t[rows] / (size[group[rows]] - 1) * duration[group[rows]]
        rows = ~flat[group]
        t[rows] *= steps[group[rows]]
        t += 0.0
        t[last] = duration
        s, v = _evaluate_many(profiles, group, t)
        s = np.maximum(s, 0.0)
        # Progress is made non-decreasing per table (a running maximum); it almost always is
        # already, and where it is, the running maximum changes nothing.
        falls = np.flatnonzero(np.diff(s) < 0.0)
        falls = falls[group[falls] == group[falls + 1]]
        for g in np.unique(group[falls]).tolist():
            lo, hi = int(first[g]), int(last[g]) + 1
            s[lo:hi] = np.maximum.accumulate(s[lo:hi])
        s = np.minimum(s, self.length[a:b][group])
        v = np.maximum(v, 0.0)
        s[last] = self.length[a:b]
        v_end = v[last]
        v[last] = np.where(v_end > 1e-9, v_end, 0.0)
        return t, s, v

    def at(self, seg: npt.NDArray[np.intp], t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``profiles[seg[i]].at(t[i])`` for every ``i``: (s, v), bit for bit."""
        tc = np.clip(t, 0.0, self.duration[seg])
        first, last = self.first[seg], self.last[seg]
        # The grid is uniform: guess the knot from the time, then correct it exactly.
        span = self.duration[seg]
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            frac = np.where(span > 0.0, tc / span, 0.0)
            guess = np.nan_to_num(np.floor(frac * (last - first)))
        j = self.knots(self.t, first, last, tc, guess)
        s = self.interpolate(self.t, self.s, j, first, last, tc)
        return s, self.interpolate(self.t, self.v, j, first, last, tc)

    @staticmethod
    def knots(
        xp: FloatArray,
        first: npt.NDArray[np.intp],
        last: npt.NDArray[np.intp],
        x: FloatArray,
        guess: FloatArray,
    ) -> npt.NDArray[np.intp]:
        """The knot ``j`` of each ``x[i]`` in its table ``xp[first[i] : last[i] + 1]`` (times,
        non-decreasing) as ``np.interp`` finds it: the last with ``xp[j] <= x``, ``first[i]`` if
        none is.  ``guess`` is where to start, a knot offset from ``first`` (a float: clipped to
        the table); each step moves every ``j`` one knot towards its own, so a good guess is a
        step or two.  The one search for :meth:`at` and the verifier's ``_ProfileTable``."""
        j = first + np.clip(guess, 0.0, (last - first).astype(np.float64)).astype(np.intp)
        while True:
            up = (j < last) & (xp[np.minimum(j + 1, last)] <= x)
            down = (j > first) & (xp[j] > x)
            if not (up.any() or down.any()):
                return j
            j = j + up - down

    @staticmethod
    def interpolate(
        xp: FloatArray,
        fp: FloatArray,
        j: npt.NDArray[np.intp],
        first: npt.NDArray[np.intp],
        last: npt.NDArray[np.intp],
        x: FloatArray,
    ) -> FloatArray:
        """``np.interp``'s arithmetic at the knots ``j`` of :meth:`knots`: ``fp[j]`` at a knot,
        before the first or past the last one, else ``slope * (x - xp[j]) + fp[j]`` (its
        fall-backs for non-finite slopes included)."""
        out: FloatArray = fp[j].copy()
        inner = np.flatnonzero((j < last) & (xp[j] != x) & (x >= xp[first]))
        if inner.size:
            k = j[inner]
            xi = x[inner]
            # np.interp computes the same quotients silently: a subnormal knot spacing overflows
            # to inf, and the fall-backs below give what np.interp gives.
            with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
                slope = (fp[k + 1] - fp[k]) / (xp[k + 1] - xp[k])
                val = slope * (xi - xp[k]) + fp[k]
            bad = np.isnan(val)
            if bad.any():
                with np.errstate(over="ignore", invalid="ignore"):
                    val[bad] = slope[bad] * (xi[bad] - xp[k[bad] + 1]) + fp[k[bad] + 1]
                still = np.isnan(val) & (fp[k] == fp[k + 1])
                val[still] = fp[k[still]]
            out[inner] = val
        return out


def end_speeds(profiles: Sequence[Profile]) -> list[float]:
    """``[p.end_speed for p in profiles]`` in one numpy pass (the same operations, elementwise)."""
    if not profiles:
        return []
    at = np.array([p.duration for p in profiles], dtype=np.float64)  # the tabulation's last time
    _, v = _evaluate_many(profiles, np.arange(len(profiles), dtype=np.intp), at)
    return [x if x > 1e-9 else 0.0 for x in np.maximum(v, 0.0).tolist()]


#: Table samples tabulated at once by :class:`ProfileTables` (its intermediates are a few MB).
_TABLE_CHUNK = 1 << 17


def _evaluate_many(
    profiles: Sequence[Profile], group: npt.NDArray[np.intp], t: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """(s, v) of ``profiles[group[i]]`` at ``t[i]``: :func:`evaluate_pieces` of each, elementwise."""
    n = len(profiles)
    widths = [len(p.pieces) + 1 for p in profiles]
    width = max(widths, default=1)
    # Knots padded with +inf times: a padded knot is never at or before a sample.
    tk = np.full((n, width), np.inf)
    sk = np.zeros((n, width))
    vk = np.zeros((n, width))
    ak = np.zeros((n, width))
    jk = np.zeros((n, width))
    for g, p in enumerate(profiles):
        kt, ks, kv, ka, kj = _knots_list(p.pieces, p.v0)
        m = len(kt)
        tk[g, :m], sk[g, :m], vk[g, :m], ak[g, :m], jk[g, :m] = kt, ks, kv, ka, kj
    # searchsorted(tk, t, "right") - 1, clipped to the pieces: knots at or before each time.
    before = np.zeros(t.shape, dtype=np.intp)
    for col in range(width):
        before += tk[group, col] <= t
    pieces = np.asarray(widths, dtype=np.intp) - 1
    idx = np.clip(before - 1, 0, np.maximum(pieces - 1, 0)[group])
    u = t - tk[group, idx]
    jt = jk[group, idx]
    a0 = ak[group, idx]
    s = sk[group, idx] + vk[group, idx] * u + a0 * u * u / 2.0 + jt * u**3 / 6.0
    v = vk[group, idx] + a0 * u + jt * u * u / 2.0
    return s, v


def _knots_list(
    pieces: Sequence[ProfilePiece], v0: float
) -> tuple[list[float], list[float], list[float], list[float], list[float]]:
    """The knots of :func:`_knots` in Python floats: the one recurrence, for :func:`_knots` and
    :func:`_evaluate_many` alike.

    Each step is one IEEE double operation whether the running values are Python floats or
    float64 (both round to nearest; ``d**3`` is the same ``pow`` of the same ``d``), so these
    are the numbers the recurrence once computed in float64 arrays, bit for bit
    (``tests/ir/test_profile.py``); in lists it runs at Python speed, not per-element numpy.
    ``v0`` is made a float as storing it in a float64 array did, so an int ``v0`` adds in
    floating point too.
    """
    n = len(pieces)
    tk = [0.0] * (n + 1)
    sk = [0.0] * (n + 1)
    vk = [0.0] * (n + 1)
    ak = [0.0] * (n + 1)
    jk = [0.0] * (n + 1)
    vk[0] = float(v0)
    for i, (d, a0, j) in enumerate(pieces):
        ak[i] = a0
        jk[i] = j
        tk[i + 1] = tk[i] + d
        sk[i + 1] = sk[i] + vk[i] * d + a0 * d * d / 2.0 + j * d**3 / 6.0
        vk[i + 1] = vk[i] + a0 * d + j * d * d / 2.0
        ak[i + 1] = a0 + j * d
    return tk, sk, vk, ak, jk
