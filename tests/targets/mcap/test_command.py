"""``ccr export mcap`` as a technician runs it: scripts and plan files in, MCAP and layout out."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from ccr.cli import main
from ccr.compile import CompileResult
from ccr.targets.mcap.messages import quaternion
from tests.targets.mcap.conftest import SHOW
from tests.targets.mcap.test_writer import read_back, synthetic_run


def doctor() -> str | None:
    """The independent validator ``pymcap-cli`` (a dev dependency), if installed."""
    beside = Path(sys.executable).with_name("pymcap-cli")
    return str(beside) if beside.exists() else shutil.which("pymcap-cli")


@pytest.fixture(autouse=True)
def in_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Run in a fresh folder: compiling a script fills the default fit cache, out/.ccr-cache."""
    monkeypatch.chdir(tmp_path)


@pytest.fixture()
def plan_file(tmp_path: Path, compiled: CompileResult) -> Path:
    path = tmp_path / "plan.json"
    path.write_text(compiled.plan.dumps())
    return path


def test_plan_file_to_mcap_and_layout(plan_file: Path, tmp_path: Path, plan_doc: dict[str, Any]) -> None:
    out = tmp_path / "out" / "show.mcap"
    assert main(["export", "mcap", str(plan_file), "-o", str(out), "-q"]) == 0
    per_topic, schemas = read_back(out.read_bytes())
    assert len(per_topic["/plan/Nille/pose"]) == len(plan_doc["robots"][0]["samples"]["t"])
    layout = json.loads((tmp_path / "out" / "show.layout.json").read_text())
    panels = layout["configById"]
    # Every topic a panel names is in the file, and the plots read fields the state message has.
    for panel in panels.values():
        for path in panel.get("paths", []):
            topic, field = path["value"].rsplit(".", 1)
            assert topic in schemas, topic
            assert field in per_topic[topic][0][1]
        for topic in panel.get("topics", {}):
            assert schemas[topic] == "foxglove.SceneUpdate"
    assert panels["RosOut!ccr-log"]["topicToRender"] == "/log"
    kinds = {key.split("!")[0] for key in panels}
    assert kinds == {"3D", "Plot", "RosOut"}


def test_script_with_recording_and_start(tmp_path: Path, plan_doc: dict[str, Any]) -> None:
    script = tmp_path / "show.py"
    script.write_text(SHOW)
    run = tmp_path / "executed.json"
    run.write_text(json.dumps(synthetic_run(plan_doc)))
    out = tmp_path / "show.mcap"
    code = main(
        ["export", "mcap", str(script), "-o", str(out), "--executed", str(run), "--start", "2026-12-15T19:30:00Z", "-q"]
    )
    assert code == 0
    per_topic, _ = read_back(out.read_bytes())
    start = 1_797_363_000 * 10**9
    assert per_topic["/plan/Nille/pose"][0][0] == start
    assert "/executed/Frederik/state" in per_topic
    layout = json.loads((tmp_path / "show.layout.json").read_text())
    labels = [p["label"] for p in layout["configById"]["Plot!ccr-wheels"]["paths"]]
    assert "Nille left, measured" in labels


@pytest.mark.parametrize(
    ("make", "extra", "words"),
    [
        (lambda d: d / "missing.json", [], "missing.json"),
        (lambda d: _write(d / "p.json", "{not json"), [], "p.json"),
        (lambda d: _write(d / "p.json", '{"format": "other"}'), [], "p.json"),
        (lambda d: _write(d / "bad.py", "from ccr import *\nscene(width=10, depth=5)\nmove(x, 1)\n"), [], "bad.py:3"),
        (lambda d: _write(d / "s.py", SHOW), ["--start", "2026-12-15T19:30:00"], "give the time zone"),
        (lambda d: _write(d / "s.py", SHOW), ["--executed", "nowhere.json"], "no recording at"),
    ],
)
def test_bad_input_exits_2_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], make: Any, extra: list[str], words: str
) -> None:
    source = make(tmp_path)
    out = tmp_path / "show.mcap"
    assert main(["export", "mcap", str(source), "-o", str(out), "-q", *extra]) == 2
    assert words in capsys.readouterr().err
    assert not out.exists()
    assert not (tmp_path / "show.layout.json").exists()


def test_headings_turn_the_robot_s_x_axis_the_compass_way() -> None:
    """The robot frame's x axis must point the way the robot faces: east is +x, north is +y."""
    for heading, forward in ((90.0, (1.0, 0.0)), (0.0, (0.0, 1.0)), (180.0, (0.0, -1.0)), (225.0, (-0.7071, -0.7071))):
        q = quaternion(heading)
        # x axis rotated by a z-rotation quaternion: (1 - 2z², 2wz).
        x_axis = (1 - 2 * q["z"] ** 2, 2 * q["w"] * q["z"])
        assert x_axis == pytest.approx(forward, abs=1e-4)


def test_independent_validator_accepts_the_file(plan_file: Path, tmp_path: Path, plan_doc: dict[str, Any]) -> None:
    """.ci/run checks the exported example; this checks a file with a recording in it as well."""
    tool = doctor()
    if tool is None:
        pytest.skip("pymcap-cli (a dev dependency) is not installed")
    run = tmp_path / "executed.json"
    run.write_text(json.dumps(synthetic_run(plan_doc)))
    out = tmp_path / "show.mcap"
    assert main(["export", "mcap", str(plan_file), "-o", str(out), "--executed", str(run), "-q"]) == 0
    done = subprocess.run([tool, "doctor", str(out)], capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "passed" in done.stdout


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_unwritable_output_is_bad_input(plan_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "show.mcap"
    folder.mkdir()
    assert main(["export", "mcap", str(plan_file), "-o", str(folder), "-q"]) == 2
    assert f"-o {folder}: is a folder" in capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


@pytest.mark.parametrize("target", ["-o", "layout"])
def test_an_output_never_replaces_the_plan(
    target: str, plan_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``-o plan.json`` (or a -o whose layout would be plan.json) is refused before any work."""
    before = plan_file.read_bytes()
    out = plan_file if target == "-o" else tmp_path / "plan.mcap"
    if target == "layout":
        plan_file.rename(tmp_path / "plan.layout.json")
        plan_file = tmp_path / "plan.layout.json"
    assert main(["export", "mcap", str(plan_file), "-o", str(out), "-q"]) == 2
    assert "would overwrite the input" in capsys.readouterr().err
    assert plan_file.read_bytes() == before
