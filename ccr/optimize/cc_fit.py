"""Continuous-curvature path fit (CasADi); placeholder that returns the warm start."""

from __future__ import annotations

from ccr.optimize.path import PathPiece
from ccr.optimize.steering import shortest_word


def fit_continuous(
    rel: tuple[float, float, float], mode: str, k_max: float, s_max: float
) -> tuple[PathPiece, ...] | None:
    """The fitted pieces in the start frame, or ``None`` if the fit failed."""
    del s_max
    return shortest_word(rel, 1.0 / k_max, mode).pieces()
