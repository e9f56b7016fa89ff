"""The vocabulary: units, compass names, speed settings, control strings, path options."""

from __future__ import annotations

import pytest

import ccr
from ccr.frontend import run_source
from ccr.ir import ArcSpec, Instruction, PoseSpec, Script, StraightSpec, Sync, WaitSpec

HEADER = "from ccr import *\nscene(width=10, depth=5)\n"


def record(body: str) -> Script:
    return run_source(HEADER + body, "show.py")


def instructions(body: str) -> list[Instruction]:
    return [e for e in record(body).events if isinstance(e, Instruction)]


def test_compass_names() -> None:
    assert ccr.north == 0 and ccr.east == 90 and ccr.south == 180 and ccr.west == 270
    assert ccr.northEast == 45 and ccr.southEast == 135 and ccr.southWest == 225 and ccr.northWest == 315
    assert ccr.nne == 22.5 and ccr.ene == 67.5 and ccr.ese == 112.5 and ccr.sse == 157.5
    assert ccr.ssw == 202.5 and ccr.wsw == 247.5 and ccr.wnw == 292.5 and ccr.nnw == 337.5
    assert ccr.east + 1 == 91


def test_star_import_exports_the_reference_vocabulary() -> None:
    names = set(ccr.__all__)
    for name in ["robot", "color", "pose", "initialPose", "moveTo", "moveToBacking", "move", "moveBacking", "circleLeft", "circleRight", "circleLeftBacking", "circleRightBacking", "wait", "synchronize", "maxSpeed", "acceleration", "deceleration", "max", "std", "grid", "referencePoint", "forbiddenArea", "sw", "hsw", "sd", "m", "forward", "backward", "smart", "scene"]:
        assert name in names, name


def test_units_follow_the_scene() -> None:
    script = record('n = robot("N", color(1,2,3))\ninitialPose(n, -hsw/2, sd/2, south)\nmove(n, sw/10 + 0*m)\n')
    p = script.robots[0].initial_pose
    assert (p.x, p.y, p.heading) == (-2.5, 2.5, 180)
    (instr,) = script.events
    assert isinstance(instr, Instruction)
    assert isinstance(instr.spec, StraightSpec) and instr.spec.distance == 1.0


def test_both_pose_forms() -> None:
    a, b = instructions(
        'n = robot("N", color(1,2,3))\ninitialPose(n, pose(0, 1, north))\n'
        "moveTo(n, 1, 2, east)\nmoveTo(n, pose(1, 2, east))\n"
    )
    assert a.spec == b.spec


def test_path_options_and_control_strings() -> None:
    a, b, c, d = instructions(
        'n = robot("N", color(1,2,3))\ninitialPose(n, 0, 1, north)\n'
        'moveTo(n, 1, 2, east, "!")\nmoveTo(n, 1, 2, east, smart)\n'
        'moveTo(n, 1, 2, east, "=", backward)\nmoveToBacking(n, 0, 1, north)\n'
    )
    assert a.control.text == "!!" and isinstance(a.spec, PoseSpec) and a.spec.mode == "forward"
    assert isinstance(b.spec, PoseSpec) and b.spec.mode == "smart" and b.control.text is None
    assert isinstance(c.spec, PoseSpec) and c.spec.mode == "backward" and c.control.text == "=="
    assert isinstance(d.spec, PoseSpec) and d.spec.mode == "backward" and d.kind == "moveToBacking"


def test_circles_beyond_360() -> None:
    (instr,) = instructions('n = robot("N", color(1,2,3))\ninitialPose(n, 0, 1, north)\ncircleRight(n, 1, 36000)\n')
    assert instr.spec == ArcSpec(1.0, 36000.0, "right", 1)


def test_circle_variants() -> None:
    specs = [
        i.spec
        for i in instructions(
            'n = robot("N", color(1,2,3))\ninitialPose(n, 0, 1, north)\n'
            "circleRight(n, 1, 90)\ncircleLeft(n, 1, 90)\ncircleRightBacking(n, 1, 90)\ncircleLeftBacking(n, 1, 90)\n"
        )
    ]
    assert all(isinstance(s, ArcSpec) for s in specs)
    assert [(s.side, s.gear) for s in specs if isinstance(s, ArcSpec)] == [("right", 1), ("left", 1), ("right", -1), ("left", -1)]


def test_speed_settings_apply_to_later_instructions() -> None:
    a, b, c, d = instructions(
        'n = robot("N", color(1,2,3))\nf = robot("F", color(1,2,3))\n'
        "initialPose(n, 0, 1, north)\ninitialPose(f, 2, 1, north)\n"
        "move(n, 1)\nmaxSpeed(0.2)\nacceleration(f, 0.1)\nmove(n, 1)\nmove(f, 1)\nmaxSpeed(n, std)\nmove(n, 1)\n"
    )
    std = ccr.ev3.std_speed
    assert a.speed.max_speed == std
    assert b.speed.max_speed == 0.2 and c.speed.max_speed == 0.2
    assert c.speed.acceleration == 0.1 and b.speed.acceleration == ccr.ev3.std_acceleration
    assert d.speed.max_speed == std


def test_speed_beyond_the_robot_is_clamped_with_a_warning() -> None:
    script = record('n = robot("N", color(1,2,3))\ninitialPose(n, 0, 1, north)\nmaxSpeed(2)\nmove(n, 1)\n')
    (instr,) = script.events
    assert isinstance(instr, Instruction)
    assert instr.speed.max_speed == pytest.approx(ccr.ev3.max_speed)
    (warning,) = script.warnings
    assert warning.code == "limit" and warning.src[0].line == 5


def test_synchronize_all_and_some() -> None:
    script = record(
        'a = robot("A", color(1,2,3))\nb = robot("B", color(1,2,3))\nc = robot("C", color(1,2,3))\n'
        "initialPose(a, 0, 1, north)\ninitialPose(b, 1, 1, north)\ninitialPose(c, 2, 1, north)\n"
        "synchronize()\nsynchronize(a, c)\n"
    )
    syncs = [e for e in script.events if isinstance(e, Sync)]
    assert [s.robots for s in syncs] == [("A", "B", "C"), ("A", "C")]


def test_scene_furniture() -> None:
    script = record(
        "grid()\nreferencePoint(color(255,0,0), hsw/2, sd/2)\n"
        'forbiddenArea("green stuff", color(192,255,192), -hsw+0.5, sd-1.75, -hsw+3, sd-2)\n'
        'n = robot("N", color(1,2,3))\ninitialPose(n, 0, 1, north)\n'
    )
    assert script.scene.grid
    assert script.scene.reference_points[0].x == 2.5
    area = script.scene.forbidden_areas[0]
    assert area.bounds == (-4.5, 3.0, -2.0, 3.25)


def test_robot_with_a_type() -> None:
    script = record(
        'anna = robot("Anna", human, color(10, 10, 10))\nlamp = robot("Lamp", color(1,1,1), robotType(ev3, name="lamp", track_width=0.13))\n'
        "initialPose(anna, 0, 1, north)\ninitialPose(lamp, 1, 1, north)\nwait(anna, 1)\n"
    )
    assert script.robots[0].type.simulated_only
    assert script.robots[1].type.track_width == 0.13
    first = script.events[0]
    assert isinstance(first, Instruction) and isinstance(first.spec, WaitSpec)
