"""Speed profiles and motions: a segment's path together with how it is driven in time."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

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
    than pieces closes the last one)."""
    n = len(pieces)
    tk = np.zeros(n + 1)
    sk = np.zeros(n + 1)
    vk = np.zeros(n + 1)
    ak = np.zeros(n + 1)
    jk = np.zeros(n + 1)
    vk[0] = v0
    for i, (d, a0, j) in enumerate(pieces):
        ak[i] = a0
        jk[i] = j
        tk[i + 1] = tk[i] + d
        sk[i + 1] = sk[i] + vk[i] * d + a0 * d * d / 2.0 + j * d**3 / 6.0
        vk[i + 1] = vk[i] + a0 * d + j * d * d / 2.0
        ak[i + 1] = a0 + j * d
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
