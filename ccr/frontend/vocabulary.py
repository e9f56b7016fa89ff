"""The CCRScript vocabulary, spelled as the language reference spells it.

Each instruction checks its arguments and records itself with the user's source location.
Mistakes raise :class:`ScriptError` at the user's line with a sentence saying what to do.
"""

from __future__ import annotations

import math
import numbers
import os
from typing import Any, Literal

from ccr.defaults import MAX_CONTROL_LENGTH, MAX_LENGTH
from ccr.diagnostics import ScriptError, SrcLoc
from ccr.frontend.recorder import Recorder, Robot, _Setting, current
from ccr.frontend.srcloc import user_srcloc
from ccr.frontend.units import BACKWARD, FORWARD, SMART, PathOption, SceneUnit, SpeedConstant
from ccr.ir import (
    UNSHAPED,
    ArcSpec,
    Color,
    ControlPlan,
    ForbiddenArea,
    Gear,
    Instruction,
    PathMode,
    Pose,
    PoseSpec,
    ReferencePoint,
    RobotType,
    Scene,
    StraightSpec,
    Sync,
    WaitSpec,
    parse_control,
)
from ccr.ir.robot_types import EV3, HUMAN, MAX_NAME_LENGTH, NUMBER_RANGES, calibrated, load_robot_type

#: The smallest circle radius (m): no robot type turns tighter than its ``min_turn_radius`` range.
MIN_RADIUS = NUMBER_RANGES["min_turn_radius"][0]
#: The most robots a script may declare, and the most instructions, barriers, forbidden areas and
#: reference points together: far beyond any stage, and far below what exhausts memory.
MAX_ROBOTS = 100
MAX_SCRIPT_ITEMS = 100_000

_SCENE_UNIT_HELP = {
    "sw": "the scene width",
    "hsw": "half the scene width",
    "sd": "the scene depth",
}


def _resolve_unit(unit: SceneUnit) -> float:
    rec = current()
    scene = rec.require_scene(f"{unit.name} ({unit.meaning})")
    return {"sw": scene.width, "hsw": scene.width / 2.0, "sd": scene.depth}[unit.name]


sw = SceneUnit("sw", _SCENE_UNIT_HELP["sw"], _resolve_unit)
hsw = SceneUnit("hsw", _SCENE_UNIT_HELP["hsw"], _resolve_unit)
sd = SceneUnit("sd", _SCENE_UNIT_HELP["sd"], _resolve_unit)
m = 1.0


# --- argument checking ---------------------------------------------------------------------


def _fail(message: str) -> ScriptError:
    return ScriptError(message, user_srcloc())


def _number(value: object, what: str, instruction: str) -> float:
    """A finite real number from a script argument (a unit like ``hsw`` counts)."""
    if isinstance(value, SceneUnit):
        value = float(value)
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _fail(f"{instruction}: {what} must be a number, not {_show(value)}")
    try:
        out = float(value)
    except OverflowError:  # a huge integer (10**400) has no float
        raise _fail(f"{instruction}: {what} is far too large ({_show(value)}); give a sensible number") from None
    if not math.isfinite(out):
        raise _fail(f"{instruction}: {what} is {out}; give a finite number")
    return out


def _length(value: object, what: str, instruction: str) -> float:
    """A length or coordinate in metres, at most :data:`MAX_LENGTH` from zero."""
    out = _number(value, what, instruction)
    if abs(out) > MAX_LENGTH:
        raise _fail(
            f"{instruction}: {what} is {out:g} m; lengths and coordinates lie within "
            f"{MAX_LENGTH:g} m (is the value in millimetres?)"
        )
    return out


def _show(value: object) -> str:
    if isinstance(value, str):
        return f"the text {_clip(repr(value))}"
    if value is None:
        return "None"
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 10**30:
        return f"an integer of {len(str(abs(value)))} digits"
    return f"{type(value).__name__} {_clip(repr(value))}"


def _clip(text: str) -> str:
    """A value's text short enough for one diagnostic line."""
    return text if len(text) <= 60 else f"{text[:40]}... ({len(text)} characters)"


def _robot(value: object, instruction: str) -> Robot:
    if not isinstance(value, Robot):
        raise _fail(
            f"{instruction}: the first argument must be a robot (made with robot(...)), "
            f"not {_show(value)}"
        )
    return value


def _placed_robot(value: object, instruction: str) -> tuple[Recorder, Robot]:
    rec = current()
    rec.require_scene(instruction)
    robot_ = _robot(value, instruction)
    state = rec.state_of(robot_, instruction)
    if state.initial_pose is None:
        raise _fail(
            f"{instruction}: {robot_.name} is moved before it is placed; "
            f"call initialPose({_var(robot_)}, x, y, heading) first"
        )
    return rec, robot_


def _var(robot_: Robot) -> str:
    return robot_.name.lower() if robot_.name.isidentifier() else "robot"


def _pose_args(args: tuple[Any, ...], instruction: str) -> tuple[Pose, tuple[Any, ...]]:
    """A pose from ``(pose, ...)`` or ``(x, y, heading, ...)``; returns the rest."""
    if args and isinstance(args[0], Pose):
        return args[0], args[1:]
    if len(args) < 3:
        raise _fail(
            f"{instruction} needs a pose: either x, y, heading or pose(x, y, heading) "
            f"after the robot ({len(args)} value{'s' if len(args) != 1 else ''} given)"
        )
    x = _length(args[0], "x", instruction)
    y = _length(args[1], "y", instruction)
    heading = _number(args[2], "the heading", instruction)
    return Pose(x, y, heading), args[3:]


def _extras(
    rest: tuple[Any, ...], instruction: str, allow_option: bool, control: str | None
) -> tuple[ControlPlan, PathOption | None]:
    """The optional control string and path option after a move's geometry."""
    option: PathOption | None = None
    for value in rest:
        if isinstance(value, str):
            if control is not None:
                raise _fail(f"{instruction}: only one control string is allowed")
            control = value
        elif isinstance(value, PathOption):
            if not allow_option:
                raise _fail(
                    f"{instruction} takes no path option ({value.name}); "
                    "forward / backward / smart are for moveTo"
                )
            if option is not None:
                raise _fail(f"{instruction}: only one of forward / backward / smart is allowed")
            option = value
        else:
            raise _fail(
                f"{instruction}: unexpected extra argument {_show(value)}; after the pose come "
                "an optional control string like \"++__--\""
                + (" and an optional forward / backward / smart" if allow_option else "")
            )
    return _parse_control(control, instruction), option


def _parse_control(raw: str | None, instruction: str) -> ControlPlan:
    """The control string parsed once, here; every later stage reads the parsed form."""
    if isinstance(raw, str) and len(raw) > MAX_CONTROL_LENGTH:
        raise _fail(
            f"{instruction}: the control string has {len(raw)} characters; at most "
            f"{MAX_CONTROL_LENGTH} are allowed (each character is an equal share of the move)"
        )
    try:
        return parse_control(raw)
    except ValueError as exc:
        raise _fail(f"{instruction}: {exc}") from None


def _room_for_one_more(rec: Recorder, instruction: str) -> None:
    items = len(rec.events) + len(rec.forbidden_areas) + len(rec.reference_points)
    if items >= MAX_SCRIPT_ITEMS:
        raise _fail(
            f"{instruction}: the script already records {items:,} instructions, barriers and areas; "
            f"at most {MAX_SCRIPT_ITEMS:,} are allowed (a loop that runs too often?)"
        )


def _record(rec: Recorder, robot_: Robot, kind: str, spec: Any, control: ControlPlan) -> None:
    _room_for_one_more(rec, kind)
    src = user_srcloc(calls=rec.calls)
    speed = rec.speed_settings(robot_, src)
    rec.advance_clock(robot_, kind, spec, speed, control)
    rec.events.append(Instruction(robot_.name, kind, spec, src, speed, control))
    rec.robots[robot_.name].moved = True


# --- the scene -----------------------------------------------------------------------------


def scene(width: object = None, depth: object = None) -> None:
    """Declare the stage: ``scene(width=10, depth=5)`` (metres); must come first."""
    rec = current()
    if rec.scene is not None:
        raise _fail(f"the scene is already declared at {rec.scene.src}; declare it once")
    if width is None or depth is None:
        raise _fail("scene needs both sizes: scene(width=10, depth=5)")
    w = _length(width, "the width", "scene")
    d = _length(depth, "the depth", "scene")
    if w <= 0 or d <= 0:
        raise _fail(f"scene: width and depth must be positive (got {w:g} x {d:g})")
    rec.scene = Scene(w, d, src=user_srcloc())


def color(r: object, g: object, b: object) -> Color:
    """An RGB colour, each channel 0-255: ``color(255, 128, 128)`` is pink."""
    channels = []
    for name, value in (("red", r), ("green", g), ("blue", b)):
        v = _number(value, f"the {name} channel", "color")
        if not 0 <= v <= 255:
            raise _fail(f"color: the {name} channel must lie in 0..255 (got {v:g})")
        channels.append(round(v))
    return Color(*channels)


def pose(x: object, y: object, heading: object) -> Pose:
    """A pose as a value: position (m) and compass heading (degrees)."""
    return Pose(_length(x, "x", "pose"), _length(y, "y", "pose"), _number(heading, "the heading", "pose"))


def robotType(base: RobotType | None = None, **changes: Any) -> RobotType:
    """A calibrated robot type: ``robotType(ev3, name="lamp", track_width=0.121)``."""
    try:
        return calibrated(base or EV3, **changes)
    except (TypeError, ValueError) as exc:
        raise _fail(f"robotType: {exc}") from None


def loadRobotType(path: object) -> RobotType:
    """A robot type from a technician's JSON calibration file (see docs/robot-types.md)."""
    if not isinstance(path, str):
        raise _fail("loadRobotType needs a file name, e.g. loadRobotType('nille.json')")
    where = user_srcloc()
    if not os.path.isabs(path) and where is not None:
        # Like an import, a calibration file is found beside the script, not in the shell's folder.
        path = os.path.join(os.path.dirname(os.path.abspath(where.file)), path)
    try:
        return load_robot_type(path)
    except (OSError, ValueError, TypeError) as exc:
        raise _fail(f"loadRobotType: {exc}") from None


def _check_name(name: str, instruction: str) -> None:
    """A name is one line of printable text: it appears in diagnostics, plan files and views."""
    if len(name) > MAX_NAME_LENGTH:
        raise _fail(f"{instruction}: the name has {len(name)} characters; at most {MAX_NAME_LENGTH} are allowed")
    if not name.isprintable():
        bad = next(c for c in name if not c.isprintable())
        raise _fail(
            f"{instruction}: the name {_clip(repr(name))} contains the unprintable character {bad!r}; "
            "a name is one line of visible text"
        )


def robot(name: object, *args: object, type: RobotType | None = None) -> Robot:
    """Introduce a robot: ``robot("Nille", color(255, 128, 128))``, optionally with a type."""
    rec = current()
    rec.require_scene("robot")
    if not isinstance(name, str) or not name.strip():
        raise _fail(f"robot needs a name as text, e.g. robot(\"Nille\", color(255, 128, 128)), not {_show(name)}")
    _check_name(name, "robot")
    rtype = type
    col: Color | None = None
    for value in args:
        if isinstance(value, Color) and col is None:
            col = value
        elif isinstance(value, RobotType) and rtype is None:
            rtype = value
        else:
            raise _fail(
                f"robot: unexpected argument {_show(value)}; write robot(\"{name}\", color(r, g, b)) "
                f"or robot(\"{name}\", human, color(r, g, b))"
            )
    if len(rec.robots) >= MAX_ROBOTS:
        raise _fail(f"robot: a script declares at most {MAX_ROBOTS} robots; this would be robot {len(rec.robots) + 1}")
    if name in rec.robots:
        raise _fail(f"a robot named {name!r} already exists (at {rec.robots[name].robot.src}); names must differ")
    from ccr.frontend.recorder import _RobotState

    new = Robot(name, col or Color(200, 200, 200), rtype or EV3, user_srcloc(), rec)
    rec.robots[name] = _RobotState(new)
    return new


def initialPose(rob: object, *args: object) -> None:
    """Place a robot before it moves: ``initialPose(nille, hsw/2, 0, north)`` or with a pose."""
    rec = current()
    rec.require_scene("initialPose")
    robot_ = _robot(rob, "initialPose")
    state = rec.state_of(robot_, "initialPose")
    p, rest = _pose_args(tuple(args), "initialPose")
    if rest:
        raise _fail(f"initialPose takes a robot and a pose only; remove {_show(rest[0])}")
    if state.moved:
        raise _fail(
            f"initialPose: {robot_.name} has already moved (a robot is placed once, before its "
            "first move); use moveTo to send it somewhere"
        )
    state.initial_pose = p
    state.initial_src = user_srcloc()


#: The path option's mode, by the option's script name.
_MODE_OF: dict[str, PathMode] = {"forward": "forward", "backward": "backward", "smart": "smart"}


def _move_to(kind: str, rob: object, args: tuple[Any, ...], control: str | None, mode: PathMode) -> None:
    rec, robot_ = _placed_robot(rob, kind)
    target, rest = _pose_args(args, kind)
    ctrl, option = _extras(rest, kind, allow_option=(kind == "moveTo"), control=control)
    chosen = _MODE_OF[option.name] if option is not None else mode
    _record(rec, robot_, kind, PoseSpec(target, chosen), ctrl)


def moveTo(rob: object, *args: Any, control: str | None = None) -> None:
    """Drive forwards along a natural path to a pose (optionally ``backward`` or ``smart``)."""
    _move_to("moveTo", rob, args, control, "forward")


def moveToBacking(rob: object, *args: Any, control: str | None = None) -> None:
    """Drive backwards along a natural path to a pose."""
    _move_to("moveToBacking", rob, args, control, "backward")


def _straight(kind: str, rob: object, args: tuple[Any, ...], control: str | None, gear: Gear) -> None:
    rec, robot_ = _placed_robot(rob, kind)
    if not args:
        raise _fail(f"{kind} needs a distance in metres: {kind}({_var(robot_)}, 2)")
    distance = _length(args[0], "the distance", kind)
    if distance < 0:
        other = "moveBacking" if kind == "move" else "move"
        raise _fail(f"{kind}: the distance must not be negative (got {distance:g}); use {other} to go the other way")
    ctrl, _ = _extras(tuple(args[1:]), kind, allow_option=False, control=control)
    _record(rec, robot_, kind, StraightSpec(distance, gear), ctrl)


def move(rob: object, *args: Any, control: str | None = None) -> None:
    """Drive ``distance`` metres forwards along the current heading."""
    _straight("move", rob, args, control, 1)


def moveBacking(rob: object, *args: Any, control: str | None = None) -> None:
    """Drive ``distance`` metres backwards along the current heading."""
    _straight("moveBacking", rob, args, control, -1)


def _circle(
    kind: str, rob: object, args: tuple[Any, ...], control: str | None, side: Literal["left", "right"], gear: Gear
) -> None:
    rec, robot_ = _placed_robot(rob, kind)
    if len(args) < 2:
        raise _fail(f"{kind} needs a radius (m) and an angle (degrees): {kind}({_var(robot_)}, 1, 90)")
    radius = _length(args[0], "the radius", kind)
    angle = _number(args[1], "the angle", kind)
    if radius <= 0:
        raise _fail(f"{kind}: the radius must be positive (got {radius:g} m)")
    if radius < MIN_RADIUS:
        raise _fail(
            f"{kind}: a radius of {radius:g} m is tighter than any robot can turn; "
            f"radii start at {MIN_RADIUS:g} m"
        )
    if angle < 0:
        other = {"Right": "Left", "Left": "Right"}
        flipped = kind.replace("Right", "@").replace("Left", other["Left"]).replace("@", other["Right"])
        raise _fail(f"{kind}: the angle must not be negative (got {angle:g}); use {flipped} to turn the other way")
    ctrl, _ = _extras(tuple(args[2:]), kind, allow_option=False, control=control)
    _record(rec, robot_, kind, ArcSpec(radius, angle, side, gear), ctrl)


def circleRight(rob: object, *args: Any, control: str | None = None) -> None:
    """Drive forwards along a circle whose centre is on the right: ``circleRight(nille, 1, 90)``."""
    _circle("circleRight", rob, args, control, "right", 1)


def circleLeft(rob: object, *args: Any, control: str | None = None) -> None:
    """Drive forwards along a circle whose centre is on the left."""
    _circle("circleLeft", rob, args, control, "left", 1)


def circleRightBacking(rob: object, *args: Any, control: str | None = None) -> None:
    """Reverse along the circle whose centre is on the robot's right."""
    _circle("circleRightBacking", rob, args, control, "right", -1)


def circleLeftBacking(rob: object, *args: Any, control: str | None = None) -> None:
    """Reverse along the circle whose centre is on the robot's left."""
    _circle("circleLeftBacking", rob, args, control, "left", -1)


def wait(rob: object, *args: Any) -> None:
    """Stand still for a number of seconds: ``wait(nille, 2)``."""
    rec, robot_ = _placed_robot(rob, "wait")
    if len(args) != 1:
        raise _fail(f"wait takes a robot and a number of seconds: wait({_var(robot_)}, 2)")
    seconds = _number(args[0], "the time", "wait")
    if seconds < 0:
        raise _fail(f"wait: the time must not be negative (got {seconds:g} s)")
    _record(rec, robot_, "wait", WaitSpec(seconds), UNSHAPED)


def synchronize(*robots: object) -> None:
    """Everyone waits for the slowest: all robots, or only those named."""
    rec = current()
    rec.require_scene("synchronize")
    chosen: list[str] = []
    if robots:
        for value in robots:
            robot_ = _robot(value, "synchronize")
            rec.state_of(robot_, "synchronize")
            if robot_.name in chosen:
                raise _fail(f"synchronize: {robot_.name} is named twice")
            chosen.append(robot_.name)
    else:
        chosen = list(rec.robots)
    if not chosen:
        raise _fail("synchronize: there are no robots to synchronise yet; create them with robot(...) first")
    _room_for_one_more(rec, "synchronize")
    rec.synchronize_clocks(chosen)
    rec.events.append(Sync(tuple(chosen), user_srcloc(calls=rec.calls)))


def _speed(quantity: str, args: tuple[Any, ...]) -> None:
    rec = current()
    rec.require_scene(quantity)
    usage = f"{quantity}(value) for all robots or {quantity}(robot, value); value may be max or std"
    if len(args) == 1:
        target: Robot | None = None
        raw = args[0]
    elif len(args) == 2:
        target = _robot(args[0], quantity)
        rec.state_of(target, quantity)
        raw = args[1]
    else:
        raise _fail(f"{quantity} takes one or two arguments: {usage}")
    if isinstance(raw, SpeedConstant):
        value: float | SpeedConstant = raw
    else:
        value = _number(raw, "the value", quantity)
        if value <= 0:
            raise _fail(f"{quantity}: the value must be positive (got {value:g}); {usage}")
    setting = _Setting(value, user_srcloc())
    if target is None:
        rec.global_speed[quantity] = setting
        for per_robot in rec.robot_speed.values():
            per_robot.pop(quantity, None)
    else:
        rec.robot_speed.setdefault(target.name, {})[quantity] = setting


def maxSpeed(*args: Any) -> None:
    """The top speed (m/s) of later moves: ``maxSpeed(2)``, ``maxSpeed(nille, max)``."""
    _speed("maxSpeed", args)


def acceleration(*args: Any) -> None:
    """The acceleration (m/s²) of later moves, for all robots or one."""
    _speed("acceleration", args)


def deceleration(*args: Any) -> None:
    """The deceleration (m/s²) of later moves, for all robots or one."""
    _speed("deceleration", args)


def grid(*args: Any) -> None:
    """Draw a one-metre grid in the simulator view (no other effect)."""
    rec = current()
    rec.require_scene("grid")
    if args:
        raise _fail("grid takes no arguments: grid()")
    rec.grid = True


def referencePoint(col: object, x: object, y: object) -> None:
    """A coloured mark on the stage, drawn by the simulator (no other effect)."""
    rec = current()
    rec.require_scene("referencePoint")
    if not isinstance(col, Color):
        raise _fail(f"referencePoint: the first argument must be a colour like color(255, 0, 0), not {_show(col)}")
    _room_for_one_more(rec, "referencePoint")
    rec.reference_points.append(
        ReferencePoint(col, _length(x, "x", "referencePoint"), _length(y, "y", "referencePoint"), user_srcloc())
    )


def forbiddenArea(name: object, col: object, x1: object, y1: object, x2: object, y2: object) -> None:
    """A rectangle robots should avoid: the verifier warns when one enters it."""
    rec = current()
    rec.require_scene("forbiddenArea")
    if not isinstance(name, str):
        raise _fail(f"forbiddenArea: the first argument is its name as text, not {_show(name)}")
    _check_name(name, "forbiddenArea")
    if not isinstance(col, Color):
        raise _fail(f"forbiddenArea: the second argument must be a colour like color(192, 255, 192), not {_show(col)}")
    coords = [_length(v, f"corner value {i + 1}", "forbiddenArea") for i, v in enumerate((x1, y1, x2, y2))]
    if coords[0] == coords[2] or coords[1] == coords[3]:
        raise _fail("forbiddenArea: the two corners must differ in both x and y (the area would be empty)")
    _room_for_one_more(rec, "forbiddenArea")
    src: SrcLoc | None = user_srcloc()
    rec.forbidden_areas.append(ForbiddenArea(name, col, coords[0], coords[1], coords[2], coords[3], src=src))


forward = FORWARD
backward = BACKWARD
smart = SMART
ev3 = EV3
human = HUMAN
