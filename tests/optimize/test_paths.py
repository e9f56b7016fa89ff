"""fit_path: exact instructions, fitted moves, degenerate cases, warnings, the cache."""

from __future__ import annotations

import math
from pathlib import Path as FsPath
from typing import Literal

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ccr.defaults import SIGMA_SHARE
from ccr.ir import ArcSpec, Gear, Path, PathMode, Pose, PoseSpec, Segment, StraightSpec
from ccr.ir.robot_types import EV3, HUMAN
from ccr.optimize.cache import PathCache
from ccr.optimize.paths import curvature_limits, fit_path, sigma_max
from ccr.optimize.steering import relative_target, shortest_word
from tests.optimize._pathcheck import SPEED, assert_feasible, end_errors, move_to
from tests.optimize._stress import stress_moves

K_MAX, S_MAX = curvature_limits(EV3)
R = EV3.min_turn_radius

poses = st.builds(
    Pose,
    st.floats(-5.0, 5.0),
    st.floats(0.0, 5.0),
    st.floats(0.0, 360.0),
)
modes = st.sampled_from(["forward", "backward", "smart"])


def _straight_end(start: Pose, gear: int, d: float) -> Pose:
    h = math.radians(start.heading)
    return Pose(start.x + gear * d * math.sin(h), start.y + gear * d * math.cos(h), start.heading)


def _arc_end(start: Pose, spec: ArcSpec) -> Pose:
    # Rotate the start about the centre (the lead's closed form).
    h = math.radians(start.heading)
    side = 1.0 if spec.side == "right" else -1.0
    cx = start.x + side * spec.radius * math.cos(h)
    cy = start.y - side * spec.radius * math.sin(h)
    turn = side * spec.gear * spec.angle  # compass degrees, clockwise positive
    a = math.radians(turn)
    dx, dy = start.x - cx, start.y - cy
    # A clockwise rotation by a (compass) in x-right, y-up coordinates.
    x = cx + dx * math.cos(a) + dy * math.sin(a)
    y = cy - dx * math.sin(a) + dy * math.cos(a)
    return Pose(x, y, start.heading + turn)


def _optimum(seg: Segment) -> float:
    """The Dubins / Reeds-Shepp length of a moveTo segment: no feasible path is shorter."""
    assert isinstance(seg.spec, PoseSpec)
    rel = relative_target(seg.start_pose, seg.spec.target)
    return shortest_word(rel, EV3.min_turn_radius, seg.spec.mode).length


def _wheel_rim_speeds(path: Path, v: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Both wheels' rim speeds (m/s) while ``path`` is driven at constant speed ``v``, every dt.

    Plain differential-drive kinematics from the sampled poses, no curvature formula: the
    heading rate comes from differencing the sampled heading.
    """
    s = np.arange(0.0, path.length, v * dt)
    smp = path.sample(s)
    omega = np.radians(np.diff(np.unwrap(smp.heading, period=360.0))) / dt  # rad/s, clockwise
    half = EV3.track_width / 2.0
    return v + omega * half, v - omega * half


def test_sigma_max_lets_the_curvature_change_use_its_share_of_the_wheel_acceleration() -> None:
    # A fitted S-bend swings its curvature at full rate; driven at the type's top speed, the
    # wheels' speed change from that swing alone is SIGMA_SHARE of the motor's acceleration limit
    # (measured by differencing the wheels' speeds over the sampled path, not by the formula).
    seg = move_to(Pose(0.0, 1.0, 0.0), Pose(0.6, 3.0, 0.0), "forward")
    path, _ = fit_path(seg, EV3)
    assert any(p.k_start != p.k_end for p in path.pieces)  # it has clothoids
    dt = 1e-4
    left, right = _wheel_rim_speeds(path, EV3.max_speed, dt)
    worst = max(np.max(np.abs(np.diff(left))), np.max(np.abs(np.diff(right)))) / dt
    assert worst == pytest.approx(SIGMA_SHARE * EV3.max_acceleration, rel=0.02)
    # The derived bound itself: a full swing between the curvature bounds at the EV3's rate.
    assert 2.0 * K_MAX / sigma_max(EV3) == pytest.approx(0.188, abs=0.001)


@pytest.mark.parametrize("gear", [1, -1])
def test_straight_is_one_exact_line(gear: Gear) -> None:
    start = Pose(1.0, 2.0, 30.0)
    end = _straight_end(start, gear, 2.0)
    seg = Segment("n", 0, "move", None, start, end, StraightSpec(2.0, gear), SPEED)
    path, diags = fit_path(seg, EV3)
    assert diags == [] and len(path.pieces) == 1 and path.length == pytest.approx(2.0)
    pos, dh = end_errors(path, end)
    assert pos < 1e-9 and dh < 1e-9


@pytest.mark.parametrize(
    ("side", "gear", "angle"),
    [("right", 1, 90.0), ("left", 1, 90.0), ("right", -1, 200.0), ("left", -1, 45.0), ("right", 1, 36000.0)],
)
def test_arc_is_one_exact_piece(side: Literal["left", "right"], gear: Gear, angle: float) -> None:
    start = Pose(-1.0, 2.5, 10.0)
    spec = ArcSpec(1.0, angle, side, gear)
    end = _arc_end(start, spec)
    seg = Segment("n", 0, "circleRight", None, start, end, spec, SPEED)
    path, diags = fit_path(seg, EV3)
    assert diags == []
    assert path.length == pytest.approx(math.radians(angle))
    pos, dh = end_errors(path, end)
    assert pos < 1e-6 and dh < 1e-6


def test_arc_tighter_than_the_type_is_a_limit_error() -> None:
    start = Pose(0.0, 1.0, 0.0)
    spec = ArcSpec(0.1, 90.0, "right", 1)
    seg = Segment("n", 0, "circleRight", None, start, _arc_end(start, spec), spec, SPEED)
    _, diags = fit_path(seg, EV3)
    assert len(diags) == 1 and diags[0].severity == "error" and diags[0].code == "limit"
    assert "0.25" in diags[0].message
    _, ok = fit_path(seg, HUMAN)  # a human turns tighter
    assert ok == []


@pytest.mark.parametrize("mode", ["forward", "backward", "smart"])
def test_coincident_poses_stand_still(mode: PathMode) -> None:
    p = Pose(1.0, 1.0, 45.0)
    for target in (p, Pose(1.0, 1.0, 405.0), Pose(1.0 + 1e-12, 1.0, 45.0)):
        path, diags = fit_path(move_to(p, target, mode), EV3)
        assert path.length == 0.0 and diags == []
        assert len(path.pieces) == 1


@pytest.mark.parametrize(("mode", "gear"), [("forward", 1), ("backward", -1), ("smart", 1), ("smart", -1)])
def test_pure_straight(mode: PathMode, gear: int) -> None:
    start = Pose(0.0, 1.0, 90.0)
    target = _straight_end(start, gear, 3.0)
    if mode != "smart" and (mode == "forward") != (gear == 1):
        pytest.skip("a one-gear move cannot go straight the other way")
    path, _ = fit_path(move_to(start, target, mode), EV3)
    assert path.length == pytest.approx(3.0, abs=1e-6)
    assert_feasible(path, K_MAX, S_MAX)


@pytest.mark.parametrize("mode", ["forward", "backward"])
def test_pure_u_turn_is_a_half_circle(mode: PathMode) -> None:
    # Heading east, the centre on the right (south) for forward, 2r across, facing west.
    start = Pose(0.0, 2.0, 90.0)
    target = Pose(0.0, 2.0 - 2 * R, 270.0)
    path, diags = fit_path(move_to(start, target, mode), EV3)
    pos, dh = end_errors(path, target)
    assert pos < 1e-3 and dh < 0.1
    assert_feasible(path, K_MAX, S_MAX)
    if mode == "forward":
        # Curvature may jump at the start and end, so a half circle is feasible as it is.
        assert path.length == pytest.approx(math.pi * R, rel=1e-6)
        assert diags == []


def test_turn_on_the_spot_request() -> None:
    start = Pose(0.0, 2.0, 0.0)
    target = Pose(0.0, 2.0, 90.0)
    for mode in ("forward", "backward", "smart"):
        path, _ = fit_path(move_to(start, target, mode), EV3)
        pos, dh = end_errors(path, target)
        assert pos < 1e-3 and dh < 0.1
        assert_feasible(path, K_MAX, S_MAX)


def test_loop_warning_with_advice() -> None:
    start = Pose(0.0, 2.0, 0.0)
    target = Pose(0.0, 2.1, 0.0)  # 10 cm ahead is easy; 10 cm behind needs a loop
    _, ok = fit_path(move_to(start, target, "forward"), EV3)
    assert ok == []
    behind = Pose(0.0, 1.9, 0.0)
    _, diags = fit_path(move_to(start, behind, "forward"), EV3)
    assert [d.code for d in diags] == ["path"] and diags[0].severity == "warning"
    assert "moveToBacking" in diags[0].message and "intermediate pose" in diags[0].message
    _, smart = fit_path(move_to(start, behind, "smart"), EV3)
    assert smart == []


def test_fit_is_not_shorter_than_the_reeds_shepp_optimum() -> None:
    seg = move_to(Pose(0.0, 1.0, 0.0), Pose(2.0, 3.0, 180.0), "smart")
    path, _ = fit_path(seg, EV3)
    assert path.length >= _optimum(seg) - 1e-9


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(poses, poses, modes)
def test_fitted_paths_are_feasible_exact_and_not_shorter_than_optimal(
    start: Pose, target: Pose, mode: PathMode
) -> None:
    seg = move_to(start, target, mode)
    path, diags = fit_path(seg, EV3)
    assert not [d for d in diags if d.severity == "error"]
    pos, dh = end_errors(path, target)
    assert pos <= 1e-3 and dh <= 0.1
    assert not any("failed" in d.message for d in diags)  # no fallback path
    assert_feasible(path, K_MAX, S_MAX)
    optimum = _optimum(seg)
    # The fit meets the target to within its end tolerance, so for moves of a few micrometres it
    # solves a slightly easier problem and may come out shorter than the exact optimum (seen: a
    # 10 um move with 0.004 deg of turn). Compare only where the tolerance cannot matter.
    if path.length > 0.0 and optimum > 0.01:
        assert path.length >= optimum - 1e-6


def test_cache_hits_share_rigid_motions(tmp_path: FsPath) -> None:
    cache = PathCache(tmp_path)
    a = move_to(Pose(0.0, 1.0, 0.0), Pose(1.0, 2.0, 90.0), "smart")
    p1, _ = fit_path(a, EV3, cache)
    assert (cache.hits, cache.misses) == (0, 1)
    p2, _ = fit_path(a, EV3, cache)
    assert cache.hits == 1 and p2 == p1
    # The same move turned by 90 degrees and shifted: same relative move, same entry.
    b = move_to(Pose(2.0, 3.0, 90.0), Pose(3.0, 2.0, 180.0), "smart")
    p3, _ = fit_path(b, EV3, cache)
    assert cache.hits == 2 and p3.pieces == p1.pieces
    pos, dh = end_errors(p3, Pose(3.0, 2.0, 180.0))
    assert pos < 1e-3 and dh < 0.1
    # A fresh cache object on the same directory reads the entries from disk.
    again = PathCache(tmp_path)
    p4, _ = fit_path(a, EV3, again)
    assert again.hits == 1 and p4.pieces == p1.pieces
    # Another mode or type is another entry.
    fit_path(move_to(Pose(0.0, 1.0, 0.0), Pose(1.0, 2.0, 90.0), "forward"), EV3, again)
    fit_path(a, HUMAN, again)
    assert again.misses == 2


def test_cache_survives_garbage(tmp_path: FsPath) -> None:
    cache = PathCache(tmp_path)
    seg = move_to(Pose(0.0, 1.0, 0.0), Pose(1.0, 2.0, 90.0), "forward")
    first, _ = fit_path(seg, EV3, cache)
    for f in tmp_path.rglob("*.json"):
        f.write_text("{not json")
    path, _ = fit_path(seg, EV3, cache)
    assert (cache.misses, cache.dropped) == (2, 1)
    assert path.pieces == first.pieces


def _check_stress(full: bool, mode: PathMode) -> None:
    """Every stress move fits without fallback: feasible, curvature continuous, exact end."""
    failures = []
    for category, start, target in stress_moves(full):
        path, diags = fit_path(move_to(start, target, mode), EV3)
        pos, dh = end_errors(path, target)
        try:
            assert not any("failed" in d.message for d in diags), "fallback"
            assert pos <= 1e-3 and dh <= 0.1, f"end off by {pos} m, {dh} deg"
            assert_feasible(path, K_MAX, S_MAX)
            # No stop without travel at either end (an inner one may license a curvature jump).
            phases = path.phases()
            if len(phases) > 1:
                assert phases[0][1] - phases[0][0] >= 1e-5, "empty first phase"
                assert phases[-1][1] - phases[-1][0] >= 1e-5, "empty last phase"
        except AssertionError as exc:
            failures.append((category, start, target, str(exc)))
    assert failures == []


@pytest.mark.parametrize("mode", ["forward", "backward", "smart"])
def test_stress_moves_fit_without_fallback(mode: PathMode) -> None:
    _check_stress(False, mode)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["forward", "backward", "smart"])
def test_full_stress_set_fits_without_fallback(mode: PathMode) -> None:
    _check_stress(True, mode)


def test_empty_phases_are_dropped_only_where_harmless() -> None:
    from ccr.ir import PathPiece as P
    from ccr.optimize.cc_fit import drop_empty_phases

    # A trailing cusp without travel goes.
    assert drop_empty_phases((P(1, 0.5, 0.0, 0.0), P(-1, 1e-11, 0.0, 0.0))) == (P(1, 0.5, 0.0, 0.0),)
    # An inner one goes if the curvature is continuous across it ...
    kept = drop_empty_phases((P(1, 0.5, 0.0, 1.0), P(-1, 1e-11, 2.0, 2.0), P(1, 0.5, 1.0, 1.0)))
    assert [p.gear for p in kept] == [1, 1]
    # ... and stays if it is the stop that licenses a curvature jump.
    jump = (P(1, 0.5, 0.0, 1.0), P(-1, 1e-11, 2.0, 2.0), P(1, 0.5, -1.0, -1.0))
    assert drop_empty_phases(jump) == jump
