"""The player's gyro fusion on whole-degree readings, in process (no sysfs, no real time).

The EV3 gyro reports whole degrees: a bias learnt from two readings is off by up to a degree over
the time between them, and any one reading is up to half a degree (plus noise) off.  These tests
feed the pose filter the plant's gyro (bias, noise, whole degrees) and check what it learns.
"""

from __future__ import annotations

import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ccr.targets.ev3 import player
from ccr.targets.ev3.table import robot_table
from tests.targets.shows import SHORT, plan_of

DT = 0.02


def _filter(heading: float = 90.0) -> player.PoseFilter:
    plan = plan_of(SHORT)
    table = player.Table(robot_table(plan, plan["robots"][0], {"Bot": {"gyro_port": "2"}}))
    return player.PoseFilter(table, (0.0, 0.0, player.compass_to_math(heading)))


def _reading(rng: random.Random, turned: float, bias: float, t: float, noise: float) -> float:
    """What an EV3 gyro shows: the angle turned plus its drift and noise, rounded to a degree."""
    return float(round(turned + bias * t + rng.gauss(0.0, noise)))


def _stand(
    f: player.PoseFilter,
    rng: random.Random,
    t0: float,
    seconds: float,
    bias: float,
    noise: float,
    turned: float = 0.0,
    wheels: tuple[float, float] = (0.0, 0.0),
) -> float:
    t = t0
    while t < t0 + seconds - 1e-9:
        f.predict(t, DT if t > 0.0 else 0.0, wheels[0], wheels[1], _reading(rng, turned, bias, t, noise))
        t += DT
    return t


@settings(max_examples=10, deadline=None)
@given(bias=st.floats(-0.3, 0.3), seed=st.integers(0, 10**6))
def test_the_bias_learnt_in_a_warm_up_is_far_finer_than_a_degree_over_the_warm_up(bias: float, seed: int) -> None:
    # Six seconds at 50 Hz, the test bench's warm-up, with the plant's 0.3 degree noise: two
    # readings' difference could be a degree off (0.2 deg/s over five seconds); a line through
    # 300 readings is within a few hundredths (its standard error is about 0.015 deg/s).
    f = _filter()
    _stand(f, random.Random(seed), 0.0, 6.0, bias, 0.3)
    assert abs(f.gyro_bias - bias) <= 0.06, (f.gyro_bias, bias)
    # ... and the heading is still the initial pose's: no rounded reading pulled it away.
    assert abs(math.degrees(player.wrap(f.theta - player.compass_to_math(90.0)))) <= 0.2


def _worst_over_stops(seed: int) -> float:
    """Warm up, then twenty short moves (the encoders count, nothing turns) each followed by a
    1.5 s standstill: the worst heading error at a standstill (deg)."""
    rng = random.Random(seed)
    bias = rng.uniform(-0.3, 0.3)
    f = _filter()
    t = _stand(f, rng, 0.0, 6.0, bias, 0.3)
    worst, wheel = 0.0, 0.0
    for _ in range(20):
        for _step in range(10):
            wheel += 10.0
            f.predict(t, DT, wheel, wheel, _reading(rng, 0.0, bias, t, 0.3))
            t += DT
        t = _stand(f, rng, t, 1.5, bias, 0.3, wheels=(wheel, wheel))
        worst = max(worst, abs(math.degrees(player.wrap(f.theta - player.compass_to_math(90.0)))))
    return worst


def test_a_standstill_does_not_carry_one_readings_rounding_into_the_next_move() -> None:
    # A standstill that froze the reading it began with carried that reading's rounding (up to a
    # degree) into the next move, and twenty stops added up to several degrees (median 4 over
    # robots). The gyro's angle at a standstill is now its line's, so what remains is the bias's
    # standard error over the time (about 0.01 deg/s over 40 s).
    worst = sorted(_worst_over_stops(seed) for seed in range(10))
    assert worst[len(worst) // 2] <= 1.0 and worst[-1] <= 2.0, worst


def test_a_rehearsal_start_pose_moves_the_gyros_zero_with_it() -> None:
    rng = random.Random(2)
    plan = plan_of(SHORT)
    table = player.Table(robot_table(plan, plan["robots"][0], {"Bot": {"gyro_port": "2"}}))
    controller = player.Controller(table)
    t = 0.0
    while t < 3.0:
        controller.prepare(t, 0.0, 0.0, _reading(rng, 0.0, 0.0, t, 0.3))
        t += DT
    # The technician puts the robot down facing 30 degrees further clockwise and starts from there.
    x, y, heading = table.initial_pose
    controller.skip_to(0.0, pose=(x, y, heading + 30.0))
    controller.filter.predict(t, DT, 5.0, 5.0, _reading(rng, 0.0, 0.0, t, 0.3))  # the wheels move
    for _ in range(100):
        t += DT
        controller.filter.predict(t, DT, 5.0, 5.0, _reading(rng, 0.0, 0.0, t, 0.3))
    _x, _y, theta = controller.filter.pose()
    assert player.math_to_compass(theta) == pytest.approx((heading + 30.0) % 360.0, abs=0.3)
