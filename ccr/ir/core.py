"""The IR shared downstream of the frontend: poses, robot types, the scene, segments, barriers.

Units: metres, seconds and compass degrees (north = 0 = +y, east = 90 = +x, clockwise positive)
unless a field name says otherwise.  Curvature is in 1/m and positive when the turning centre is
on the robot's right, whichever way it drives.  All types are frozen; use
``dataclasses.replace`` for functional updates.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Literal, Protocol, TypeVar

from ccr.diagnostics import Diagnostic, SrcLoc
from ccr.ir.control import UNSHAPED, ControlPlan

Gear = Literal[1, -1]
PathMode = Literal["forward", "backward", "smart"]


@dataclass(frozen=True, slots=True)
class Pose:
    """Position (m) and heading (compass degrees, kept as given: 450 is not folded to 90)."""

    x: float
    y: float
    heading: float

    def to_json(self) -> dict[str, float]:
        """``{"x", "y", "heading"}`` with the heading folded into [0, 360)."""
        return {"x": self.x, "y": self.y, "heading": self.heading % 360.0}

    def distance_to(self, other: Pose) -> float:
        """Euclidean distance between the two positions (m)."""
        return math.hypot(other.x - self.x, other.y - self.y)


def heading_difference(a: float, b: float) -> float:
    """The signed smallest angle from heading ``a`` to heading ``b``, in (-180, 180] degrees."""
    d = (b - a) % 360.0
    return d - 360.0 if d > 180.0 else d


@dataclass(frozen=True, slots=True)
class Color:
    """An RGB colour, each channel 0-255."""

    r: int
    g: int
    b: int

    def to_json(self) -> list[int]:
        """``[r, g, b]``."""
        return [self.r, self.g, self.b]


@dataclass(frozen=True, slots=True)
class Footprint:
    """The robot's outline as an oriented rectangle (m).

    ``offset`` is how far the rectangle's centre lies ahead of the tracked point (the midpoint
    of the wheel axle), along the heading.
    """

    length: float
    width: float
    offset: float = 0.0


@dataclass(frozen=True, slots=True)
class RobotType:
    """A robot's gestalt and calibration: everything path fitting and profiling need.

    Wheel quantities are of the wheel's rotation (deg/s, deg/s^2); the derived properties give the
    linear equivalents at the wheel's rim.  ``min_turn_radius`` bounds the curvature of every path
    (the reference's robots "only turn left or right within a certain limited angle").
    """

    name: str
    wheel_diameter: float
    track_width: float
    min_turn_radius: float
    max_wheel_speed: float  # deg/s of wheel rotation
    max_wheel_acceleration: float  # deg/s^2 of wheel rotation
    max_jerk: float  # m/s^3 along the path
    std_speed: float  # m/s
    std_acceleration: float  # m/s^2
    std_deceleration: float  # m/s^2
    footprint: Footprint
    simulated_only: bool = False  # a human performer: simulated and verified, never deployed
    description: str = ""
    #: Relative timing drift e of this type (each segment takes d(1-e)..d(1+e)); ``None`` means
    #: the ``--drift`` given on the command line.
    drift: float | None = None

    @property
    def wheel_circumference(self) -> float:
        """Metres travelled per wheel revolution."""
        return math.pi * self.wheel_diameter

    @property
    def max_speed(self) -> float:
        """The top linear speed (m/s) when driving straight: the wheel speed limit at the rim."""
        return self.max_wheel_speed / 360.0 * self.wheel_circumference

    @property
    def max_acceleration(self) -> float:
        """The top linear acceleration (m/s^2) when driving straight."""
        return self.max_wheel_acceleration / 360.0 * self.wheel_circumference

    @property
    def max_curvature(self) -> float:
        """k_max = 1 / min_turn_radius (1/m)."""
        return 1.0 / self.min_turn_radius

    def wheel_deg_per_metre(self) -> float:
        """Degrees of wheel rotation per metre at the rim."""
        return 360.0 / self.wheel_circumference

    def to_json(self) -> dict[str, object]:
        """The plan's ``type`` object."""
        return {
            "name": self.name,
            "wheel_diameter": self.wheel_diameter,
            "track_width": self.track_width,
            "min_turn_radius": self.min_turn_radius,
            "max_wheel_speed": self.max_wheel_speed,
            "max_wheel_acceleration": self.max_wheel_acceleration,
            "max_jerk": self.max_jerk,
            "max_speed": self.max_speed,
            "max_acceleration": self.max_acceleration,
            "std_speed": self.std_speed,
            "std_acceleration": self.std_acceleration,
            "std_deceleration": self.std_deceleration,
            "footprint": {
                "length": self.footprint.length,
                "width": self.footprint.width,
                "offset": self.footprint.offset,
            },
            "simulated_only": self.simulated_only,
            "drift": self.drift,
        }


@dataclass(frozen=True, slots=True)
class ForbiddenArea:
    """An axis-aligned rectangle of the stage that robots should keep out of (a warning)."""

    name: str
    color: Color
    x1: float
    y1: float
    x2: float
    y2: float
    src: SrcLoc | None = None

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) whatever order the corners were given in."""
        return (
            min(self.x1, self.x2),
            min(self.y1, self.y2),
            max(self.x1, self.x2),
            max(self.y1, self.y2),
        )


@dataclass(frozen=True, slots=True)
class ReferencePoint:
    """A marked point, drawn by the simulator; it has no other effect."""

    color: Color
    x: float
    y: float
    src: SrcLoc | None = None


@dataclass(frozen=True, slots=True)
class Scene:
    """The stage: x in [-width/2, width/2], y in [0, depth]."""

    width: float
    depth: float
    grid: bool = False
    forbidden_areas: tuple[ForbiddenArea, ...] = ()
    reference_points: tuple[ReferencePoint, ...] = ()
    src: SrcLoc | None = None


@dataclass(frozen=True, slots=True)
class SpeedSettings:
    """Speed limits in force for one instruction, resolved to numbers (m/s, m/s^2).

    They are what the script asked for, clamped to the type's physical limits (the frontend
    warns with ``limit`` when it clamps).
    """

    max_speed: float
    acceleration: float
    deceleration: float


# --- What each instruction asks for (the segment's geometry before fitting) -------------------


@dataclass(frozen=True, slots=True)
class StraightSpec:
    """``move`` / ``moveBacking``: drive ``distance`` metres along the heading."""

    distance: float
    gear: Gear


@dataclass(frozen=True, slots=True)
class ArcSpec:
    """The circle instructions: ``side`` is where the centre lies, whichever way it drives."""

    radius: float
    angle: float  # degrees swept, >= 0, may be far beyond 360
    side: Literal["left", "right"]
    gear: Gear

    @property
    def curvature(self) -> float:
        """Signed curvature (1/m): positive with the centre on the right."""
        return (1.0 if self.side == "right" else -1.0) / self.radius


@dataclass(frozen=True, slots=True)
class PoseSpec:
    """``moveTo`` / ``moveToBacking``: reach ``target`` by a fitted path in ``mode``."""

    target: Pose
    mode: PathMode


@dataclass(frozen=True, slots=True)
class WaitSpec:
    """``wait``: stand still for ``duration`` seconds."""

    duration: float


SegmentSpec = StraightSpec | ArcSpec | PoseSpec | WaitSpec


@dataclass(frozen=True, slots=True)
class Segment:
    """One instruction of one robot, with its exact start and end poses.

    ``index`` counts the robot's segments from 0.  ``control`` is the parsed control string
    (:data:`~ccr.ir.control.UNSHAPED` for a move without one; ``control.text`` is the normalised
    string, ``"!"`` already expanded to ``"!!"``).
    """

    robot: str
    index: int
    kind: str  # the instruction as the script spells it: moveTo, circleRight, wait ...
    src: SrcLoc | None
    start_pose: Pose
    end_pose: Pose
    spec: SegmentSpec
    speed: SpeedSettings
    control: ControlPlan = UNSHAPED

    @property
    def is_wait(self) -> bool:
        """True for ``wait``: the robot holds still."""
        return isinstance(self.spec, WaitSpec)

    @property
    def direction(self) -> Literal["forward", "backward", "smart", "none"]:
        """How the robot drives: the plan's ``direction`` field."""
        spec = self.spec
        if isinstance(spec, WaitSpec):
            return "none"
        if isinstance(spec, PoseSpec):
            return spec.mode
        return "forward" if spec.gear == 1 else "backward"


@dataclass(frozen=True, slots=True)
class RobotDecl:
    """A robot as the script declared it, with its initial pose."""

    name: str
    color: Color
    type: RobotType
    initial_pose: Pose
    src: SrcLoc | None = None
    initial_src: SrcLoc | None = None


@dataclass(frozen=True, slots=True)
class Barrier:
    """A ``synchronize``: ``robots`` finish their earlier segments, then proceed together.

    ``after`` maps each participant to the number of its segments that come before the barrier.
    """

    index: int
    robots: tuple[str, ...]
    src: SrcLoc | None
    after: tuple[tuple[str, int], ...] = field(default=())

    def segments_before(self, robot: str) -> int:
        """How many of ``robot``'s segments precede this barrier."""
        return dict(self.after)[robot]


# --- The frontend's output: the recorded script ----------------------------------------------


@dataclass(frozen=True, slots=True)
class Instruction:
    """One recorded movement instruction, before poses are computed.

    For ``moveTo`` the spec holds the target; for relative moves the spec alone determines the
    end pose given the start pose, which lowering computes exactly.
    """

    robot: str
    kind: str
    spec: SegmentSpec
    src: SrcLoc | None
    speed: SpeedSettings
    control: ControlPlan = UNSHAPED


@dataclass(frozen=True, slots=True)
class Sync:
    """A recorded ``synchronize`` over ``robots`` (all robots existing then, if none named)."""

    robots: tuple[str, ...]
    src: SrcLoc | None


@dataclass(frozen=True, slots=True)
class Script:
    """What running a CCRScript file records: the scene, the robots, and the instruction stream."""

    source: str
    scene: Scene
    robots: tuple[RobotDecl, ...]
    events: tuple[Instruction | Sync, ...]
    warnings: tuple[Diagnostic, ...] = ()

    def robot(self, name: str) -> RobotDecl:
        """The declaration of robot ``name``."""
        return named(self.robots, name)


class _Named(Protocol):
    @property
    def name(self) -> str: ...


NamedT = TypeVar("NamedT", bound=_Named)


def named(items: Iterable[NamedT], name: str) -> NamedT:
    """The item called ``name`` (robots are unique by name); ``KeyError`` naming it otherwise.

    The one robot lookup of every stage: script, timeline and plan all find robots through it.
    """
    for item in items:
        if item.name == name:
            return item
    raise KeyError(f"no robot named {name!r}")
