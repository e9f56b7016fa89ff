"""The plan's own geometry as the timing analysis asks about it: exact boxes over planned
windows and the contacts at equal planned times, which are the geometric checker's business.

``touch`` runs the geometric checker's own episode search on the window asked about (exact
footprint distances with its motion bound; :class:`~ccr.verify.episodes.PairTouch` is the yes or
no of :func:`~ccr.verify.episodes.pair_episodes`), so timing leaves out exactly the contacts that
geometry reports as ``collision``.
"""

from __future__ import annotations

import math

import numpy as np

from ccr.schedule import Plan
from ccr.verify.episodes import PairTouch
from ccr.verify.footprint import FloatArray
from ccr.verify.motion import RobotMotion, plan_grid

__all__ = ["BoxCorners", "HalvingBoxes", "NominalGeometry", "box_corners", "separation"]

#: Halvings kept by :meth:`NominalGeometry.halving_boxes` (least recently used dropped first).
_HALVINGS_KEPT = 16


class NominalGeometry:
    """Exact footprints on demand, and the nominal contacts of robot pairs (checked only on the
    windows asked about, not the whole show a second time)."""

    def __init__(self, plan: Plan, clearance: float) -> None:
        self.plan = plan
        self.clearance = clearance
        self.grid = plan_grid(plan)
        self._motions: dict[str, RobotMotion] = {}
        self._touches: dict[tuple[str, str], PairTouch] = {}
        self._halvings: dict[tuple[str, float, float, bool, float], HalvingBoxes] = {}

    def motion(self, robot: str) -> RobotMotion:
        """The geometric checker's view of one robot (built once)."""
        m = self._motions.get(robot)
        if m is None:
            m = self._motions[robot] = RobotMotion(self.plan.robot(robot), self.grid, self.clearance)
        return m

    def touch(self, a: str, b: str, t0: float, t1: float) -> bool:
        """Do ``a`` and ``b`` come closer than the clearance at some equal planned time in [t0, t1]?"""
        grid = self.grid
        n = grid.size
        if n < 2:
            return False
        s0 = max(0, int(np.searchsorted(grid, t0, side="right")) - 1)
        s1 = min(n - 1, int(np.searchsorted(grid, min(t1, float(grid[-1])), side="left")))
        s1 = max(s1, min(s0 + 1, n - 1))
        # One PairTouch per robot pair: the same answers as ``pair_touch``, the distances at the
        # samples computed once for the many short windows asked about.
        pt = self._touches.get((a, b))
        if pt is None:
            pt = self._touches[(a, b)] = PairTouch(self.motion(a), self.motion(b), self.clearance)
        return pt(s0, s1)

    def box(self, robot: str, t0: float, t1: float, moving: bool) -> FloatArray:
        """An oriented box (1, 4, 2) holding the robot's inflated footprint over [t0, t1].

        Sampled at both ends and the middle; the motion bound of the geometric checker between
        samples, halved, covers the poses in between (a point that moves at most ``d`` stays
        within ``d / 2`` of one of the two end points).
        """
        m = self.motion(robot)
        times = np.array([t0, 0.5 * (t0 + t1), t1]) if moving and t1 > t0 else np.array([t0])
        c = m.corners_at(times, self.clearance / 2.0)
        margin = 0.5 * float(m.delta_between(times[:-1], times[1:]).max()) if times.size > 1 else 0.0
        return _box_around(c, margin)

    def halving_boxes(self, robot: str, t0: float, t1: float, moving: bool, resolution: float) -> HalvingBoxes:
        """:meth:`box` over [t0, t1] and every interval that halving it yields down to
        ``resolution``, from one evaluation of the plan for them all (see :class:`HalvingBoxes`).

        The last few are kept: a cell's near misses with the other robot's neighbouring cells
        come one after another.
        """
        key = (robot, t0, t1, moving, resolution)
        got = self._halvings.pop(key, None)
        if got is None:
            got = HalvingBoxes(self, robot, t0, t1, moving, resolution)
            if len(self._halvings) >= _HALVINGS_KEPT:
                del self._halvings[next(iter(self._halvings))]
        self._halvings[key] = got
        return got


def _box_around(c: FloatArray, margin: float) -> FloatArray:
    """The box of :meth:`NominalGeometry.box` around corners ``c`` (k, 4, 2) grown by ``margin``:
    aligned with the middle footprint."""
    mid = c[c.shape[0] // 2]
    u = mid[0] - mid[1]
    u = u / max(float(np.linalg.norm(u)), 1e-12)
    v = np.array([u[1], -u[0]])
    pu = c.reshape(-1, 2) @ u
    pv = c.reshape(-1, 2) @ v
    u0, u1 = pu.min() - margin, pu.max() + margin
    v0, v1 = pv.min() - margin, pv.max() + margin
    pts = [(u1, v0), (u0, v0), (u0, v1), (u1, v1)]
    return np.array([[[cu * u[0] + cv * v[0], cu * u[1] + cv * v[1]] for cu, cv in pts]])


#: A box as the near-miss search tests it, as 16 floats: its four corners ``x, y``; its two unit
#: edge normals ``nx, ny``; the extent ``lowest, highest`` of its own corners' projections on
#: each of those normals.
BoxCorners = tuple[float, ...]


def box_corners(box: FloatArray) -> BoxCorners:
    """Corners (as floats) and edge normals of a box (1, 4, 2), as ``rect_separation`` computes
    them: each edge turned a quarter left and divided by its length (kept when zero); and the
    box's extent along each normal (projections ``nx * x + ny * y``, as :func:`separation`'s)."""
    c = [(float(x), float(y)) for x, y in box[0].tolist()]
    normals: list[float] = []
    extents: list[float] = []
    for i in (0, 1):
        nx, ny = -(c[i + 1][1] - c[i][1]), c[i + 1][0] - c[i][0]
        norm = math.sqrt(nx * nx + ny * ny)
        if not norm > 0.0:
            norm = 1.0
        nx, ny = nx / norm, ny / norm
        normals += (nx, ny)
        proj = [nx * x + ny * y for x, y in c]
        extents += (min(proj), max(proj))
    return (*(v for xy in c for v in xy), *normals, *extents)


def separation(a: BoxCorners, b: BoxCorners) -> float:
    """:func:`~ccr.verify.footprint.rect_separation` of one pair of boxes, in plain floats.

    The same operations in the same order (projections ``nx * x + ny * y``, then the largest gap
    over the four normals), so the same number to the last bit (``tests/verify/test_near_miss.py``
    checks it) at a fraction of the cost of numpy calls on arrays of one pair: the near-miss
    search tests one pair at a time.  A box's projections on its own normals are its extents,
    computed once per box; only the other box's corners are projected here.
    """
    ax0, ay0, ax1, ay1, ax2, ay2, ax3, ay3, anx0, any0, anx1, any1, alo0, ahi0, alo1, ahi1 = a
    bx0, by0, bx1, by1, bx2, by2, bx3, by3, bnx0, bny0, bnx1, bny1, blo0, bhi0, blo1, bhi1 = b
    best = -math.inf
    for nx, ny, lo, hi in ((anx0, any0, alo0, ahi0), (anx1, any1, alo1, ahi1)):
        p0, p1, p2, p3 = nx * bx0 + ny * by0, nx * bx1 + ny * by1, nx * bx2 + ny * by2, nx * bx3 + ny * by3
        best = max(best, min(p0, p1, p2, p3) - hi, lo - max(p0, p1, p2, p3))
    for nx, ny, lo, hi in ((bnx0, bny0, blo0, bhi0), (bnx1, bny1, blo1, bhi1)):
        p0, p1, p2, p3 = nx * ax0 + ny * ay0, nx * ax1 + ny * ay1, nx * ax2 + ny * ay2, nx * ax3 + ny * ay3
        best = max(best, lo - max(p0, p1, p2, p3), min(p0, p1, p2, p3) - hi)
    return best


def _boxes_around(c: FloatArray, margin: FloatArray) -> FloatArray:
    """:func:`_box_around` of many boxes at once: corners ``c`` (k, 3, 4, 2), margins (k,).

    The same bits as one call per box: the dot products are numpy's own (``np.linalg.norm``'s
    ``dot`` and the ``@`` of corners and axis, which BLAS may fuse) through stacked ``matmul``,
    which runs the same kernel on each box; the rest is elementwise.
    ``tests/verify/test_near_miss.py`` checks it against :func:`_box_around`.
    """
    k = c.shape[0]
    mid = c[:, c.shape[1] // 2]
    u = mid[:, 0] - mid[:, 1]
    sq = np.matmul(u[:, None, :], u[:, :, None])[:, 0, 0]
    u = u / np.maximum(np.sqrt(sq), 1e-12)[:, None]
    v = np.stack([u[:, 1], -u[:, 0]], -1)
    flat = np.ascontiguousarray(c).reshape(k, -1, 2)
    pu = np.matmul(flat, np.ascontiguousarray(u)[:, :, None])[:, :, 0]
    pv = np.matmul(flat, v[:, :, None])[:, :, 0]
    u0, u1 = pu.min(axis=1) - margin, pu.max(axis=1) + margin
    v0, v1 = pv.min(axis=1) - margin, pv.max(axis=1) + margin
    cu = np.stack([u1, u0, u0, u1], -1)
    cv = np.stack([v0, v0, v1, v1], -1)
    return np.stack([cu * u[:, 0:1] + cv * v[:, 0:1], cu * u[:, 1:2] + cv * v[:, 1:2]], -1)


def _shapes(boxes: FloatArray) -> list[BoxCorners]:
    """:func:`box_corners` of many boxes (k, 4, 2) at once (elementwise: the same bits)."""
    d = boxes[:, 1:3] - boxes[:, 0:2]  # edges 0-1 and 1-2
    nx, ny = -d[..., 1], d[..., 0]
    norm = np.sqrt(nx * nx + ny * ny)
    norm = np.where(norm > 0.0, norm, 1.0)
    nx, ny = nx / norm, ny / norm
    proj = nx[:, :, None] * boxes[:, None, :, 0] + ny[:, :, None] * boxes[:, None, :, 1]  # (k, 2, 4)
    k = boxes.shape[0]
    flat = np.concatenate(
        [
            boxes.reshape(k, 8),
            np.stack([nx, ny], -1).reshape(k, 4),
            np.stack([proj.min(axis=2), proj.max(axis=2)], -1).reshape(k, 4),
        ],
        axis=1,
    )
    return list(map(tuple, flat.tolist()))


class HalvingBoxes:
    """The boxes of :meth:`NominalGeometry.box` for an interval and its halvings.

    The near-miss search bisects a cell's planned interval (``mid = (t0 + t1) / 2``, as here)
    down to its resolution and asks for the box of each piece it keeps.  Evaluating the plan
    costs the same for three times as for a hundred, so the footprints at every time the halving
    can reach, the motion bounds of every half, and the boxes of all of them are computed at
    once, exactly as :meth:`NominalGeometry.box` builds each (the plan's evaluation is
    elementwise: a time's footprint does not depend on the other times evaluated with it).
    """

    def __init__(
        self, geo: NominalGeometry, robot: str, t0: float, t1: float, moving: bool, resolution: float
    ) -> None:
        self.moving = moving
        m = geo.motion(robot)
        half_clear = geo.clearance / 2.0
        if not (moving and t1 > t0):
            fixed = _box_around(m.corners_at(np.array([t0]), half_clear), 0.0)
            self._fixed: BoxCorners | None = box_corners(fixed)
            return
        self._fixed = None
        # The halving tree level by level, in arrays: the same midpoints ``0.5 * (x0 + x1)`` and
        # the same stop ``x1 - x0 > resolution`` as the search's own floats, to the bit.
        x0s, x1s = [np.array([t0])], [np.array([t1])]
        while True:
            split = x1s[-1] - x0s[-1] > resolution
            if not split.any():
                break
            lo, hi = x0s[-1][split], x1s[-1][split]
            mid = 0.5 * (lo + hi)
            x0s.append(np.concatenate([lo, mid]))
            x1s.append(np.concatenate([mid, hi]))
        x0, x1 = np.concatenate(x0s), np.concatenate(x1s)
        xm = 0.5 * (x0 + x1)
        times = np.unique(np.concatenate([x0, xm, x1]))
        # The corners and the distances travelled from one segment lookup and one progress
        # evaluation (bit for bit ``corners_at`` and ``arc_at``).
        corners, arc = m.corners_and_arc(times, half_clear)
        # Both halves' motion bounds at once (``delta_between``, from the distances travelled at
        # the times already listed: one evaluation, elementwise); a margin is half the larger.
        i0, im, i1 = np.searchsorted(times, x0), np.searchsorted(times, xm), np.searchsorted(times, x1)
        ta, tb = np.concatenate([x0, xm]), np.concatenate([xm, x1])
        bounds = m._bound(ta, tb, arc[np.concatenate([i0, im])], arc[np.concatenate([im, i1])])
        n = x0.size
        margins = 0.5 * np.maximum(bounds[:n], bounds[n:])
        boxes = _boxes_around(corners[np.stack([i0, im, i1], 1)], margins)
        self._boxes = dict(zip(zip(x0.tolist(), x1.tolist(), strict=True), _shapes(boxes), strict=True))

    def box(self, t0: float, t1: float) -> BoxCorners:
        """The box over [t0, t1], an interval of the halving (or any interval for a robot that
        stands still: its box is the pose at the start), ready for :func:`separation`."""
        if self._fixed is not None:
            return self._fixed
        return self._boxes[(t0, t1)]
