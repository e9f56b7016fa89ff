"""The IR every stage shares: poses, robot types, the scene, segments, barriers, paths, profiles,
motions and parsed control strings.

Units: metres, seconds and compass degrees (north = 0 = +y, east = 90 = +x, clockwise positive)
unless a field name says otherwise. All types are frozen; use ``dataclasses.replace`` for updates.
Stages import these names from ``ccr.ir`` only, never from an earlier stage, so data flows one way
(``docs/architecture.md``).
"""

from ccr.ir.control import (
    SPEED_STEP,
    UNSHAPED,
    ControlPlan,
    EndMode,
    IntervalKind,
    StartMode,
    normalize_control,
    parse_control,
)
from ccr.ir.core import (
    ArcSpec,
    Barrier,
    Color,
    Footprint,
    ForbiddenArea,
    Gear,
    Instruction,
    PathMode,
    Pose,
    PoseSpec,
    ReferencePoint,
    RobotDecl,
    RobotType,
    Scene,
    Script,
    Segment,
    SegmentSpec,
    SpeedSettings,
    StraightSpec,
    Sync,
    WaitSpec,
    heading_difference,
    named,
)
from ccr.ir.motion import Motion, Profile
from ccr.ir.path import FloatArray, Path, PathPiece, PathSample, PathTable

__all__ = [
    "SPEED_STEP",
    "UNSHAPED",
    "ArcSpec",
    "Barrier",
    "Color",
    "ControlPlan",
    "EndMode",
    "FloatArray",
    "Footprint",
    "ForbiddenArea",
    "Gear",
    "Instruction",
    "IntervalKind",
    "Motion",
    "Path",
    "PathMode",
    "PathPiece",
    "PathSample",
    "PathTable",
    "Pose",
    "PoseSpec",
    "Profile",
    "ReferencePoint",
    "RobotDecl",
    "RobotType",
    "Scene",
    "Script",
    "Segment",
    "SegmentSpec",
    "SpeedSettings",
    "StartMode",
    "StraightSpec",
    "Sync",
    "WaitSpec",
    "heading_difference",
    "named",
    "normalize_control",
    "parse_control",
]
