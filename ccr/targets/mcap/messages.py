"""Foxglove's well-known messages as JSON documents, built from a :class:`Show`.

Each builder returns the dict of one message; its schema is the one named in
:data:`SCHEMA_OF_TOPIC_KIND`. Coordinates: the ``stage`` frame has x to the right as seen from
the audience, y into the scene and z up, in metres; each robot has a frame whose x axis points
the way the robot faces. Foxglove's yaw is counter-clockwise from +x, CCR's compass heading
clockwise from +y, so ``yaw = 90° - heading``.
"""

from __future__ import annotations

import math
from typing import Any

from ccr.targets.mcap.show import ForbiddenBox, LogEntry, RobotLook, Show, Track

STAGE_FRAME = "stage"
#: Robots are drawn as boxes this tall (m): the plan has footprints, not heights.
ROBOT_HEIGHT = 0.25
LINE_STRIP, LINE_LOOP, LINE_LIST = 0, 1, 2

Json = dict[str, Any]


def stamp(ns: int) -> Json:
    """A foxglove ``time`` from integer nanoseconds."""
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def quaternion(heading: float) -> Json:
    """The rotation about z of a robot facing compass ``heading`` (degrees)."""
    half = math.radians(90.0 - heading) / 2.0
    return {"x": 0.0, "y": 0.0, "z": _q(math.sin(half)), "w": _q(math.cos(half))}


def heading_of(q: Json) -> float:
    """The compass heading (degrees, [0, 360)) of a rotation about z: inverse of :func:`quaternion`."""
    yaw = 2.0 * math.atan2(q["z"], q["w"])
    return (90.0 - math.degrees(yaw)) % 360.0


def robot_frame(look: RobotLook, executed: bool = False) -> str:
    """The frame a robot's box is drawn in: its name, or ``NAME/executed`` for a recording."""
    return f"{look.slug}/executed" if executed else look.slug


def frame_transforms(ns: int, tracks: list[tuple[RobotLook, Track, int]], executed: bool = False) -> Json:
    """``foxglove.FrameTransforms``: stage -> each robot's frame at sample ``i`` of its track."""
    return {
        "transforms": [
            {
                "timestamp": stamp(ns),
                "parent_frame_id": STAGE_FRAME,
                "child_frame_id": robot_frame(look, executed),
                "translation": {"x": _m(track.x[i]), "y": _m(track.y[i]), "z": 0.0},
                "rotation": quaternion(float(track.heading[i])),
            }
            for look, track, i in tracks
        ]
    }


def pose_in_frame(ns: int, track: Track, i: int) -> Json:
    """``foxglove.PoseInFrame``: the robot's pose on the stage at sample ``i``."""
    return {
        "timestamp": stamp(ns),
        "frame_id": STAGE_FRAME,
        "pose": {
            "position": {"x": _m(track.x[i]), "y": _m(track.y[i]), "z": 0.0},
            "orientation": quaternion(float(track.heading[i])),
        },
    }


def robot_state(ns: int, track: Track, i: int) -> Json:
    """``ccr.RobotState``: the plottable numbers of sample ``i`` (units as in plan.json)."""
    return {
        "timestamp": stamp(ns),
        "t": _m(track.t[i]),
        "x": _m(track.x[i]),
        "y": _m(track.y[i]),
        "heading": _m(track.heading[i]),
        "v": _m(track.v[i]),
        "omega": _m(track.omega[i]),
        "wheel_left": _m(track.wheel_left[i]),
        "wheel_right": _m(track.wheel_right[i]),
    }


def log(ns: int, entry: LogEntry) -> Json:
    """``foxglove.Log``: a diagnostic, barrier release or segment start with its script line."""
    return {
        "timestamp": stamp(ns),
        "level": entry.level,
        "message": entry.message,
        "name": entry.name,
        "file": entry.file,
        "line": max(0, entry.line),
    }


def stage_update(ns: int, show: Show) -> Json:
    """``foxglove.SceneUpdate`` with everything that never moves, and the planned (and run) paths."""
    entities = [_stage_entity(ns, show)]
    entities.extend(_forbidden_entity(ns, i, box) for i, box in enumerate(show.forbidden))
    entities.extend(
        _entity(
            ns,
            f"reference/{i}",
            spheres=[
                {
                    "pose": _pose(x, y, 0.0),
                    "size": {"x": 0.12, "y": 0.12, "z": 0.02},
                    "color": _color(color),
                }
            ],
        )
        for i, (color, x, y) in enumerate(show.reference_points)
    )
    looks = {look.name: look for look in show.robots}
    for track in show.planned:
        entities.append(_path_entity(ns, looks[track.robot], track, "path", alpha=0.8, thickness=0.02))
    for track in show.executed:
        entities.append(_path_entity(ns, looks[track.robot], track, "executed-path", alpha=0.5, thickness=0.01))
    return {"deletions": [], "entities": entities}


def robots_update(ns: int, looks: list[RobotLook], executed: bool = False) -> Json:
    """``foxglove.SceneUpdate``: each robot's footprint box, heading arrow and name.

    The entities are frame-locked to the robot's frame, so they follow its transforms.
    """
    return {"deletions": [], "entities": [_robot_entity(ns, look, executed) for look in looks]}


def _robot_entity(ns: int, look: RobotLook, executed: bool) -> Json:
    alpha = 0.35 if executed else 0.9
    label = f"{look.name} (run)" if executed else look.name
    return _entity(
        ns,
        f"{'executed' if executed else 'robot'}/{look.slug}",
        frame_id=robot_frame(look, executed),
        frame_locked=True,
        metadata=[{"key": "robot", "value": look.name}],
        cubes=[
            {
                "pose": _pose(look.offset, 0.0, ROBOT_HEIGHT / 2),
                "size": {"x": look.length, "y": look.width, "z": ROBOT_HEIGHT},
                "color": _color(look.color, alpha),
            }
        ],
        arrows=[
            {
                "pose": _pose(0.0, 0.0, ROBOT_HEIGHT + 0.01),
                "shaft_length": max(look.length / 2, 0.05),
                "shaft_diameter": 0.02,
                "head_length": 0.06,
                "head_diameter": 0.06,
                "color": _color((255, 255, 255), alpha),
            }
        ],
        texts=[
            {
                "pose": _pose(0.0, 0.0, ROBOT_HEIGHT + 0.2),
                "billboard": True,
                "font_size": 14.0,
                "scale_invariant": True,
                "color": _color((255, 255, 255)),
                "text": label,
            }
        ],
    )


def _stage_entity(ns: int, show: Show) -> Json:
    w, d = show.width, show.depth
    outline = [_point(-w / 2, 0.0), _point(w / 2, 0.0), _point(w / 2, d), _point(-w / 2, d)]
    lines = [_line(LINE_LOOP, outline, (255, 255, 255), 0.03)]
    if show.grid:
        grid: list[Json] = []
        x = math.ceil(-w / 2)
        while x <= w / 2:
            grid += [_point(x, 0.0), _point(x, d)]
            x += 1
        y = 0
        while y <= d:
            grid += [_point(-w / 2, y), _point(w / 2, y)]
            y += 1
        lines.append(_line(LINE_LIST, grid, (128, 128, 128), 0.01, alpha=0.6))
    texts = [
        {
            "pose": _pose(0.0, -0.3, 0.0),
            "billboard": True,
            "font_size": 14.0,
            "scale_invariant": True,
            "color": _color((200, 200, 200)),
            "text": "audience",
        }
    ]
    return _entity(ns, "stage", lines=lines, texts=texts, metadata=[{"key": "source", "value": show.source}])


def _forbidden_entity(ns: int, index: int, box: ForbiddenBox) -> Json:
    cx, cy = (box.xmin + box.xmax) / 2, (box.ymin + box.ymax) / 2
    corners = [
        _point(box.xmin, box.ymin),
        _point(box.xmax, box.ymin),
        _point(box.xmax, box.ymax),
        _point(box.xmin, box.ymax),
    ]
    return _entity(
        ns,
        f"forbidden/{index}",
        metadata=[{"key": "name", "value": box.name}],
        cubes=[
            {
                "pose": _pose(cx, cy, 0.01),
                "size": {"x": box.xmax - box.xmin, "y": box.ymax - box.ymin, "z": 0.02},
                "color": _color(box.color, 0.35),
            }
        ],
        lines=[_line(LINE_LOOP, corners, box.color, 0.02)],
        texts=[
            {
                "pose": _pose(cx, cy, 0.05),
                "billboard": True,
                "font_size": 12.0,
                "scale_invariant": True,
                "color": _color(box.color),
                "text": box.name,
            }
        ],
    )


def _path_entity(ns: int, look: RobotLook, track: Track, kind: str, alpha: float, thickness: float) -> Json:
    points: list[Json] = []
    last: tuple[float, float] | None = None
    for x, y in zip(track.x.tolist(), track.y.tolist(), strict=True):
        # Standing still adds no line; a long show stays a small message.
        if last is None or (x, y) != last:
            points.append(_point(x, y, 0.005))
            last = (x, y)
    return _entity(
        ns,
        f"{kind}/{look.slug}",
        metadata=[{"key": "robot", "value": look.name}],
        lines=[_line(LINE_STRIP, points, look.color, thickness, alpha=alpha)],
    )


def _entity(ns: int, entity_id: str, frame_id: str = STAGE_FRAME, frame_locked: bool = False, **prims: Any) -> Json:
    """A ``foxglove.SceneEntity`` with every primitive list present (the schema requires them)."""
    entity: Json = {
        "timestamp": stamp(ns),
        "frame_id": frame_id,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": frame_locked,
        "metadata": prims.pop("metadata", []),
    }
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        entity[kind] = prims.pop(kind, [])
    if prims:
        raise TypeError(f"unknown primitive lists {sorted(prims)}")
    return entity


def _line(kind: int, points: list[Json], color: tuple[int, int, int], thickness: float, alpha: float = 1.0) -> Json:
    return {
        "type": kind,
        "pose": _pose(0.0, 0.0, 0.0),
        "thickness": thickness,
        "scale_invariant": False,
        "points": points,
        "color": _color(color, alpha),
        "colors": [],
        "indices": [],
    }


def _pose(x: float, y: float, z: float) -> Json:
    return {"position": _point(x, y, z), "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}


def _point(x: float, y: float, z: float = 0.0) -> Json:
    return {"x": _m(x), "y": _m(y), "z": _m(z)}


def _color(rgb: tuple[int, int, int], alpha: float = 1.0) -> Json:
    r, g, b = rgb
    return {"r": round(r / 255, 4), "g": round(g / 255, 4), "b": round(b / 255, 4), "a": alpha}


def _m(value: float) -> float:
    """Micrometres (and microseconds, millidegrees) are plenty; short numbers keep files small."""
    out = round(float(value), 6)
    return 0.0 if out == 0.0 else out


def _q(value: float) -> float:
    out = round(value, 12)
    return 0.0 if out == 0.0 else out
