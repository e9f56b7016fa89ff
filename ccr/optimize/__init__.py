"""The optimize stage: ``optimize(timeline) -> Motions``: a curvature-bounded path (Reeds-Shepp /
Dubins warm start, CasADi continuous-curvature fit) and a speed profile (control strings, Ruckig,
wheel limits) for every segment."""

from ccr.optimize.cache import PathCache
from ccr.optimize.optimize import Motions, optimize

__all__ = ["Motions", "PathCache", "optimize"]
