"""Robot footprints as oriented rectangles, vectorised over many poses.

Shared by geometric verification (``ccr.verify.geometry``) and timing verification: every
function takes arrays of poses (``x``, ``y`` in metres, ``heading`` in compass degrees: north = 0
= +y, east = 90 = +x, clockwise positive) and returns one result per pose.  The footprint is the
rectangle of :class:`~ccr.ir.Footprint`: ``length`` along the heading, ``width`` across
it, its centre ``offset`` metres ahead of the tracked point.  ``clearance`` (m) inflates the
rectangle by that much on every side (square corners, so it contains the rounded inflation).

The API is stable: other verification modules import it.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from ccr.ir import RobotType

FloatArray = npt.NDArray[np.float64]

__all__ = [
    "footprint_corners",
    "footprint_extent",
    "footprint_radius",
    "rect_separation",
    "rect_signed_distance",
]

# Corner signs (along, across) in counter-clockwise order in the (x, y) plane for heading 0:
# front-left, back-left, back-right, front-right.
_ALONG = np.array([1.0, -1.0, -1.0, 1.0])
_ACROSS = np.array([-1.0, -1.0, 1.0, 1.0])


def _axes(heading: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Unit forward (fx, fy) and unit right (rx, ry) vectors for compass headings."""
    h = np.radians(np.asarray(heading, dtype=np.float64))
    s, c = np.sin(h), np.cos(h)
    return s, c, c, -s


_Frame = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, float, float]


def _frame(rtype: RobotType, x: FloatArray, y: FloatArray, heading: FloatArray, clearance: float) -> _Frame:
    """What :func:`footprint_corners` and :func:`footprint_extent` both start from: the
    footprint centres (cx, cy), unit forward (fx, fy) and right (rx, ry) vectors, and the
    inflated half length and half width, computed once with the same operations for both."""
    x = np.atleast_1d(np.asarray(x, dtype=np.float64))
    y = np.atleast_1d(np.asarray(y, dtype=np.float64))
    fx, fy, rx, ry = _axes(np.atleast_1d(heading))
    fp = rtype.footprint
    half_l = fp.length / 2.0 + clearance
    half_w = fp.width / 2.0 + clearance
    cx = x + fp.offset * fx
    cy = y + fp.offset * fy
    return cx, cy, fx, fy, rx, ry, half_l, half_w


def footprint_corners(
    rtype: RobotType,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    clearance: float = 0.0,
) -> FloatArray:
    """Corners of the footprint rectangle at each pose, shape (n, 4, 2), counter-clockwise.

    The order is front-left, back-left, back-right, front-right (as seen by the robot).
    ``clearance`` inflates the rectangle by that many metres on all four sides.
    """
    cx, cy, fx, fy, rx, ry, half_l, half_w = _frame(rtype, x, y, heading, clearance)
    along = _ALONG[None, :] * half_l
    across = _ACROSS[None, :] * half_w
    out: FloatArray = np.empty((cx.shape[0], 4, 2))
    # Written into the result in place (a stack would copy every corner once more); the same
    # products and sums in the same order: (centre + along * forward) + across * right.
    px, py = out[:, :, 0], out[:, :, 1]
    np.multiply(along, fx[:, None], out=px)
    np.add(cx[:, None], px, out=px)
    px += across * rx[:, None]
    np.multiply(along, fy[:, None], out=py)
    np.add(cy[:, None], py, out=py)
    py += across * ry[:, None]
    return out


def footprint_extent(
    rtype: RobotType,
    x: FloatArray,
    y: FloatArray,
    heading: FloatArray,
    clearance: float = 0.0,
) -> FloatArray:
    """The axis-aligned extent (xmin, ymin, xmax, ymax) of each pose's footprint, shape (n, 4):
    exactly the minima and maxima of :func:`footprint_corners`' coordinates, without them.

    A corner's x is ``(cx + a * fx) + b * rx`` with ``a = +-half_l`` and ``b = +-half_w``;
    rounding is monotone in each addend, so the smallest is the corner taking ``-|half_l fx|``
    and ``-|half_w rx|`` (likewise for y and for the largest), computed here directly.
    """
    cx, cy, fx, fy, rx, ry, half_l, half_w = _frame(rtype, x, y, heading, clearance)
    out: FloatArray = np.empty((cx.shape[0], 4))
    for axis, (centre, f, r) in enumerate(((cx, fx, rx), (cy, fy, ry))):
        reach_l = np.abs(half_l * f)
        reach_w = np.abs(half_w * r)
        out[:, axis] = (centre - reach_l) - reach_w
        out[:, axis + 2] = (centre + reach_l) + reach_w
    return out


def footprint_radius(rtype: RobotType, clearance: float = 0.0) -> float:
    """The largest distance (m) from the tracked point to any point of the (inflated) footprint.

    A rotation by ``dtheta`` radians about the tracked point moves no footprint point further
    than ``footprint_radius * |dtheta|``: verification uses it to bound motion between samples.
    """
    fp = rtype.footprint
    return math.hypot(abs(fp.offset) + fp.length / 2.0 + clearance, fp.width / 2.0 + clearance)


def _fold(op: np.ufunc, values: list[FloatArray]) -> FloatArray:
    """``op`` over ``values`` from the first to the last, as ``op.reduce`` takes them."""
    out = values[0]
    for v in values[1:]:
        out = op(out, v)
    return out


def rect_separation(corners_a: FloatArray, corners_b: FloatArray) -> FloatArray:
    """The separating-axis gap of rectangle pairs, shape (n,), from corners (n, 4, 2) each.

    The largest gap between the projections of the two rectangles onto any of their four edge
    normals.  Positive: the rectangles are disjoint and at least that far apart (projection onto
    a unit vector never increases distances, so it is a lower bound on the true distance).
    Zero or negative: they overlap (or touch), and minus the value is exactly the penetration
    depth (the shortest translation that separates them; for convex polygons it is attained on
    an edge normal).
    """
    # Written out per column: one normal and one corner coordinate at a time over all pairs
    # (reductions over axes of length 4 cost many times the arithmetic).  The same products,
    # sums and quotients as the (n, 4, 4) form -- a dot product ``nx * x + ny * y`` per corner,
    # ``sqrt(nx * nx + ny * ny)`` per normal -- and the minima and maxima taken corner after
    # corner and axis after axis in index order, as a reduction does, so the result is the same
    # to the last bit (``tests/verify/test_geometry.py`` checks it against the array form).
    ax = [corners_a[:, c, 0] for c in range(4)]
    ay = [corners_a[:, c, 1] for c in range(4)]
    bx = [corners_b[:, c, 0] for c in range(4)]
    by = [corners_b[:, c, 1] for c in range(4)]
    best: FloatArray | None = None
    for xs, ys in ((ax, ay), (bx, by)):
        for i in (0, 1):
            ex, ey = xs[i + 1] - xs[i], ys[i + 1] - ys[i]
            nx, ny = -ey, ex
            norm = np.sqrt(nx * nx + ny * ny)
            scale = np.where(norm > 0.0, norm, 1.0)
            nx, ny = nx / scale, ny / scale
            pa = [nx * ax[c] + ny * ay[c] for c in range(4)]
            pb = [nx * bx[c] + ny * by[c] for c in range(4)]
            low_a, high_a = _fold(np.minimum, pa), _fold(np.maximum, pa)
            low_b, high_b = _fold(np.minimum, pb), _fold(np.maximum, pb)
            gap = np.maximum(low_b - high_a, low_a - high_b)
            best = gap if best is None else np.maximum(best, gap)
    assert best is not None
    out: FloatArray = best
    return out


def _vertex_edge_distance(points: FloatArray, polygon: FloatArray) -> FloatArray:
    """Per row, the smallest distance from the 4 corners of ``points`` (n, 4, 2) to the 4 edges
    of ``polygon`` (n, 4, 2), one corner and one edge at a time over all rows."""
    best: FloatArray | None = None
    for j in range(4):
        ax, ay = polygon[:, j, 0], polygon[:, j, 1]
        abx, aby = polygon[:, (j + 1) % 4, 0] - ax, polygon[:, (j + 1) % 4, 1] - ay
        denom = abx * abx + aby * aby
        denom = np.where(denom > 0.0, denom, 1.0)
        for i in range(4):
            px, py = points[:, i, 0], points[:, i, 1]
            t = np.clip(((px - ax) * abx + (py - ay) * aby) / denom, 0.0, 1.0)
            dx = px - (ax + t * abx)
            dy = py - (ay + t * aby)
            d = np.sqrt(dx * dx + dy * dy)
            best = d if best is None else np.minimum(best, d)
    assert best is not None
    return best


def rect_signed_distance(corners_a: FloatArray, corners_b: FloatArray) -> FloatArray:
    """Exact signed distance of rectangle pairs, shape (n,), from corners (n, 4, 2) each.

    Positive: the Euclidean distance between the disjoint rectangles.  Zero or negative: they
    overlap, and minus the value is the penetration depth (as :func:`rect_separation`).
    """
    sep = rect_separation(corners_a, corners_b)
    # Only the disjoint pairs need the Euclidean distance (row by row, so computing it for a
    # subset gives the same values); overlapping ones keep their separation.
    apart = np.flatnonzero(sep > 0.0)
    out: FloatArray = sep.copy()
    if apart.size == 0:
        return out
    out[apart] = rect_distance_apart(corners_a[apart], corners_b[apart])
    return out


def rect_distance_apart(corners_a: FloatArray, corners_b: FloatArray) -> FloatArray:
    """:func:`rect_signed_distance` of rectangle pairs known to be disjoint (a positive
    :func:`rect_separation`), row by row: the same values for any subset of rows."""
    # Disjoint convex polygons: the closest pair involves a vertex of one and an edge of the
    # other.  Distances are never negative zeros, so their minimum is the same in any order.
    out: FloatArray = np.minimum(
        _vertex_edge_distance(corners_a, corners_b), _vertex_edge_distance(corners_b, corners_a)
    )
    return out
