"""Speed profiles and motions: a segment's path together with how it is driven in time."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ccr.diagnostics import Diagnostic
from ccr.optimize.path import FloatArray, Path
from ccr.timeline.ir import Segment

#: The time step (s) at which profiles are tabulated; scheduling interpolates between samples.
#: Linear interpolation of s at this step is off by at most a*h^2/8, about 3 micrometres.
PROFILE_STEP = 0.005


@dataclass(frozen=True, slots=True)
class Profile:
    """Progress along a path in time: ``s`` (m, non-decreasing) at times ``t`` (s, from 0).

    ``v`` = ds/dt >= 0 and ``a`` = dv/dt; the sign of the robot's velocity comes from the path's
    gear.  The first sample is at t = 0 and the last at t = duration with s = path length exactly.
    """

    t: FloatArray
    s: FloatArray
    v: FloatArray
    a: FloatArray

    @property
    def duration(self) -> float:
        """Seconds from start to standstill (or to the hand-over to the next move)."""
        return float(self.t[-1])

    @property
    def end_speed(self) -> float:
        """Speed at the end (m/s): 0 unless the move ends with ``=``."""
        return float(self.v[-1])

    @staticmethod
    def still(duration: float) -> Profile:
        """Standing still for ``duration`` seconds (a wait, or a zero-length move)."""
        n = max(2, int(np.ceil(duration / PROFILE_STEP)) + 1)
        t = np.linspace(0.0, duration, n)
        z = np.zeros(n)
        return Profile(t, z.copy(), z.copy(), z.copy())

    def at(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(s, v) at times ``t`` (clipped to [0, duration])."""
        tc = np.clip(t, 0.0, self.duration)
        return np.interp(tc, self.t, self.s), np.interp(tc, self.t, self.v)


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
