"""``=`` joins keep their speed through a ``moveTo``: its fit meets the neighbour's curvature.

The chains are compiled through the whole pipeline, as a user meets them, and the plan's own
state is read at every ``=`` join.  The speed a join should keep (the "asked" speed) is the
move's set top speed, capped by what the outer wheel allows on the curvature there:
``max_speed / (1 + |k| b/2)`` (plain differential-drive kinematics).
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path as FsPath

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ccr.compile import compile_source
from ccr.ir import Path, PathPiece, Pose, PoseSpec, RobotType, Segment, SpeedSettings, StraightSpec
from ccr.ir.control import parse_control
from ccr.ir.robot_types import EV3
from ccr.optimize.cache import PathCache
from ccr.optimize.cc_fit import Joins, fit_continuous
from ccr.optimize.paths import curvature_limits, end_pin, fit_path, start_pin
from ccr.optimize.profiles import profile_chain
from ccr.schedule import Plan, PlannedSegment
from tests.optimize._pathcheck import SPEED, assert_feasible, end_errors, move_to

K_MAX, S_MAX = curvature_limits(EV3)

HEADER = """from ccr import *
scene(width=10, depth=5)
nille = robot("Nille", color(255, 128, 128))
"""
#: The reference's own smooth concatenation (section "Fine-tuning movements").
REFERENCE = """initialPose(nille, hsw/2, 0, north)
moveTo(nille, hsw/2, 3, north, "=")
circleRight(nille, 1, 90, "=")
moveTo(nille, hsw/2+2, 4, east, "=")
"""
#: A chain through turning moveTos: each one turns at the tightest radius next to the straight.
TURNING = """initialPose(nille, hsw/2, 0, north)
moveTo(nille, hsw/2+1, 2, east, "=")
move(nille, 1, "=")
moveTo(nille, hsw/2+3, 0.5, south, "=")
"""
#: At the top speed the reference chain's joins need continuous curvature too: a jump of 1/m
#: caps a join at 0.26 m/s.  (The turning chain at top speed hands over at the next move's
#: tightest-curve limit, 0.315 m/s: the profile's hand-over rule, not the join, decides that.)
CHAINS = {
    "reference": REFERENCE,
    "reference-max": "maxSpeed(max)\n" + REFERENCE,
    "turning": TURNING,
}
#: The share of the asked speed every join keeps (issue 8: at least 90 %).
KEEP = 0.9


def _asked(rtype: RobotType, planned: PlannedSegment, curvature: float) -> float:
    return min(planned.segment.speed.max_speed, rtype.max_speed / (1.0 + abs(curvature) * rtype.track_width / 2.0))


def join_speeds(plan: Plan) -> list[tuple[str, float, float]]:
    """Per ``=`` join of the first robot: (joint, speed there m/s, asked speed m/s)."""
    robot = plan.robots[0]
    rtype = robot.decl.type
    out = []
    for before, after in itertools.pairwise(robot.segments):
        if before.segment.control.end != "handover" or after.segment.control.start != "carry":
            continue
        state = robot.state_at(np.array([before.t_end]))
        asked = _asked(rtype, before, float(state.curvature[0]))
        out.append((f"{before.segment.kind} -> {after.segment.kind}", abs(float(state.v[0])), asked))
    return out


@pytest.mark.parametrize("name", sorted(CHAINS))
def test_every_join_keeps_ninety_percent_of_the_asked_speed(name: str) -> None:
    result = compile_source(HEADER + CHAINS[name], f"{name}.py")
    joins = join_speeds(result.plan)
    assert len(joins) == 2
    for joint, speed, asked in joins:
        assert speed >= KEEP * asked, f"{name}: {joint} at {speed:.3f} m/s, asked {asked:.3f}"
    # The path is continuous in curvature at the joins, so no wheel speed steps there.
    segments = result.plan.robots[0].segments
    for before, after in itertools.pairwise(segments):
        assert before.motion.path is not None and after.motion.path is not None
        b, a = end_pin(before.motion.path), start_pin(after.motion.path)
        assert b is not None and a is not None and b == a
    assert [d for d in result.diagnostics if d.code == "limit"] == []


def test_the_speed_stays_up_around_each_join() -> None:
    # Not only at the instant of the join: within a metre either side the robot never drops
    # below 90 % of the asked speed at the slowest curvature it drives there.
    result = compile_source(HEADER + TURNING, "turning.py")
    robot = result.plan.robots[0]
    for before in robot.segments[:-1]:
        t = np.linspace(before.t_end - 1.0 / 0.25, before.t_end + 1.0 / 0.25, 801)
        state = robot.state_at(t)
        asked = min(_asked(robot.decl.type, before, float(k)) for k in state.curvature)
        assert np.min(np.abs(state.v)) >= KEEP * asked


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.floats(-3.0, 3.0),
    st.floats(-3.0, 3.0),
    st.floats(-math.pi, math.pi),
    st.sampled_from([None, 0.0, 1.0, -4.0, 4.0, 2.5]),
    st.sampled_from([None, 0.0, -1.0, 4.0, -2.0]),
)
def test_pinned_fits_meet_their_pins_and_stay_feasible(
    ahead: float, left: float, yaw: float, k_start: float | None, k_end: float | None
) -> None:
    joins = Joins(None if k_start is None else (1, k_start), None if k_end is None else (1, k_end))
    pieces = fit_continuous((ahead, left, yaw), "forward", K_MAX, S_MAX, joins)
    # fit_path would fall back to the free fit, but on a stage-sized move a pinned one exists.
    assert pieces is not None
    start = Pose(0.0, 0.0, 90.0)  # the start frame: facing +x
    path = Path(start, pieces)
    assert_feasible(path, K_MAX, S_MAX)
    target = Pose(ahead, left, 90.0 - math.degrees(yaw))
    pos, dh = end_errors(path, target)
    assert pos <= 1e-3 and dh <= 0.1
    if k_start is not None:
        assert start_pin(path) == (1, k_start)
    if k_end is not None:
        assert end_pin(path) == (1, k_end)


def test_pinned_fits_are_found_for_the_chains_moves() -> None:
    # Every moveTo of both chains is fitted with its pins (no fallback to a jump).
    for rel, joins in (
        ((3.0, 0.0, 0.0), Joins(None, (1, 1.0))),
        ((1.0, 0.0, 0.0), Joins((1, 1.0), None)),
        ((2.0, -1.0, -math.pi / 2), Joins(None, (1, 0.0))),
    ):
        assert fit_continuous(rel, "forward", K_MAX, S_MAX, joins) is not None


def test_pins_are_part_of_the_cache_key(tmp_path: FsPath) -> None:
    cache = PathCache(tmp_path)
    seg = move_to(Pose(0.0, 1.0, 0.0), Pose(0.0, 3.0, 0.0))
    free, _ = fit_path(seg, EV3, cache)
    pinned, _ = fit_path(seg, EV3, cache, Joins(None, (1, 1.0)))
    assert (cache.hits, cache.misses) == (0, 2)
    assert end_pin(free) == (1, 0.0) and end_pin(pinned) == (1, 1.0)
    again, _ = fit_path(seg, EV3, cache, Joins(None, (1, 1.0)))
    assert cache.hits == 1 and again.pieces == pinned.pieces


def _line_segment(index: int, start: Pose, length: float, control: str) -> Segment:
    h = math.radians(start.heading)
    end = Pose(start.x + length * math.sin(h), start.y + length * math.cos(h), start.heading)
    return Segment("nille", index, "move", None, start, end, StraightSpec(length, 1), SPEED, parse_control(control))


def test_slow_join_advice_fits_the_case() -> None:
    # Two exact moves: the advice is a moveTo, and following it keeps the speed.
    jump = HEADER + 'initialPose(nille, 0, 1, north)\nmove(nille, 2, "=")\ncircleRight(nille, 0.25, 90, "=")\n'
    notes = [d for d in compile_source(jump, "jump.py").diagnostics if d.code == "limit"]
    assert len(notes) == 1 and "by a moveTo to the same pose" in notes[0].message
    advised = HEADER + 'initialPose(nille, 0, 1, north)\nmoveTo(nille, 0, 3, north, "=")\ncircleRight(nille, 0.25, 90, "=")\n'
    result = compile_source(advised, "advised.py")
    assert [d for d in result.diagnostics if d.code == "limit"] == []
    (_, speed, asked), = join_speeds(result.plan)
    assert speed >= KEEP * asked
    # A moveTo whose path still jumps at the join (here: handed a path by hand) is not told to
    # use a moveTo.
    start = Pose(0.0, 1.0, 90.0)
    turn = Path(start, (PathPiece(1, 0.4, 4.0, 4.0),))
    moved = Segment(
        "nille", 0, "moveTo", None, start, turn.end_pose(), PoseSpec(turn.end_pose(), "forward"), SPEED,
        parse_control("="),
    )
    line = _line_segment(1, turn.end_pose(), 1.0, "=")
    _, diags = profile_chain([moved, line], [turn, Path(line.start_pose, (PathPiece(1, 1.0, 0.0, 0.0),))], EV3, [False, False])
    assert len(diags) == 1 and "moveTo to the same pose" not in diags[0].message
    assert "intermediate pose" in diags[0].message


def test_speed_settings_are_what_the_asked_speed_reads() -> None:
    # The chains run at the type's standard speed unless maxSpeed(max) says otherwise.
    std = compile_source(HEADER + REFERENCE, "std.py").plan.robots[0].segments[0].segment.speed
    top = compile_source(HEADER + CHAINS["reference-max"], "max.py").plan.robots[0].segments[0].segment.speed
    assert isinstance(std, SpeedSettings) and std.max_speed == pytest.approx(EV3.std_speed)
    assert top.max_speed == pytest.approx(EV3.max_speed)
