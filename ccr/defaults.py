"""Every default and shared constant of CCR, in one place.

A constant that two stages must agree on lives here and nowhere else, so changing it changes
every user at once (the path fit and the speed profile must share ``SIGMA_SHARE``; the planner,
the limit checks and the players must share ``CONTROL_PERIOD``).
"""

from __future__ import annotations

#: The EV3 control period (s): the players' loop period, and the step a wheel speed change must be
#: followable within.
CONTROL_PERIOD = 0.02
#: The plan's sample step (s): one sample per control period, so a player reads one row per tick.
DEFAULT_DT = CONTROL_PERIOD
#: Relative timing drift assumed by verification: each segment takes d(1-e)..d(1+e).
DEFAULT_DRIFT = 0.05
#: Safety margin (m) around every footprint in verification.
DEFAULT_CLEARANCE = 0.0
#: Share of the wheel acceleration limit that a curvature change may use; the path fit bounds the
#: curvature rate with it and the speed profile leaves the rest for speeding up and braking.
SIGMA_SHARE = 0.5
#: The step (s) at which profiles are tabulated; linear interpolation of s at this step is off by
#: at most a*h^2/8, about 3 micrometres.
PROFILE_STEP = 0.005

# --- Size limits (docs/decisions.md, "Size limits") --------------------------------------------
#: The longest show a plan holds (s): 4 hours. The frontend refuses, at the instruction's line, a
#: script whose show cannot end before it (every sample array grows with show time).
MAX_SHOW_SECONDS = 4 * 3600.0
#: The most samples a plan holds per robot: 4 hours at DEFAULT_DT is 720,000; a smaller --dt
#: that would need more is refused before any array is allocated.
MAX_SAMPLES_PER_ROBOT = 1_000_000
#: The most samples a plan holds over all its robots: ten robots for 4 hours at DEFAULT_DT (7.2
#: million) fit; each sample is nine float64 values, so this caps the arrays near 720 MB.
MAX_SAMPLES = 10_000_000
#: The longest control string (characters): each character is an equal share of the move.
MAX_CONTROL_LENGTH = 100
#: The largest length or coordinate a script may give (m): ten kilometres, far beyond any stage.
MAX_LENGTH = 10_000.0
