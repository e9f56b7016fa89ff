"""Limits along a path: the wheel-speed limits, gear phases cut into cells, the velocity limit curve.

A path is split into gear phases (the robot stops at every cusp).  Each phase is cut into
:class:`Cell` s, each carrying the speed limit of its worst point and the path acceleration that
keeps both wheels within the motor's limit there; :class:`LimitCurve` puts a phase's cells on a
fine grid of arc length for the time-optimal planner to look up and check against.

Wheel acceleration on a curve is ``a (1 + k b/2) + v^2 (dk/ds) b/2``.  Where curvature jumps while
the robot moves one wheel's speed changes stepwise by ``v |dk| b/2``; the speed there is limited
so that this step is at most what the motor can follow in one control period.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ccr.defaults import CONTROL_PERIOD, SIGMA_SHARE
from ccr.ir import FloatArray, Path, PathPiece, RobotType
from ccr.optimize.jerk import JerkPiece, sample_pieces

#: Clothoid pieces are split into cells no longer than this (m), each with the speed limit of its
#: worst point, which is at most ``b/2 * sigma * 0.05`` conservative (about 2 % for the EV3's
#: sharpest clothoids).  Finer cells would be less conservative in principle but step the limit
#: down faster than a jerk-limited brake can follow, so the envelope would touch none of them.
_CELL = 0.05
#: ... and no longer than makes the curvature change by this much (1/m) across one cell, so the
#: limit steps by at most ``b/2 * 0.25`` (1.5 % for the EV3) on sharp clothoids, ...
_CELL_DK = 0.25
#: ... but not shorter than this (m).
_CELL_MIN = 0.005
#: Resolution (m) of the velocity-limit grid on which plateaus are located.
_GRID = 0.002
#: Relative slack of :meth:`LimitCurve.crosses` (floating point rounding only).
CROSS_MARGIN = 1e-9


def wheel_speed_limit(rtype: RobotType, curvature: float) -> float:
    """Top path speed (m/s) at ``curvature`` such that the outer wheel stays within its limit."""
    return rtype.max_speed / (1.0 + abs(curvature) * rtype.track_width / 2.0)


def joint_speed_limit(rtype: RobotType, k_before: float, k_after: float) -> float:
    """Top speed (m/s) at which a curvature jump from ``k_before`` to ``k_after`` is followable.

    The jump changes the wheel speeds stepwise by ``v |dk| b/2``; the motor follows a step of
    ``max_wheel_acceleration * CONTROL_PERIOD`` (at the rim) within one control period.
    """
    dk = abs(k_after - k_before)
    if dk <= 1e-9:
        return math.inf
    return rtype.max_acceleration * CONTROL_PERIOD / (dk * rtype.track_width / 2.0)


@dataclass(frozen=True, slots=True)
class Cell:
    """A stretch [begin, end] of a phase (local s, m) with its speed limit and acceleration bound.

    A cell with ``begin == end`` is the speed cap at a curvature jump (no acceleration bound of
    its own: ``accel`` is infinite).
    """

    begin: float
    end: float
    #: The speed limit of the cell's worst point (m/s).
    limit: float
    #: The bound on |path acceleration| (m/s^2) that keeps both wheels within the motor's limit
    #: at the cell's speed limit.
    accel: float
    #: ``1 + |k|_max b/2``: how much faster than the path the outer wheel turns.
    wheel_factor: float
    #: ``|sigma| b/2``: what the curvature change asks of a wheel per (m/s)^2.
    load: float

    def capped(self, vmax: float) -> Cell:
        """The same cell with its limit lowered to ``vmax``."""
        return Cell(self.begin, self.end, min(self.limit, vmax), self.accel, self.wheel_factor, self.load)


@dataclass(frozen=True, slots=True)
class Phase:
    """One gear phase of a path with its limits (m/s, m/s^2)."""

    s0: float
    length: float
    cells: tuple[Cell, ...]
    #: The lowest wheel limit on the phase (what a held speed may be everywhere).
    top: float
    #: The lowest acceleration bound on the phase (what holds everywhere on it).
    accel: float
    #: The wheels' acceleration limit (m/s^2 at the rim).
    motor: float

    def cap_over(self, sa: float, sb: float) -> float:
        """The lowest speed limit of the phase's cells on [sa, sb] (m/s)."""
        caps = [c.limit for c in self.cells if c.begin <= sb + 1e-9 and c.end >= sa - 1e-9]
        return min(caps) if caps else self.top

    @property
    def highest(self) -> float:
        """The highest speed limit anywhere on the phase (m/s)."""
        return max(c.limit for c in self.cells)


def _gear_groups(path: Path) -> list[list[PathPiece]]:
    """The path's pieces of positive length, grouped into runs of one gear."""
    groups: list[list[PathPiece]] = []
    for piece in path.pieces:
        if piece.length <= 0.0:
            continue
        if groups and groups[-1][-1].gear == piece.gear:
            groups[-1].append(piece)
        else:
            groups.append([piece])
    return groups


def _piece_cells(piece: PathPiece, s: float, rtype: RobotType) -> list[Cell]:
    """The cells of one piece starting at local s.

    Each cell carries the speed limit of its worst point and the path acceleration that keeps
    both wheels within the motor's limit there: ``|a| (1 + |k| b/2) + v^2 |sigma| b/2 <= A``
    with v at the cell's limit, so ``(A - lim^2 |sigma| b/2) / (1 + |k|_max b/2)``.
    """
    half_b = rtype.track_width / 2.0
    amax = rtype.max_acceleration
    if piece.k_start == piece.k_end:
        k = abs(piece.k_start)
        kf = 1.0 + k * half_b
        return [Cell(s, s + piece.length, wheel_speed_limit(rtype, k), amax / kf, kf, 0.0)]
    sigma = abs(piece.k_end - piece.k_start) / piece.length
    # The curvature change alone asks v^2 sigma b/2 of a wheel: keep it within SIGMA_SHARE of
    # the motor's acceleration so the rest is left for the profile.
    load = sigma * half_b
    sigma_cap = math.sqrt(SIGMA_SHARE * amax / load) if load > 0 else math.inf
    cell = min(_CELL, max(_CELL_MIN, _CELL_DK / sigma)) if sigma > 0 else _CELL
    m = max(1, math.ceil(piece.length / cell))
    edges = np.linspace(0.0, piece.length, m + 1)
    ks = piece.curvature_at(edges)
    cells: list[Cell] = []
    for c in range(m):
        # |k| is linear on a cell, so its worst value is at one end.
        worst = max(abs(float(ks[c])), abs(float(ks[c + 1])))
        lim = min(wheel_speed_limit(rtype, worst), sigma_cap)
        kf = 1.0 + worst * half_b
        cells.append(Cell(s + float(edges[c]), s + float(edges[c + 1]), lim, (amax - lim * lim * load) / kf, kf, load))
    return cells


def gear_phases(path: Path, rtype: RobotType) -> list[Phase]:
    """Split the path into gear phases with their speed-limit cells and acceleration bounds."""
    out: list[Phase] = []
    s0 = 0.0
    for group in _gear_groups(path):
        cells: list[Cell] = []
        s = 0.0
        for i, piece in enumerate(group):
            if i > 0:
                cap = joint_speed_limit(rtype, group[i - 1].k_end, piece.k_start)
                if math.isfinite(cap):
                    cells.append(Cell(s, s, cap, math.inf, 1.0, 0.0))
            cells.extend(_piece_cells(piece, s, rtype))
            s += piece.length
        top = min(c.limit for c in cells)
        out.append(Phase(s0, s, tuple(cells), top, min(c.accel for c in cells), rtype.max_acceleration))
        s0 += s
    return out


def run_min(values: FloatArray, cap: float) -> FloatArray:
    """Running minimum of ``values``, none above ``cap``."""
    return np.asarray(np.minimum.accumulate(np.minimum(values, cap)), dtype=np.float64)


class LimitCurve:
    """A phase's velocity limit curve on a grid of arc length, for planning and checking.

    ``lim`` is the speed limit at each grid point, ``acc`` the acceleration bound there (finite
    everywhere: at a curvature jump's cap it is never binding), ``wheel_factor`` and ``load``
    the worst ``1 + |k| b/2`` and ``|sigma| b/2`` there.  Between the cells' edges the limit is
    piecewise constant (``segment_limit``), which is what samples are checked against.
    """

    def __init__(self, phase: Phase, vmax: float) -> None:
        self.length = phase.length
        self.motor = phase.motor
        #: The lowest acceleration bound of the phase: holds everywhere on it.
        self.uniform_accel = phase.accel
        self.cells = [c.capped(vmax) for c in phase.cells]
        n = max(50, min(20000, math.ceil(self.length / _GRID)))
        edges = sorted({0.0, self.length, *(c.begin for c in self.cells), *(c.end for c in self.cells)})
        self.grid = np.unique(np.concatenate([np.linspace(0.0, self.length, n + 1), np.array(edges)]))
        self.lim = np.full(self.grid.shape, np.inf)
        acc = np.full(self.grid.shape, np.inf)
        self.wheel_factor = np.ones(self.grid.shape)
        self.load = np.zeros(self.grid.shape)
        for c in self.cells:
            inside = (self.grid >= c.begin - 1e-12) & (self.grid <= c.end + 1e-12)
            self.lim[inside] = np.minimum(self.lim[inside], c.limit)
            acc[inside] = np.minimum(acc[inside], c.accel)
            self.wheel_factor[inside] = np.maximum(self.wheel_factor[inside], c.wheel_factor)
            self.load[inside] = np.maximum(self.load[inside], c.load)
        self.acc = np.minimum(acc, self._never_binding)
        # The limit between the cells' edges, piecewise constant (for sample checks).
        self.edges = np.array(edges)
        mids = 0.5 * (self.edges[:-1] + self.edges[1:])
        self.segment_limit = np.full(mids.shape, np.inf)
        for c in self.cells:
            if c.end > c.begin:
                inside = (mids > c.begin) & (mids < c.end)
                self.segment_limit[inside] = np.minimum(self.segment_limit[inside], c.limit)

    @property
    def _never_binding(self) -> float:
        """A finite acceleration bound above every real one (for the joint caps' points)."""
        return 2.0 * self.uniform_accel + 1.0

    @property
    def distinct_limits(self) -> int:
        """How many different speed limits the cells have (1: a line or an arc)."""
        return len({c.limit for c in self.cells})

    def accel_profile(self, local: bool) -> FloatArray:
        """The acceleration bound at each grid point: local, or the phase's lowest everywhere."""
        return self.acc if local else np.full(self.grid.shape, self.uniform_accel)

    def strictly_between(self, sa: float, sb: float) -> np.ndarray[tuple[int], np.dtype[np.bool_]]:
        """Mask of the grid points strictly inside (sa, sb)."""
        return np.asarray((self.grid > sa + 1e-12) & (self.grid < sb - 1e-12))

    def lowest_between(self, sa: float, sb: float, default: float) -> float:
        """The lowest limit at grid points strictly inside (sa, sb), else ``default``."""
        inner = self.strictly_between(sa, sb)
        return float(np.min(self.lim[inner])) if inner.any() else default

    def local_accel(self, sa: float, sb: float, vtop: float, local: bool) -> float:
        """The path acceleration that keeps both wheels within the motor's limit on [sa, sb].

        At speeds up to ``vtop`` (at most each point's limit) the curvature change asks
        v^2 |sigma| b/2 of a wheel, so the bound is (A - v^2 |sigma| b/2) / (1 + |k| b/2).
        Without ``local`` it is the phase's lowest bound.
        """
        span = (self.grid >= sa - 1e-12) & (self.grid <= sb + 1e-12)
        if not span.any() or not local:
            return self.uniform_accel
        if not math.isfinite(vtop):
            return float(np.min(self.acc[span]))
        v = np.minimum(self.lim[span], vtop)
        bound = (self.motor - v * v * self.load[span]) / self.wheel_factor[span]
        return float(np.min(np.minimum(bound, self._never_binding)))

    def crosses(self, pieces: Sequence[JerkPiece], va: float, sa: float, sb: float) -> bool:
        """Whether the pieces (from sa at va) exceed the limit: at grid points and 1 ms samples."""
        ss, vs = sample_pieces(pieces, va)
        between = self.strictly_between(sa, sb)
        if np.any(np.interp(self.grid[between] - sa, ss, vs) > self.lim[between] * (1.0 + CROSS_MARGIN)):
            return True
        where = np.clip(np.searchsorted(self.edges, sa + ss, side="right") - 1, 0, len(self.segment_limit) - 1)
        return bool(np.any(vs > self.segment_limit[where] * (1.0 + CROSS_MARGIN)))
