"""ccr sim: executed.json in plan.json's sample format, deterministic per type, plan and seed."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import pytest

from ccr.cli import main
from ccr.targets.sim.plant import ENCODER_VISIBLE, STAGE, load_plant
from ccr.targets.sim.run import simulate
from tests.targets.shows import DUET, plan_of


def test_same_seed_same_run_other_seed_other_run() -> None:
    plan = plan_of(DUET)
    one = simulate(plan, STAGE, seed=7, sensors="gyro")
    two = simulate(plan, STAGE, seed=7, sensors="gyro")
    assert json.dumps(one) == json.dumps(two)
    other = simulate(plan, STAGE, seed=8, sensors="gyro")
    assert other["robots"][0]["samples"]["x"] != one["robots"][0]["samples"]["x"]


def test_executed_has_the_plans_sample_format() -> None:
    plan = plan_of(DUET)
    executed = simulate(plan, ENCODER_VISIBLE, seed=1)
    assert executed["format"] == "ccr-executed" and executed["version"] == 1
    for planned, done in zip(plan["robots"], executed["robots"], strict=True):
        assert planned["name"] == done["name"]
        assert set(planned["samples"]) <= set(done["samples"])
        t = done["samples"]["t"]
        assert t[0] == 0.0 and all(abs(b - a - plan["dt"]) < 1e-6 for a, b in itertools.pairwise(t))
        assert all(len(v) == len(t) for v in done["samples"].values())
        assert len(done["segments"]) == len(planned["segments"])
    # Barriers release together, never before the plan.
    assert all(b["lateness"] is not None and b["lateness"] >= 0 for b in executed["barriers"])
    human = executed["robots"][2]
    assert human["simulated"] == "plan"


def test_encoder_visible_errors_end_on_the_marks() -> None:
    executed = simulate(plan_of(DUET), ENCODER_VISIBLE, seed=3)
    for robot in executed["robots"][:2]:
        assert robot["finished"]
        assert robot["worst_path_error"] <= 0.03
        for seg in robot["segments"]:
            if seg["stops"]:
                assert seg["end_error"]["position"] <= 0.01 and seg["end_error"]["heading"] <= 1.0


def test_plant_file(tmp_path: Path) -> None:
    path = tmp_path / "plant.json"
    path.write_text(json.dumps({"preset": "stage", "gain_right": 0.9}))
    plant = load_plant(path)
    assert plant.gain_right == 0.9 and plant.slip == STAGE.slip
    path.write_text(json.dumps({"gain": 0.9}))
    with pytest.raises(ValueError, match="unknown plant field"):
        load_plant(path)


def test_cli_sim(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps(plan_of(DUET)))
    out = tmp_path / "out"
    png = tmp_path / "paths.png"
    assert main(["sim", str(plan), "--seed", "2", "--plant", "encoder-visible", "--out", str(out), "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = capsys.readouterr().out
    assert "A: worst path error" in text and "barrier show.py:" in text
    executed = json.loads((out / "executed.json").read_text())
    assert executed["seed"] == 2
    assert main(["sim", str(plan), "--plant", "nonsense", "--out", str(tmp_path / "o2")]) == 2
    assert "not a plant preset" in capsys.readouterr().err
