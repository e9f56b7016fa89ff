"""Build plans directly from straight lines, arcs and waits, for verification tests and benchmarks.

Moves are tuples:

- ``("move", distance, speed)``: straight ahead (negative distance: backing);
- ``("circleLeft" | "circleRight", radius, angle_deg, speed)``: an arc, centre on that side;
- ``("wait", seconds)``.

Each move starts when the previous one ends; ``accel=None`` drives at constant speed with
instantaneous starts and stops (simple exact answers), a number gives trapezoidal profiles.
Instruction ``i`` of a robot has the source location ``show.py:<line0 + i>``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from ccr.diagnostics import SrcLoc
from ccr.ir import (
    ArcSpec,
    Barrier,
    Color,
    ForbiddenArea,
    Gear,
    Motion,
    Path,
    PathPiece,
    Pose,
    Profile,
    RobotDecl,
    RobotType,
    Scene,
    Segment,
    SpeedSettings,
    StraightSpec,
    WaitSpec,
)
from ccr.ir.robot_types import EV3
from ccr.schedule import (
    Plan,
    PlannedBarrier,
    PlannedSegment,
    RobotPlan,
    Samples,
    evaluate_robot,
    sample_times,
)

Move = tuple[object, ...]
RobotSpec = tuple[RobotDecl, tuple[PlannedSegment, ...]]


def profile(length: float, speed: float, accel: float | None) -> Profile:
    """A constant-speed (``accel=None``) or trapezoidal profile over ``length`` metres."""
    if length <= 0.0:
        return Profile.still(0.0)
    if accel is None:
        return Profile(((length / speed, 0.0, 0.0),), speed, length)
    t_acc = speed / accel
    d_acc = 0.5 * accel * t_acc**2
    if 2 * d_acc > length:
        t_acc = math.sqrt(length / accel)
        d_acc = length / 2
        speed = accel * t_acc
    t_cruise = (length - 2 * d_acc) / speed
    return Profile(((t_acc, accel, 0.0), (t_cruise, 0.0, 0.0), (t_acc, -accel, 0.0)), 0.0, length)


def robot(
    name: str,
    start: tuple[float, float, float],
    moves: Sequence[Move],
    rtype: RobotType = EV3,
    accel: float | None = None,
    line0: int = 10,
    file: str = "show.py",
) -> RobotSpec:
    """A robot declaration and its placed segments, back to back from t = 0."""
    pose = Pose(*start)
    decl = RobotDecl(name, Color(200, 0, 0), rtype, pose, SrcLoc(file, line0 - 1))
    t = 0.0
    out: list[PlannedSegment] = []
    for i, mv in enumerate(moves):
        kind = str(mv[0])
        src = SrcLoc(file, line0 + i)
        if kind == "wait":
            duration = float(mv[1])  # type: ignore[arg-type]
            seg = Segment(
                name, i, "wait", src, pose, pose, WaitSpec(duration), SpeedSettings(0.0, 0.0, 0.0)
            )
            motion = Motion(seg, None, Profile.still(duration))
        else:
            if kind == "move":
                dist, speed = float(mv[1]), float(mv[2])  # type: ignore[arg-type]
                gear: Gear = 1 if dist >= 0 else -1
                piece = PathPiece(gear, abs(dist), 0.0, 0.0)
                spec: StraightSpec | ArcSpec = StraightSpec(abs(dist), gear)
            else:
                radius, angle, speed = (float(v) for v in mv[1:4])  # type: ignore[arg-type]
                side = "right" if kind == "circleRight" else "left"
                k = (1.0 if side == "right" else -1.0) / radius
                length = radius * math.radians(angle)
                piece = PathPiece(1, length, k, k)
                spec = ArcSpec(radius, angle, side, 1)  # type: ignore[arg-type]
            path = Path(pose, (piece,))
            end = path.end_pose()
            seg = Segment(
                name, i, kind, src, pose, end, spec, SpeedSettings(speed, accel or 1.0, accel or 1.0)
            )
            motion = Motion(seg, path, profile(piece.length, speed, accel))
            pose = end
        out.append(PlannedSegment(seg, motion, t, t + motion.duration))
        t += motion.duration
    return decl, tuple(out)


def make_plan(
    robots: Sequence[RobotSpec],
    scene: Scene | None = None,
    dt: float = 0.02,
    duration: float | None = None,
    barriers: Sequence[PlannedBarrier] = (),
) -> Plan:
    """The plan of ``robots`` sampled at ``dt`` over the longest robot's time (or ``duration``)."""
    scene = scene or Scene(6.0, 4.0)
    end = max((segs[-1].t_end for _, segs in robots if segs), default=0.0)
    total = end if duration is None else duration
    times = sample_times(total, dt)
    plans = []
    for decl, segs in robots:
        st: Samples = evaluate_robot(decl, segs, times)
        plans.append(RobotPlan(decl, segs, st))
    return Plan("show.py", dt, total, scene, tuple(plans), tuple(barriers))


def area(name: str, x1: float, y1: float, x2: float, y2: float, line: int = 3) -> ForbiddenArea:
    """A forbidden area declared at ``show.py:<line>``."""
    return ForbiddenArea(name, Color(0, 200, 0), x1, y1, x2, y2, SrcLoc("show.py", line))


def barrier(
    index: int, arrivals: dict[str, float], line: int = 50, after: dict[str, int] | None = None
) -> PlannedBarrier:
    """A planned barrier released at the latest of ``arrivals``."""
    names = tuple(arrivals)
    b = Barrier(index, names, SrcLoc("show.py", line), tuple((after or {}).items()))
    return PlannedBarrier(b, max(arrivals.values()), tuple(arrivals.items()))
