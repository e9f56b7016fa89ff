"""The optimize stage: ``optimize(timeline) -> Motions``: a curvature-bounded path (Reeds-Shepp /
Dubins warm start, CasADi continuous-curvature fit) and a speed profile (control strings, Ruckig,
wheel limits) for every segment."""

from ccr.optimize.cache import PathCache
from ccr.optimize.optimize import Motions, optimize
from ccr.optimize.parallel import Workers, WorkersError, WorkersWarning, all_cores

__all__ = ["Motions", "PathCache", "Workers", "WorkersError", "WorkersWarning", "all_cores", "optimize"]
