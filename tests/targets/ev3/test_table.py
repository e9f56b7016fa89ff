"""The ccr-ev3-table export: one table per deployable robot, with what the player needs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ccr.cli import main
from ccr.targets.ev3 import player
from ccr.targets.ev3.table import TableError, export_tables, robot_settings, robot_table
from tests.targets.shows import DUET, SHORT, plan_of


def test_one_table_per_robot_that_is_not_human(tmp_path: Path) -> None:
    written = export_tables(plan_of(DUET), tmp_path)
    assert sorted(p.name for p in written) == ["A.json", "B.json", "ccr_player.py"]
    doc = json.loads((tmp_path / "A.json").read_text())
    assert doc["format"] == "ccr-ev3-table" and doc["version"] == 1
    assert doc["hardware"]["left_port"] == "B" and doc["hardware"]["right_port"] == "C"
    assert doc["calibration"]["calibrated"] is False
    # The player reads what the exporter writes.
    table = player.Table(doc)
    assert table.robot == "A" and len(table.x) == len(doc["samples"]["t"])


def test_segments_barriers_and_stops() -> None:
    plan = plan_of(DUET)
    a = robot_table(plan, plan["robots"][0])
    assert [b["index"] for b in a["barriers"]] == [0, 1]
    for bar in a["barriers"]:
        assert bar["t_arrive"] <= bar["t_release"]
    # Every segment of this show ends standing still (a barrier or a change of direction follows).
    assert all(seg["stops"] for seg in a["segments"])
    b = robot_table(plan, plan["robots"][1])
    # move(b, 0.6) flows into the circle without stopping.
    assert b["segments"][0]["kind"] == "move" and b["segments"][0]["stops"] is False
    for seg, planned in zip(a["segments"], plan["robots"][0]["segments"], strict=True):
        assert seg["end_pose"] == planned["end_pose"]


def test_settings_set_wiring_and_calibration(tmp_path: Path) -> None:
    path = tmp_path / "robots.json"
    path.write_text(json.dumps({
        "ev3": {"left_port": "A", "track_width": 0.118},
        "Bot": {"right_polarity": "inversed", "wheel_diameter_right": 0.0555, "controller": {"k_x": 3.0}},
    }))
    plan = plan_of(SHORT)
    doc = robot_table(plan, plan["robots"][0], robot_settings(path))
    assert doc["hardware"]["left_port"] == "A" and doc["hardware"]["right_polarity"] == "inversed"
    assert doc["calibration"] == {"wheel_diameter_left": 0.056, "wheel_diameter_right": 0.0555,
                                  "track_width": 0.118, "calibrated": True}
    assert player.Table(doc).gains["k_x"] == 3.0
    path.write_text(json.dumps({"Bot": {"wheel_size": 1}}))
    with pytest.raises(TableError, match="unknown setting"):
        robot_settings(path)


def test_cli_export(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps(plan_of(DUET)))
    assert main(["ev3", "export", str(plan), "--out", str(tmp_path / "ev3")]) == 0
    assert (tmp_path / "ev3" / "ccr_player.py").exists() and (tmp_path / "ev3" / "B.json").exists()
    assert "exported 2 tables" in capsys.readouterr().out
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "ccr-plan", "version": 7}')
    assert main(["ev3", "export", str(bad), "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "version 7" in err and "Traceback" not in err
    assert not (tmp_path / "x").exists()
