"""Robot types as data: the reference's EV3 robots, a human performer, and calibration.

A technician calibrates a type by deriving a new one (``calibrated(ev3, track_width=0.121)``) or
by loading a JSON file with the same field names (``load_robot_type("nille.json")``); see
``docs/robot-types.md``.
"""

from __future__ import annotations

import json
import math
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

from ccr.ir.core import Footprint, RobotType

#: The reference's robots: LEGO EV3 differential drives on 56 mm education-set tyres, limited by
#: design to car-like curvature (they "only turn left or right within a certain limited angle").
#: 800 deg/s leaves the EV3 large motor's speed regulation headroom below its ~1050 deg/s no-load
#: speed; the track width is the axle track of the EV3 driving base.
EV3 = RobotType(
    name="ev3",
    wheel_diameter=0.056,
    track_width=0.120,
    min_turn_radius=0.25,
    max_wheel_speed=800.0,
    max_wheel_acceleration=1600.0,
    max_jerk=4.0,
    std_speed=0.25,
    std_acceleration=0.3,
    std_deceleration=0.3,
    footprint=Footprint(length=0.30, width=0.22, offset=0.03),
    description="LEGO EV3 stage robot, 56 mm wheels, car-like turning",
)

#: A human performer, simulated and verified like a robot but never deployed.  Humans turn on
#: the spot; a small radius keeps the same path machinery.  The nominal wheel makes one metre per
#: revolution so that "wheel" figures read directly as metres.
HUMAN = RobotType(
    name="human",
    wheel_diameter=1.0 / math.pi,
    track_width=0.30,
    min_turn_radius=0.10,
    max_wheel_speed=540.0,
    max_wheel_acceleration=720.0,
    max_jerk=10.0,
    std_speed=1.0,
    std_acceleration=1.0,
    std_deceleration=1.0,
    footprint=Footprint(length=0.40, width=0.50, offset=0.0),
    simulated_only=True,
    description="human performer (simulated only)",
)

BUILTIN_TYPES: dict[str, RobotType] = {t.name: t for t in (EV3, HUMAN)}


def calibrated(base: RobotType, **changes: Any) -> RobotType:
    """A copy of ``base`` with measured values replaced, checked for sense."""
    known = {f.name for f in fields(RobotType)}
    unknown = sorted(set(changes) - known)
    if unknown:
        raise ValueError(
            f"unknown robot type field(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}"
        )
    if "footprint" in changes and isinstance(changes["footprint"], dict):
        changes["footprint"] = Footprint(**changes["footprint"])
    new = replace(base, **changes)
    validate_robot_type(new)
    return new


def validate_robot_type(rtype: RobotType) -> None:
    """Raise ``ValueError`` with a sentence if a field is impossible."""
    positive = (
        "wheel_diameter",
        "track_width",
        "min_turn_radius",
        "max_wheel_speed",
        "max_wheel_acceleration",
        "max_jerk",
        "std_speed",
        "std_acceleration",
        "std_deceleration",
    )
    for name in positive:
        value = getattr(rtype, name)
        if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise ValueError(f"robot type {rtype.name!r}: {name} must be a positive number, not {value!r}")
    fp = rtype.footprint
    if fp.length <= 0 or fp.width <= 0:
        raise ValueError(f"robot type {rtype.name!r}: the footprint needs a positive length and width")


def load_robot_type(path: str | Path, base: RobotType = EV3) -> RobotType:
    """A type from a JSON file whose keys are ``RobotType`` field names; missing keys keep ``base``'s."""
    data = json.loads(Path(path).read_text(encoding="utf-8"))
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object of robot type fields")
    try:
        return calibrated(base, **data)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
