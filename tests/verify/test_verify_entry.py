"""``ccr compile --verify``: the combined verdict, the summary, and the report's summary data."""

from __future__ import annotations

import json
from pathlib import Path

from ccr.cli import main

CROSSING = """from ccr import *
scene(width=10, depth=5)
a = robot("A", color(255, 0, 0))
b = robot("B", color(0, 0, 255))
initialPose(a, -2, 2, east)
initialPose(b, 0, 0.5, north)
move(a, 4)
move(b, 3)
synchronize()
move(a, 0.5)
"""


def test_verify_exit_code_report_and_summary(tmp_path: Path) -> None:
    script = tmp_path / "show.py"
    script.write_text(CROSSING)
    report = tmp_path / "report.json"
    code = main(["compile", str(script), "--out", str(tmp_path / "out"), "--verify", "--report", str(report), "-q"])
    assert code == 1  # the two robots cross: a collision is an error
    doc = json.loads(report.read_text())
    codes = {d["code"] for d in doc["diagnostics"]}
    assert "collision" in codes
    summary = doc["summary"]
    assert summary["counts"]["error"] >= 1
    lo, hi = summary["duration_under_drift"]
    assert lo <= summary["duration"] <= hi
    (barrier,) = summary["barriers"]
    assert barrier["src"]["line"] == 9
    assert set(barrier["waits"]) == {"A", "B"}
    assert barrier["release"] >= max(barrier["waits"].values())
    assert (tmp_path / "out" / "plan.json").exists()  # the plan is written even when verify fails


def test_clean_show_verifies_with_exit_0(tmp_path: Path) -> None:
    script = tmp_path / "show.py"
    script.write_text(CROSSING.replace("initialPose(b, 0, 0.5, north)", "initialPose(b, 3, 0.5, north)"))
    code = main(["compile", str(script), "--out", str(tmp_path / "out"), "--verify", "-q"])
    assert code == 0
