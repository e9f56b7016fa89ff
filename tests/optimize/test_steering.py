"""Dubins / Reeds-Shepp words: reach their goals, match OMPL's optimum, survive degenerate poses."""

from __future__ import annotations

import math
import random

import pytest

from ccr.optimize.steering import dubins_words, integrate_parts, reeds_shepp_words

R = 0.25


@pytest.mark.parametrize(
    "goal",
    [(0.0, 0.0, 0.0), (1e-12, 0.0, 0.0), (0.0, 0.0, math.pi), (1.0, 0.0, 0.0), (-1.0, 0.0, 0.0),
     (0.0, 2 * R, math.pi), (0.0, -2 * R, -math.pi), (0.0, 1e-9, 1e-9)],
)
def test_degenerate_goals(goal: tuple[float, float, float]) -> None:
    for words in (dubins_words(goal, R, 1), dubins_words(goal, R, -1), reeds_shepp_words(goal, R)):
        assert words
        x, y, _yaw = integrate_parts(words[0].parts)
        assert math.hypot(x - goal[0], y - goal[1]) < 1e-6


def test_straight_and_u_turn_lengths() -> None:
    assert dubins_words((1.0, 0.0, 0.0), R, 1)[0].length == pytest.approx(1.0)
    assert dubins_words((-1.0, 0.0, 0.0), R, -1)[0].length == pytest.approx(1.0)
    assert reeds_shepp_words((-1.0, 0.0, 0.0), R)[0].length == pytest.approx(1.0)
    assert dubins_words((0.0, 2 * R, math.pi), R, 1)[0].length == pytest.approx(math.pi * R)


def test_lengths_match_ompl() -> None:
    ob = pytest.importorskip("ompl.base")
    dub, rs = ob.DubinsStateSpace(R), ob.ReedsSheppStateSpace(R)
    a, b = dub.allocState(), dub.allocState()
    rng = random.Random(3)
    for _ in range(300):
        g = (rng.uniform(-6, 6), rng.uniform(-6, 6), rng.uniform(-math.pi, math.pi))
        a.setXY(0.0, 0.0)
        b.setXY(g[0], g[1])
        a.setYaw(0.0)
        b.setYaw(g[2])
        assert dubins_words(g, R, 1)[0].length == pytest.approx(dub.distance(a, b), abs=1e-7)
        assert reeds_shepp_words(g, R)[0].length == pytest.approx(rs.distance(a, b), abs=1e-7)
        a.setYaw(math.pi)
        b.setYaw(g[2] + math.pi)
        assert dubins_words(g, R, -1)[0].length == pytest.approx(dub.distance(a, b), abs=1e-7)
