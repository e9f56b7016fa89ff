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
    exactly like the compiled one); ``t, s, v, a`` are its tabulation at about
    :data:`~ccr.defaults.PROFILE_STEP`, with s non-decreasing from 0 to ``length`` exactly and
    ``v = ds/dt >= 0``. The sign of the robot's velocity comes from the path's gear.
    """

    pieces: tuple[ProfilePiece, ...]
    v0: float
    length: float
    t: FloatArray = field(init=False, repr=False, compare=False)
    s: FloatArray = field(init=False, repr=False, compare=False)
    v: FloatArray = field(init=False, repr=False, compare=False)
    a: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        t, s, v, a = _tabulate(self.pieces, self.v0, self.length)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "s", s)
        object.__setattr__(self, "v", v)
        object.__setattr__(self, "a", a)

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
        return float(self.t[-1])

    @property
    def end_speed(self) -> float:
        """Speed at the end (m/s): 0 unless the move ends with ``=``."""
        return float(self.v[-1])

    def at(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(s, v) at times ``t`` (clipped to [0, duration])."""
        tc = np.clip(t, 0.0, self.duration)
        return np.interp(tc, self.t, self.s), np.interp(tc, self.t, self.v)

    def to_json(self) -> dict[str, object]:
        """The plan's ``profile`` object: exact, so floats are written in full."""
        return {"v0": self.v0, "length": self.length, "pieces": [list(p) for p in self.pieces]}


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


def _tabulate(
    pieces: Sequence[ProfilePiece], v0: float, length: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Uniform samples at about PROFILE_STEP, cleaned so that s ends at ``length`` exactly."""
    duration = float(sum(p[0] for p in pieces))
    count = max(2, math.ceil(duration / PROFILE_STEP - 1e-9) + 1)
    t = np.linspace(0.0, duration, count)
    s, v, a = evaluate_pieces(pieces, v0, t)
    s = np.minimum(np.maximum.accumulate(np.maximum(s, 0.0)), length)
    s[-1] = length
    v = np.maximum(v, 0.0)
    # Rounding leaves a stop a few 1e-12 m/s short of zero on long moves; a hand-over speed is
    # never that small (it is at least a joint's cap, centimetres per second).
    v_end = float(v[-1])
    v[-1] = v_end if v_end > 1e-9 else 0.0
    a[-1] = 0.0
    return t, s, v, a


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
