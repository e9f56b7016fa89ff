"""UMBmark calibration: the runs, the solver, and recovering planted errors in the simulator."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from ccr.cli import main
from ccr.targets.ev3.calibrate import solve
from ccr.targets.ev3.command import calibration_plans
from ccr.targets.sim.plant import IDEAL, Plant
from ccr.targets.sim.umbmark import measure


@pytest.fixture(scope="module")
def plans() -> dict[str, dict[str, object]]:
    return calibration_plans("ev3", 1.0)


@pytest.mark.parametrize(("left", "right", "track"), [(0.02, -0.01, 0.03), (-0.015, 0.0, -0.025)])
def test_recovers_planted_wheels_and_track(plans: dict[str, Any], left: float, right: float, track: float) -> None:
    plant = replace(IDEAL, wheel_error_left=left, wheel_error_right=right, track_error=track, motor_lag=0.05,
                    latency=0.02, speed_noise=2.0)
    measured = measure(plans, plant, seed=3, repeats=1)
    result = solve(plans, measured)
    truth = Plant(plant, 0.056, 0.12, (0.0, 0.0, 0.0), "3:Bot")
    assert result["wheel_diameter_left"] == pytest.approx(truth.d_left, rel=2e-3)
    assert result["wheel_diameter_right"] == pytest.approx(truth.d_right, rel=2e-3)
    assert result["track_width"] == pytest.approx(truth.track, rel=3e-3)


def test_calibrate_command(tmp_path: Path, capsys: pytest.CaptureFixture[str], plans: dict[str, Any]) -> None:
    assert main(["calibrate", "ev3", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "cw" / "Bot.json").exists() and (tmp_path / "umbmark_straight.py").exists()
    assert "--measurements" in capsys.readouterr().out
    plant = replace(IDEAL, wheel_error_left=0.01, track_error=-0.02)
    path = tmp_path / "measured.json"
    path.write_text(json.dumps(measure(plans, plant, seed=1, repeats=1)))
    assert main(["calibrate", "ev3", "--measurements", str(path), "--out", str(tmp_path)]) == 0
    settings = json.loads((tmp_path / "ev3.robots.json").read_text())
    assert settings["ev3"]["track_width"] == pytest.approx(0.12 * 0.98, rel=3e-3)
    path.write_text(json.dumps({"cw": [[0.0, 0.0]]}))
    assert main(["calibrate", "ev3", "--measurements", str(path), "--out", str(tmp_path)]) == 2
    assert "'ccw' needs a list" in capsys.readouterr().err
