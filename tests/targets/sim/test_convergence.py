"""The player's controller on the plant: where the encoders see the error, every stop is on its mark.

Random admissible shows (moves, curves and backing with any control string) against random
errors the encoders can see (each wheel's speed regulation off by up to 12 %, motor lag, latency,
timing jitter, speed noise), with motor lag and latency near the player's default lead.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st

from ccr.targets.sim.plant import IDEAL, PlantParams
from ccr.targets.sim.run import simulate
from tests.targets.shows import plan_of

CONTROLS = (None, "!", "+_-", "++__--", "_-")


@st.composite
def shows(draw: st.DrawFn) -> str:
    lines = [
        "from ccr import *",
        "scene(width=8, depth=8)",
        'bot = robot("Bot", ev3, color(200, 100, 50))',
        "initialPose(bot, 0, 4, east)",
    ]
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["move", "moveBacking", "circleLeft", "circleRight", "circleLeftBacking"]))
        control = draw(st.sampled_from(CONTROLS))
        tail = f", {control!r}" if control else ""
        if kind.startswith("move"):
            lines.append(f"{kind}(bot, {draw(st.floats(0.1, 0.8)):.3f}{tail})")
        else:
            radius = draw(st.floats(0.3, 0.7))
            angle = draw(st.floats(30, 270))
            lines.append(f"{kind}(bot, {radius:.3f}, {angle:.1f}{tail})")
    return "\n".join(lines) + "\n"


@st.composite
def visible_errors(draw: st.DrawFn) -> PlantParams:
    return replace(
        IDEAL,
        gain_left=draw(st.floats(0.88, 1.12)),
        gain_right=draw(st.floats(0.88, 1.12)),
        # The EV3 large motor's regulated response is ~50 ms; the player's feed-forward lead
        # (0.06 s by default, a calibration gain) assumes lag + latency near that.
        motor_lag=draw(st.floats(0.02, 0.06)),
        latency=draw(st.floats(0.0, 0.02)),
        jitter=draw(st.floats(0.0, 0.004)),
        speed_noise=draw(st.floats(0.0, 3.0)),
    )


def _stops(executed: dict[str, Any]) -> list[dict[str, Any]]:
    return [s for s in executed["robots"][0]["segments"] if s["stops"]]


@settings(max_examples=10, deadline=None)
@given(source=shows(), plant=visible_errors(), seed=st.integers(0, 2**16))
def test_every_stop_ends_on_its_mark(source: str, plant: PlantParams, seed: int) -> None:
    executed = simulate(plan_of(source), plant, seed=seed)
    robot = executed["robots"][0]
    assert robot["finished"]
    for seg in _stops(executed):
        assert seg["end_error"] is not None, seg
        assert seg["end_error"]["position"] <= 0.01, seg
        assert seg["end_error"]["heading"] <= 1.0, seg
        assert 0.97 <= seg["time_ratio"] <= 1.3, seg
    assert robot["worst_path_error"] <= 0.03


@settings(max_examples=6, deadline=None)
@given(source=shows(), plant=visible_errors(), seed=st.integers(0, 2**16))
def test_a_disturbance_costs_time_never_the_mark(source: str, plant: PlantParams, seed: int) -> None:
    plan = plan_of(source)
    rough = simulate(plan, plant, seed=seed)
    assert all(s["end_error"]["position"] <= 0.01 for s in _stops(rough))
    # The reference clock only ever slows: a disturbed robot is late, never early (beyond one
    # control period), and every segment's end comes after its planned end.
    assert rough["show_time"] >= plan["duration"] - plan["dt"]
    for seg in rough["robots"][0]["segments"]:
        assert seg["lateness"] >= -plan["dt"], seg


def test_lateness_grows_with_a_weaker_motor() -> None:
    # A fast straight run needs near the top wheel speed: a weaker motor must cost time.
    source = (
        "from ccr import *\nscene(width=8, depth=8)\n"
        'bot = robot("Bot", ev3, color(200, 100, 50))\ninitialPose(bot, -3, 4, east)\n'
        "maxSpeed(bot, max)\nmove(bot, 3)\n"
    )
    plan = plan_of(source)
    late = [simulate(plan, replace(IDEAL, gain_left=g, gain_right=g), seed=1)["show_time"] for g in (1.0, 0.9, 0.8)]
    assert late[0] < late[1] < late[2]
    ends = [simulate(plan, replace(IDEAL, gain_left=g, gain_right=g), seed=1) for g in (0.8,)]
    assert all(s["end_error"]["position"] <= 0.01 for s in _stops(ends[0]))
