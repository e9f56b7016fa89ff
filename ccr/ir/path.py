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
from collections.abc import Sequence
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


def _clip_like_sample(s: FloatArray, length: FloatArray) -> FloatArray:
    """``s`` clipped to ``[0, length[i]]`` exactly as :meth:`Path.sample`'s ``np.clip`` with scalar
    bounds does: a value inside (``-0.0`` included) is kept as it is.  ``np.clip`` with an array of
    bounds turns ``-0.0`` into ``0.0``, which a signed zero downstream would show."""
    out: FloatArray = np.array(s, dtype=np.float64, copy=True)
    below = s < 0.0
    out[below] = 0.0
    above = s > length
    out[above] = length[above]
    return out


class PathTable:
    """Many paths flattened into arrays, evaluated together: ``pose(path, s)`` gives the pose of
    path ``path[i]`` at arc length ``s[i]`` for every ``i`` in one numpy pass.

    Verification evaluates a robot's whole show (hundreds of paths) at a few times each; one
    :meth:`Path.sample` call per path costs far more in Python than in arithmetic.  Lines and
    arcs are evaluated elementwise with exactly the operations of :func:`_integrate_piece`, and
    clothoid pieces by :func:`_integrate_piece` itself, from the same piece start poses, so every
    result equals :meth:`Path.sample` bit for bit (``tests/ir/test_path.py`` checks it).
    """

    def __init__(self, paths: Sequence[Path]) -> None:
        self.paths = tuple(paths)
        self.length = np.array([p.length for p in self.paths], dtype=np.float64)
        pieces: list[PathPiece | None] = []  # None: a path with no piece of positive length
        first: list[int] = []
        count: list[int] = []
        s0: list[float] = []
        for path in self.paths:
            first.append(len(pieces))
            live = [p for p in path.pieces if p.length > 0.0]
            count.append(max(len(live), 1))
            if not live:
                pieces.append(None)
                s0.append(0.0)
            start = 0.0
            for piece in live:
                pieces.append(piece)
                s0.append(start)
                start = start + piece.length
        self.first = np.array(first, dtype=np.intp)
        self.count = np.array(count, dtype=np.intp)
        self.pieces = tuple(pieces)
        n = len(pieces)
        self.s0 = np.array(s0, dtype=np.float64)
        self.gear = np.array([1.0 if p is None else float(p.gear) for p in pieces], dtype=np.float64)
        self.k = np.array([0.0 if p is None else p.k_start for p in pieces], dtype=np.float64)
        self.clothoid = np.array([p is not None and p.k_start != p.k_end for p in pieces], dtype=bool)
        # Lines and arcs only (a clothoid goes through _integrate_piece): dk is (k - k) / length.
        self.dk = np.array(
            [0.0 if p is None or p.k_start != p.k_end else (p.k_end - p.k_start) / p.length for p in pieces],
            dtype=np.float64,
        )
        self.still = np.array([p is None for p in pieces], dtype=bool)
        self.piece_length = np.array([0.0 if p is None else p.length for p in pieces], dtype=np.float64)
        self.k_end = np.array([0.0 if p is None else p.k_end for p in pieces], dtype=np.float64)
        # What Path.sample reports along a path with no piece of positive length: its first
        # piece's curvature and gear (or 0 and forwards for a path without pieces).
        self.still_k = np.array([p.pieces[0].k_start if p.pieces else 0.0 for p in self.paths], dtype=np.float64)
        self.still_gear = np.array([float(p.pieces[0].gear) if p.pieces else 1.0 for p in self.paths], dtype=np.float64)
        # Start pose of every piece, chained piece by piece as Path.sample does, all paths at once.
        self.x0 = np.empty(n)
        self.y0 = np.empty(n)
        self.h0 = np.empty(n)
        idx = self.first.copy()
        self.x0[idx] = [p.start.x for p in self.paths]
        self.y0[idx] = [p.start.y for p in self.paths]
        self.h0[idx] = [math.radians(p.start.heading) for p in self.paths]
        for step in range(1, int(self.count.max(initial=0))):
            go = self.count > step
            prev = idx[go] + step - 1
            ex, ey, eh = self._integrate(prev, self.length_of(prev))
            self.x0[prev + 1], self.y0[prev + 1], self.h0[prev + 1] = ex, ey, eh

    def length_of(self, piece: npt.NDArray[np.intp]) -> FloatArray:
        """Lengths of the pieces at flat indices ``piece``."""
        return np.array([self.pieces[i].length for i in piece.tolist()], dtype=np.float64)

    def _integrate(self, piece: npt.NDArray[np.intp], u: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Pose (x, y, heading radians) after ``u[i]`` metres of flat piece ``piece[i]``."""
        x0, y0, h0 = self.x0[piece], self.y0[piece], self.h0[piece]
        g = self.gear[piece]
        # _integrate_piece's closed form, elementwise: heading_offset, then chord * sinc.
        h = h0 + g * (self.k[piece] * u + 0.5 * self.dk[piece] * u * u)
        half = 0.5 * (h - h0)
        chord = g * u * np.sinc(half / math.pi)
        mid = h0 + half
        x = x0 + chord * np.sin(mid)
        y = y0 + chord * np.cos(mid)
        still = self.still[piece]
        if still.any():
            x[still], y[still], h[still] = x0[still], y0[still], h0[still]
        curved = np.flatnonzero(self.clothoid[piece])
        if curved.size:
            for p in np.unique(piece[curved]).tolist():
                sel = curved[piece[curved] == p]
                clothoid = self.pieces[p]
                assert clothoid is not None
                qx, qy, qh = _integrate_piece(clothoid, float(self.x0[p]), float(self.y0[p]), float(self.h0[p]), u[sel])
                x[sel], y[sel], h[sel] = qx, qy, qh
        return x, y, h

    def pose(self, path: npt.NDArray[np.intp], s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(x, y, heading in compass degrees) of path ``path[i]`` at arc length ``s[i]`` (clipped
        to the path), equal to ``Path.sample`` of that path."""
        x, y, h, _ = self._pose_and_piece(path, s)
        return x, y, h

    def sample(self, path: npt.NDArray[np.intp], s: FloatArray) -> PathSample:
        """``paths[path[i]].sample(s[i])`` for every ``i``, curvature and gear included, bit for
        bit (the schedule samples a robot's whole show with one call instead of one per path)."""
        clipped = _clip_like_sample(np.asarray(s, dtype=np.float64), self.length[path])
        x, y, h, piece = self._pose_and_piece(path, clipped)
        u = clipped - self.s0[piece]
        k_start = self.k[piece]
        # PathPiece.curvature_at's arithmetic, elementwise (it keeps the sign of a zero the same way).
        with np.errstate(invalid="ignore", divide="ignore"):
            curvature = k_start + (self.k_end[piece] - k_start) * (u / self.piece_length[piece])
        gear = self.gear[piece].copy()
        still = self.still[piece]
        if still.any():
            curvature[still] = self.still_k[path[still]]
            gear[still] = self.still_gear[path[still]]
        return PathSample(clipped, x, y, h, curvature, gear)

    def _pose_and_piece(
        self, path: npt.NDArray[np.intp], s: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray, npt.NDArray[np.intp]]:
        s = _clip_like_sample(np.asarray(s, dtype=np.float64), self.length[path])
        first = self.first[path]
        count = self.count[path]
        piece = first.copy()
        # The last piece whose start the arc length has reached (Path.sample's masks).
        for step in range(1, int(count.max(initial=0))):
            later = count > step
            reached = np.zeros(piece.shape, dtype=bool)
            reached[later] = s[later] >= self.s0[first[later] + step]
            piece[reached] = first[reached] + step
        x, y, h = self._integrate(piece, s - self.s0[piece])
        return x, y, np.degrees(h), piece

    def end_poses(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Every path's :meth:`Path.end_pose` as arrays (x, y, heading degrees)."""
        return self.pose(np.arange(len(self.paths), dtype=np.intp), self.length.copy())
