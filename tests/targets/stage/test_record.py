"""Planned against actual to MCAP: checked by an independent validator and Foxglove's JSON schemas."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ccr.compile import compile_file
from ccr.targets.mcap.messages import heading_of
from ccr.targets.stage.events import StageEvent
from ccr.targets.stage.record import Recorder, layout_path
from tests.targets.mcap.test_command import doctor
from tests.targets.mcap.test_writer import read_back, validator
from tests.targets.stage.fake_conductor import FakeConductor

SHOW = Path(__file__).parent / "scripts" / "rehearsal_show.py"
LAG = 0.2  # the actual robots run this far behind the plan (s)
PERIOD = 0.1  # players report at 10 Hz


@pytest.fixture(scope="module")
def plan_doc() -> dict[str, Any]:
    return compile_file(SHOW).plan.to_json()


def _run(plan_doc: dict[str, Any], recorder: Recorder, until: float | None = None) -> list[tuple[str, float, float, float, float]]:
    """Feed a synthetic run through a fake conductor: every deployed robot LAG s late, at 10 Hz."""
    conductor = FakeConductor()
    conductor.subscribe(recorder)
    fed: list[tuple[str, float, float, float, float]] = []
    conductor.publish(StageEvent("connected", None, "Ann", data={"address": "127.0.0.1:5005"}))
    conductor.publish(StageEvent("started", -1.5, data={"from_barrier": None}))
    end = float(plan_doc["duration"]) if until is None else until
    dt = plan_doc["dt"]
    robots = [r for r in plan_doc["robots"] if not r["type"]["simulated_only"]]
    bars = iter(enumerate(plan_doc["barriers"]))
    nxt = next(bars, None)
    for step in range(int(end / PERIOD) + 1):
        t = step * PERIOD
        while nxt is not None and nxt[1]["t"] + LAG <= t:
            k, bar = nxt
            conductor.publish(StageEvent("arrived", bar["t"] + LAG - 0.05, "Ann", k, {"lateness": LAG}))
            conductor.publish(StageEvent("released", bar["t"] + LAG, None, k, {"waited": {"Bob": 0.3}, "last": ["Ann"], "latency": 0.004}))
            nxt = next(bars, None)
        for r in robots:
            i = max(0, min(len(r["samples"]["t"]) - 1, round((t - LAG) / dt)))
            s = r["samples"]
            pose = (s["x"][i] + 0.01, s["y"][i], s["heading"][i])
            fed.append((r["name"], t, *pose))
            conductor.publish(StageEvent("progress", t, r["name"], data={"x": pose[0], "y": pose[1], "heading": pose[2], "lateness": LAG}))
    if until is None:
        conductor.publish(StageEvent("ended", end, data={"ok": True, "reason": ""}))
    else:
        conductor.publish(StageEvent("lost", until, "Bob", data={"reason": "silent for 0.31 s"}))
        conductor.publish(StageEvent("ended", until, data={"ok": False, "reason": "Bob was lost"}))
    return fed


def test_the_recording_passes_the_independent_validator(tmp_path: Path, plan_doc: dict[str, Any]) -> None:
    tool = doctor()
    if tool is None:
        pytest.skip("pymcap-cli (a dev dependency) is not installed")
    out = tmp_path / "run.mcap"
    recorder = Recorder(plan_doc, out)
    _run(plan_doc, recorder, until=12.0)
    recorder.write()
    done = subprocess.run([tool, "doctor", str(out)], capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stdout + done.stderr
    layout = json.loads(layout_path(out).read_text())
    assert any("/executed/Ann/state" in p["value"] for p in layout["configById"]["Plot!ccr-wheels"]["paths"])


def test_actual_poses_on_their_own_topics_beside_the_plan(tmp_path: Path, plan_doc: dict[str, Any]) -> None:
    out = tmp_path / "run.mcap"
    recorder = Recorder(plan_doc, out)
    fed = _run(plan_doc, recorder)
    size = recorder.write()
    data = out.read_bytes()
    assert size == len(data)
    topics, schemas = read_back(data)
    # Messages are valid for their schemas (Foxglove's published JSON schemas, CCR's for its own):
    # every one of the run's and the log's, the plan's first ones (tests/targets/mcap checks those).
    for topic, messages in topics.items():
        check = validator(schemas[topic])
        for _ns, doc in messages if topic.startswith(("/executed", "/log")) else messages[:50]:
            check.validate(doc)
    assert {"/plan/Ann/pose", "/executed/Ann/pose", "/executed/Bob/pose", "/executed/tf"} <= set(topics)
    assert "/executed/Guest/pose" not in topics  # the performer is not reported
    ann = [f for f in fed if f[0] == "Ann"]
    poses = topics["/executed/Ann/pose"]
    assert len(poses) == len(ann)
    for (ns, doc), (_name, t, x, y, heading) in zip(poses, ann, strict=True):
        assert ns == round(t * 1e9)
        assert doc["pose"]["position"]["x"] == pytest.approx(x, abs=1e-6)
        assert doc["pose"]["position"]["y"] == pytest.approx(y, abs=1e-6)
        assert (heading_of(doc["pose"]["orientation"]) - heading + 180) % 360 - 180 == pytest.approx(0, abs=1e-6)


def test_speeds_derived_from_the_poses_follow_the_plan(tmp_path: Path, plan_doc: dict[str, Any]) -> None:
    recorder = Recorder(plan_doc, tmp_path / "run.mcap")
    _run(plan_doc, recorder)
    show = recorder.show()
    ann = next(t for t in show.executed if t.robot == "Ann")
    planned = next(t for t in show.planned if t.robot == "Ann")
    # Finite differences over one report period estimate the speed half a period back.
    mid = ann.t[1:] - PERIOD / 2 - LAG
    keep = mid > 0
    v_plan = np.interp(mid[keep], planned.t, planned.v)
    w_plan = np.interp(mid[keep], planned.t, planned.omega)
    assert np.max(np.abs(ann.v[1:][keep] - v_plan)) < 0.03
    assert np.percentile(np.abs(ann.omega[1:][keep] - w_plan), 95) < 5.0
    wl_plan = np.interp(mid[keep], planned.t, planned.wheel_left)
    assert np.percentile(np.abs(ann.wheel_left[1:][keep] - wl_plan), 95) < 0.1 * np.max(np.abs(planned.wheel_left))


def test_events_are_log_lines_with_their_level(tmp_path: Path, plan_doc: dict[str, Any]) -> None:
    out = tmp_path / "run.mcap"
    recorder = Recorder(plan_doc, out, layout=False)
    _run(plan_doc, recorder, until=12.0)
    recorder.write()
    assert not layout_path(out).exists()
    topics, _schemas = read_back(out.read_bytes())
    stage = [(ns, doc) for ns, doc in topics["/log"] if doc["name"].startswith("ccr.stage.")]
    names = [doc["name"] for _ns, doc in stage]
    assert names[:2] == ["ccr.stage.connected", "ccr.stage.started"]
    assert names[-2:] == ["ccr.stage.lost", "ccr.stage.ended"]
    assert "ccr.stage.progress" not in names
    released = [doc for _ns, doc in stage if doc["name"] == "ccr.stage.released"]
    assert released[0]["message"] == "barrier 0 released (waited for Ann); waits: Bob 0.30 s"
    assert released[0]["level"] == 2
    lost = next(doc for _ns, doc in stage if doc["name"] == "ccr.stage.lost")
    assert lost["level"] == 4 and lost["message"] == "Bob lost: silent for 0.31 s"
    assert stage[0][0] == 0  # before the start: logged at 0
    assert stage[-1][0] == round(12.0 * 1e9)
    # The plan's own lines are still there, interleaved in time.
    assert any(doc["name"] == "ccr.synchronize" for _ns, doc in topics["/log"])
    assert [ns for ns, _doc in topics["/log"]] == sorted(ns for ns, _doc in topics["/log"])


def test_a_restart_keeps_only_the_last_run(tmp_path: Path, plan_doc: dict[str, Any]) -> None:
    recorder = Recorder(plan_doc, tmp_path / "run.mcap")
    _run(plan_doc, recorder, until=5.0)
    fed = _run(plan_doc, recorder, until=3.0)
    show = recorder.show()
    ann = next(t for t in show.executed if t.robot == "Ann")
    assert len(ann.t) == len([f for f in fed if f[0] == "Ann"])
    assert sum(1 for e in show.logs if e.name == "ccr.stage.started") == 1


def test_written_atomically_over_an_earlier_recording(tmp_path: Path, plan_doc: dict[str, Any]) -> None:
    out = tmp_path / "run.mcap"
    out.write_bytes(b"an earlier run")
    recorder = Recorder(plan_doc, out)
    _run(plan_doc, recorder, until=2.0)
    recorder.write()
    assert out.read_bytes()[:8] == b"\x89MCAP0\r\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.layout.json", "run.mcap"]


def test_reports_that_are_not_poses_are_left_out(tmp_path: Path, plan_doc: dict[str, Any]) -> None:
    recorder = Recorder(plan_doc, tmp_path / "run.mcap")
    recorder(StageEvent("started", 0.0))
    recorder(StageEvent("progress", 0.1, "Ann", data={"x": 0.0, "y": 1.0, "heading": 90.0}))
    recorder(StageEvent("progress", 0.1, "Ann", data={"x": 9.0, "y": 1.0, "heading": 90.0}))  # a repeat
    recorder(StageEvent("progress", 0.05, "Ann", data={"x": 9.0, "y": 1.0, "heading": 90.0}))  # late
    recorder(StageEvent("progress", 0.2, "Ann", data={"x": float("nan"), "y": 1.0, "heading": 90.0}))
    recorder(StageEvent("progress", 0.3, "Ann", data={"y": 1.0, "heading": 90.0}))
    recorder(StageEvent("progress", 0.4, "Nobody", data={"x": 0.0, "y": 1.0, "heading": 90.0}))
    recorder(StageEvent("progress", -0.5, "Bob", data={"x": 0.0, "y": 1.0, "heading": 90.0}))
    show = recorder.show()
    assert [(t.robot, t.t.tolist(), t.x.tolist()) for t in show.executed] == [("Ann", [0.1], [0.0])]


def test_a_rehearsal_drive_is_logged_just_before_the_show(tmp_path: Path, plan_doc: dict[str, Any]) -> None:
    out = tmp_path / "run.mcap"
    recorder = Recorder(plan_doc, out)
    drive = recorder.rehearsal(1)  # the drive's own conductor: its show time is the drive's
    drive(StageEvent("connected", None, "Ann", data={"address": "127.0.0.1:5005"}))
    drive(StageEvent("started", -0.5, data={"from_barrier": None, "lead": 0.5}))
    drive(StageEvent("progress", 0.5, "Ann", data={"x": 0.0, "y": 1.0, "heading": 90.0}))
    drive(StageEvent("arrived", 3.0, "Ann", 0, {"lateness": 0.1}))
    drive(StageEvent("ended", 3.2, data={"ok": True, "reason": ""}))
    begin = float(plan_doc["barriers"][1]["t"])
    recorder(StageEvent("started", begin - 0.5, data={"from_barrier": 1, "lead": 0.5}))
    recorder(StageEvent("progress", begin, "Ann", data={"x": 0.0, "y": 1.0, "heading": 90.0}))
    recorder.write()
    topics, schemas = read_back(out.read_bytes())
    check = validator(schemas["/log"])
    for _ns, doc in topics["/log"]:
        check.validate(doc)
    lines = [(ns, doc) for ns, doc in topics["/log"] if doc["name"].startswith("ccr.stage.rehearsal.")]
    assert [doc["name"] for _ns, doc in lines] == [
        "ccr.stage.rehearsal.connected", "ccr.stage.rehearsal.started",
        "ccr.stage.rehearsal.arrived", "ccr.stage.rehearsal.ended",
    ]
    # At the drive's own pace, ending when the show was set going; its setup at its first instant.
    started = begin - 0.5
    assert [ns for ns, _doc in lines] == [round((started - d) * 1e9) for d in (3.7, 3.7, 0.2, 0.0)]
    assert lines[2][1]["message"] == "rehearsal drive to barrier 1: Ann arrived at barrier 0 (+0.10 s) (drive time 3.00 s)"
    assert "/executed/Ann/pose" in topics and len(topics["/executed/Ann/pose"]) == 1  # the show's pose only
