"""Limit checks: speeds, accelerations and curvature beyond the robot type."""

from __future__ import annotations

import pytest

from ccr.ir.robot_types import EV3
from ccr.verify.limits import check_limits
from tests.verify.plan_builder import make_plan, robot


def test_within_limits_is_clean() -> None:
    a = robot("Nille", (0.0, 1.0, 0.0), [("move", 1.0, 0.3), ("circleLeft", 0.5, 90.0, 0.3)],
              accel=0.5)
    assert check_limits(make_plan([a])) == []


def test_too_fast() -> None:
    assert EV3.max_speed == pytest.approx(0.391, abs=1e-3)
    a = robot("Nille", (0.0, 1.0, 0.0), [("move", 1.0, 0.3), ("move", 1.0, 0.6)], accel=0.5,
              line0=20)
    diags = check_limits(make_plan([a]))
    assert {d.code for d in diags} == {"limit"}
    assert all(d.severity == "error" for d in diags)
    assert all(str(d.src[0]) == "show.py:21" for d in diags)
    speed = [d for d in diags if "speed 0.60 m/s exceeds" in d.message]
    assert len(speed) == 1
    assert "wheel speed" in " ".join(d.message for d in diags)
    # Over the limit only once faster than 0.391 m/s: 0.18 s into accelerating from rest at
    # 0.5 m/s^2 on the second move, which starts after the first's 3.93 s.
    (sp,) = speed
    first_end = 1.0 / 0.3 + 0.3 / 0.5
    assert sp.t_start == pytest.approx(first_end + EV3.max_speed * 1.01 / 0.5, abs=0.03)


def test_too_hard_acceleration() -> None:
    a = robot("Nille", (0.0, 1.0, 0.0), [("move", 1.0, 0.3)], accel=3.0)
    diags = check_limits(make_plan([a]))
    acc = [d for d in diags if d.message.startswith("Nille: acceleration")]
    # One episode while speeding up and one while braking.
    assert len(acc) == 2
    assert "3.00 m/s^2" in acc[0].message


def test_too_tight_a_circle() -> None:
    a = robot("Nille", (0.0, 1.0, 0.0), [("circleRight", 0.1, 90.0, 0.1)], accel=0.2, line0=7)
    diags = check_limits(make_plan([a]))
    (curv,) = [d for d in diags if "turning radius" in d.message]
    assert "10.0 cm is tighter than the ev3 minimum of 25.0 cm" in curv.message
    assert str(curv.src[0]) == "show.py:7"


def test_one_diagnostic_per_episode() -> None:
    moves = [("move", 1.0, 0.6), ("move", 0.5, 0.3), ("move", 1.0, 0.6)]
    a = robot("Nille", (0.0, 1.0, 0.0), moves, accel=0.5)
    speed = [d for d in check_limits(make_plan([a])) if "Nille: speed" in d.message]
    assert [str(d.src[0]) for d in speed] == ["show.py:10", "show.py:12"]


def test_tolerance() -> None:
    v = EV3.max_speed * 1.005
    a = robot("Nille", (0.0, 1.0, 0.0), [("move", 1.0, v)], accel=0.5)
    plan = make_plan([a])
    assert not [d for d in check_limits(plan) if "Nille: speed" in d.message]
    assert [d for d in check_limits(plan, tolerance=0.0) if "Nille: speed" in d.message]
