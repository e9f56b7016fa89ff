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


#: The sensible range of every number of a robot type: (lowest, highest, unit). A value outside it
#: is a typing mistake (a wheel in millimetres, a speed in deg/min), and a non-finite or absurd
#: value would reach the collision library and the solvers, which do not survive it.  The ranges
#: are documented in docs/decisions.md ("Bad input").
NUMBER_RANGES: dict[str, tuple[float, float, str]] = {
    "wheel_diameter": (0.005, 2.0, "m"),
    "track_width": (0.01, 5.0, "m"),
    "min_turn_radius": (0.001, 100.0, "m"),
    "max_wheel_speed": (1.0, 20000.0, "deg/s"),
    "max_wheel_acceleration": (1.0, 200000.0, "deg/s²"),
    "max_jerk": (0.01, 1000.0, "m/s³"),
    "std_speed": (0.001, 100.0, "m/s"),
    "std_acceleration": (0.001, 100.0, "m/s²"),
    "std_deceleration": (0.001, 100.0, "m/s²"),
}
#: The footprint's ranges; ``offset`` may be negative (the outline's centre behind the axle).
FOOTPRINT_RANGES: dict[str, tuple[float, float, str]] = {
    "length": (0.01, 10.0, "m"),
    "width": (0.01, 10.0, "m"),
    "offset": (-10.0, 10.0, "m"),
}
#: The longest type name and description (characters).
MAX_NAME_LENGTH = 100
MAX_DESCRIPTION_LENGTH = 1000


def calibrated(base: RobotType, **changes: Any) -> RobotType:
    """A copy of ``base`` with measured values replaced, checked for sense."""
    known = {f.name for f in fields(RobotType)}
    unknown = sorted(set(changes) - known)
    if unknown:
        raise ValueError(
            f"unknown robot type field(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}"
        )
    if "footprint" in changes:
        changes["footprint"] = _footprint(changes["footprint"])
    new = replace(base, **changes)
    validate_robot_type(new)
    return new


def _footprint(value: object) -> Footprint:
    if isinstance(value, Footprint):
        return value
    if not isinstance(value, dict):
        raise ValueError(
            "footprint must be an object with length, width and offset (metres), "
            f"not {type(value).__name__} {value!r}"
        )
    unknown = sorted(set(value) - set(FOOTPRINT_RANGES))
    if unknown:
        raise ValueError(f"unknown footprint field(s) {', '.join(map(str, unknown))}; known: length, width, offset")
    missing = sorted({"length", "width"} - set(value))
    if missing:
        raise ValueError(f"the footprint needs {' and '.join(missing)} (metres)")
    numbers = {key: _checked_number(f"footprint {key}", value[key], FOOTPRINT_RANGES[key]) for key in value}
    return Footprint(**numbers)


def _checked_number(what: str, value: object, bounds: tuple[float, float, str]) -> float:
    """``value`` as a float if it is a real number in ``bounds``; a sentence otherwise."""
    low, high, unit = bounds
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{what} must be a number ({unit}), not {type(value).__name__} {value!r}")
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not math.isfinite(number) or not low <= number <= high:
        raise ValueError(f"{what} must lie in {low:g}..{high:g} {unit}, not {_short(value)}")
    return number


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 40 else f"{text[:20]}...({len(text)} characters)"


def validate_robot_type(rtype: RobotType) -> None:
    """Raise ``ValueError`` with a sentence if a field has the wrong type or is out of range.

    Every type that passes serialises into a plan that ``ccr/schemas/plan.schema.json`` accepts.
    """
    name = rtype.name
    if not isinstance(name, str) or not name.strip() or len(name) > MAX_NAME_LENGTH or not name.isprintable():
        raise ValueError(
            f"a robot type's name must be one line of printable text (at most {MAX_NAME_LENGTH} "
            f"characters), not {_short(name)}"
        )
    for field_name, bounds in NUMBER_RANGES.items():
        _checked_number(f"robot type {name!r}: {field_name}", getattr(rtype, field_name), bounds)
    footprint = rtype.footprint
    if not isinstance(footprint, Footprint):
        raise ValueError(f"robot type {name!r}: footprint must be a Footprint or an object, not {_short(footprint)}")
    for key, bounds in FOOTPRINT_RANGES.items():
        _checked_number(f"robot type {name!r}: footprint {key}", getattr(footprint, key), bounds)
    if not isinstance(rtype.simulated_only, bool):
        raise ValueError(
            f"robot type {name!r}: simulated_only must be True or False, not {_short(rtype.simulated_only)}"
        )
    if not isinstance(rtype.description, str) or len(rtype.description) > MAX_DESCRIPTION_LENGTH:
        raise ValueError(
            f"robot type {name!r}: description must be text of at most {MAX_DESCRIPTION_LENGTH} characters"
        )
    _check_standard_within_limits(rtype)
    if rtype.drift is not None:
        # The drift of verification: a fraction, as --drift (each segment takes d(1-e)..d(1+e)).
        _checked_number(f"robot type {name!r}: drift", rtype.drift, (0.0, 0.99, "(a fraction, e.g. 0.05)"))


def _check_standard_within_limits(rtype: RobotType) -> None:
    """The standard values are settings the robot must be able to drive."""
    for field_name, top, what in (
        ("std_speed", rtype.max_speed, "max_speed (from max_wheel_speed and wheel_diameter)"),
        ("std_acceleration", rtype.max_acceleration, "max_acceleration (from max_wheel_acceleration)"),
        ("std_deceleration", rtype.max_acceleration, "max_acceleration (from max_wheel_acceleration)"),
    ):
        value = getattr(rtype, field_name)
        if value > top * (1 + 1e-9):
            raise ValueError(
                f"robot type {rtype.name!r}: {field_name} {value:g} exceeds its {what}, {top:.4g}; "
                "lower it or raise the limit"
            )


def load_robot_type(path: str | Path, base: RobotType = EV3) -> RobotType:
    """A type from a JSON file whose keys are ``RobotType`` field names; missing keys keep ``base``'s.

    Raises ``ValueError`` naming the file for unreadable JSON, a non-finite number (JSON's
    ``NaN``/``Infinity`` extensions are refused) or a field out of range.
    """
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8-sig"), parse_constant=_no_constant)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not UTF-8 text ({exc})") from None
    except ValueError as exc:  # a NaN or Infinity constant
        raise ValueError(f"{path}: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object of robot type fields")
    try:
        return calibrated(base, **data)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: {exc}") from None


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number a robot type can hold; give a finite number")
