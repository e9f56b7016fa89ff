"""Geometric paths: sequences of pieces whose curvature is linear in arc length.

A piece with k_start == k_end is a line (k = 0) or a circular arc; otherwise it is a clothoid.
Every path generator (Dubins / Reeds-Shepp, the CasADi continuous-curvature fit, the exact
instructions) emits this one type, so profiling, scheduling and verification never care where
a path came from.

Conventions: arc length ``s`` runs from 0 to ``length`` and counts distance travelled whatever the
gear; curvature ``k`` (1/m) is positive with the turning centre on the robot's right; the heading
rate is ``dh/ds = gear * k`` (compass radians, clockwise positive).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ccr.ir.core import Gear, Pose

FloatArray = npt.NDArray[np.float64]

# Gauss-Legendre nodes and weights on [0, 1], for integrating clothoid pieces.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(6)
_GL_X = (_GL_X + 1.0) / 2.0
_GL_W = _GL_W / 2.0
#: Clothoid pieces are integrated in cells no longer than this (m): with 6 Gauss points the
#: position error per cell is far below a micrometre for any curvature a robot can drive.
_CELL = 0.05


@dataclass(frozen=True, slots=True)
class PathPiece:
    """A piece driven in one gear with curvature going linearly from k_start to k_end."""

    gear: Gear
    length: float
    k_start: float
    k_end: float

    def curvature_at(self, u: FloatArray) -> FloatArray:
        """Curvature at arc length ``u`` (0..length) into the piece."""
        if self.length <= 0.0:
            return np.full_like(u, self.k_start)
        return self.k_start + (self.k_end - self.k_start) * (u / self.length)

    def heading_offset(self, u: FloatArray) -> FloatArray:
        """Heading change (radians) after ``u`` metres of the piece."""
        if self.length <= 0.0:
            return np.zeros_like(u)
        dk = (self.k_end - self.k_start) / self.length
        return float(self.gear) * (self.k_start * u + 0.5 * dk * u * u)


@dataclass(frozen=True, slots=True)
class PathSample:
    """Arrays along a path: position (m), heading (compass degrees, unwrapped), curvature, gear."""

    s: FloatArray
    x: FloatArray
    y: FloatArray
    heading: FloatArray
    curvature: FloatArray
    gear: FloatArray


@dataclass(frozen=True, slots=True)
class Path:
    """A path from ``start`` made of ``pieces``; the end pose is where exact integration puts it."""

    start: Pose
    pieces: tuple[PathPiece, ...]

    @property
    def length(self) -> float:
        """Total distance travelled (m)."""
        return float(sum(p.length for p in self.pieces))

    @property
    def gears(self) -> tuple[Gear, ...]:
        """Gear of each piece."""
        return tuple(p.gear for p in self.pieces)

    def phases(self) -> list[tuple[float, float, Gear]]:
        """Maximal runs of one gear as (s_begin, s_end, gear): the robot stops between them."""
        out: list[tuple[float, float, Gear]] = []
        s = 0.0
        for piece in self.pieces:
            if piece.length <= 0.0:
                continue
            if out and out[-1][2] == piece.gear:
                out[-1] = (out[-1][0], s + piece.length, piece.gear)
            else:
                out.append((s, s + piece.length, piece.gear))
            s += piece.length
        return out

    def end_pose(self) -> Pose:
        """The pose after the whole path (heading unwrapped: turning 360 adds 360)."""
        smp = self.sample(np.array([self.length]))
        return Pose(float(smp.x[0]), float(smp.y[0]), float(smp.heading[0]))

    def sample(self, s: FloatArray) -> PathSample:
        """Evaluate the path at arc lengths ``s`` (clipped to [0, length])."""
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length)
        n = s.shape[0]
        x = np.empty(n)
        y = np.empty(n)
        h = np.empty(n)
        k = np.empty(n)
        g = np.empty(n)
        px, py, ph = self.start.x, self.start.y, math.radians(self.start.heading)
        s0 = 0.0
        pieces = [p for p in self.pieces if p.length > 0.0]
        if not pieces:
            x[:] = px
            y[:] = py
            h[:] = ph
            k[:] = self.pieces[0].k_start if self.pieces else 0.0
            g[:] = self.pieces[0].gear if self.pieces else 1.0
        for i, piece in enumerate(pieces):
            last = i == len(pieces) - 1
            s1 = s0 + piece.length
            mask = (s >= s0) & ((s <= s1) if last else (s < s1))
            if mask.any():
                u = s[mask] - s0
                qx, qy, qh = _integrate_piece(piece, px, py, ph, u)
                x[mask], y[mask], h[mask] = qx, qy, qh
                k[mask] = piece.curvature_at(u)
                g[mask] = piece.gear
            ex, ey, eh = _integrate_piece(piece, px, py, ph, np.array([piece.length]))
            px, py, ph = float(ex[0]), float(ey[0]), float(eh[0])
            s0 = s1
        return PathSample(s, x, y, np.degrees(h), k, g)


def _integrate_piece(
    piece: PathPiece, x0: float, y0: float, h0: float, u: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Pose after ``u`` metres of ``piece`` from (x0, y0, h0 radians): closed form where one exists."""
    g = float(piece.gear)
    h = h0 + piece.heading_offset(u)
    if piece.k_start == piece.k_end:
        # dx/ds = g sin h, dh/ds = g k  =>  x = x0 + (cos h0 - cos h) / k, likewise for y, written
        # as chord * sinc so that it stays exact as k -> 0 (the quotient form loses all precision
        # for |k| ~ 1e-12, which a fit's near-zero curvature can produce).
        half = 0.5 * (h - h0)
        chord = g * u * np.sinc(half / math.pi)
        mid = h0 + half
        return x0 + chord * np.sin(mid), y0 + chord * np.cos(mid), h
    # Clothoid: cumulative Gauss-Legendre over cells, then the remainder of each query's cell.
    n_cells = max(1, math.ceil(piece.length / _CELL))
    edges = np.linspace(0.0, piece.length, n_cells + 1)
    width = np.diff(edges)
    nodes = edges[:-1, None] + width[:, None] * _GL_X[None, :]
    hn = h0 + piece.heading_offset(nodes)
    cx = np.concatenate([[0.0], np.cumsum((np.sin(hn) @ _GL_W) * width)])
    cy = np.concatenate([[0.0], np.cumsum((np.cos(hn) @ _GL_W) * width)])
    cell = np.clip(np.searchsorted(edges, u, side="right") - 1, 0, n_cells - 1)
    rest = u - edges[cell]
    qn = edges[cell][:, None] + rest[:, None] * _GL_X[None, :]
    hq = h0 + piece.heading_offset(qn)
    rx = (np.sin(hq) @ _GL_W) * rest
    ry = (np.cos(hq) @ _GL_W) * rest
    return x0 + g * (cx[cell] + rx), y0 + g * (cy[cell] + ry), h
