"""A structured stress set of moveTo requests: the moves directors actually write.

Random pose pairs (the benchmark's main set) are almost never axis-aligned, tiny, purely lateral
or pure rotations, yet scripts are full of them: ``moveTo(r, x, y, north)`` from a pose facing
north/east/south, parallel parking, a nudge of a few centimetres, a turn on the spot.  These are
exactly the moves where the continuous-curvature fit is hardest (short S-bends, cusps with
little travel, coincident poses), so every path test and the benchmark also run this set.
"""

from __future__ import annotations

import math

from ccr.ir import Pose

#: Compass headings directors use.
COMPASS = (0.0, 90.0, 180.0, 270.0)


def _place(start: Pose, ahead: float, left: float, turn_deg: float) -> Pose:
    """The pose ``ahead`` m in front of and ``left`` m left of ``start``, turned clockwise."""
    h = math.radians(start.heading)
    # Compass frame: ahead is (sin h, cos h); left is (-cos h, sin h).
    x = start.x + ahead * math.sin(h) - left * math.cos(h)
    y = start.y + ahead * math.cos(h) + left * math.sin(h)
    return Pose(x, y, (start.heading + turn_deg) % 360.0)


def stress_moves(full: bool = True) -> list[tuple[str, Pose, Pose]]:
    """``(category, start, target)`` triples; ``full=False`` gives a small, fast subset."""
    out: list[tuple[str, Pose, Pose]] = []
    origin = Pose(2.0, 2.5, 0.0)
    starts = [Pose(origin.x, origin.y, h) for h in (COMPASS if full else (0.0, 90.0))]

    # Axis-aligned targets on a grid, compass headings (moveTo(r, x, y, north)).
    grid = (-1.0, -0.5, -0.2, 0.0, 0.2, 0.5, 1.0) if full else (-0.5, 0.0, 0.5)
    for s in starts:
        for dx in grid:
            for dy in grid:
                for h in COMPASS if full else (0.0, 180.0):
                    if dx == 0.0 and dy == 0.0 and h == s.heading:
                        continue
                    out.append(("axis", s, Pose(s.x + dx, s.y + dy, h)))
    # Pure straights forward and backward.
    dists = (0.001, 0.01, 0.05, 0.2, 1.0, 3.0) if full else (0.01, 1.0)
    for s in starts:
        for d in dists:
            for sign in (1.0, -1.0):
                out.append(("straight", s, _place(s, sign * d, 0.0, 0.0)))
    # Lateral offsets (parallel parking), with a little travel along the heading or none.
    lat = (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0) if full else (0.01, 0.1, 1.0)
    along = (0.0, 0.05, -0.05, 0.3) if full else (0.0,)
    for s in starts:
        for d in lat:
            for side in (1.0, -1.0):
                for a in along:
                    out.append(("lateral", s, _place(s, a, side * d, 0.0)))
    # Tiny moves: millimetres to 10 cm with small heading changes.
    tiny = (0.001, 0.005, 0.02, 0.06, 0.1) if full else (0.005, 0.06)
    turns = (0.0, 1.0, -2.0, 5.0, -10.0) if full else (2.0, -5.0)
    for s in starts[:2]:
        for d in tiny:
            for sign in (1.0, -1.0):
                for t in turns:
                    out.append(("tiny", s, _place(s, sign * d, 0.0, t)))
                    out.append(("tiny", s, _place(s, sign * d * 0.7, sign * d * 0.7, t)))
    # U-turns: the opposite heading, beside, ahead of or behind the start.
    beside = (0.0, 0.1, 0.25, 0.5, 1.0) if full else (0.0, 0.25)
    for s in starts:
        for d in beside:
            for sgn in (1.0, -1.0):
                for a in (0.0, 0.5, -0.5) if full else (0.0,):
                    out.append(("uturn", s, _place(s, a, sgn * d, 180.0)))
    # Targets just behind the start (the same heading or nearly).
    behind = (0.01, 0.05, 0.1, 0.3) if full else (0.05,)
    for s in starts:
        for d in behind:
            for t in (0.0, 2.0, -10.0) if full else (2.0,):
                out.append(("behind", s, _place(s, -d, 0.0, t)))
    # Coincident but rotated: turn on the spot.
    spin = (5.0, 10.0, 30.0, 45.0, 90.0, 135.0, 170.0, 180.0) if full else (5.0, 90.0, 180.0)
    for s in starts:
        for t in spin:
            for sign in (1.0, -1.0):
                out.append(("spin", s, _place(s, 0.0, 0.0, sign * t)))
    return out
