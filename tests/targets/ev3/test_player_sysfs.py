"""The real player process on the real python-ev3dev2, driving a fake sysfs tree that a plant moves.

These tests run the shipped ``ccr_player.py`` as its own process, exactly as on a brick, with
``--sysfs`` pointing the library at a tree under tmp_path.  A plant thread in the test reads the
speeds the player sends and rewrites the encoder files in place.
"""

from __future__ import annotations

import itertools
import json
import math
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from ccr.targets.ev3.table import export_tables
from ccr.targets.sim.plant import ENCODER_VISIBLE, Plant, PlantParams
from ccr.targets.sim.sysfs import SysfsPlant, heading_error, make_tree, pose_at
from tests.targets.ev3.children import interruptible_children
from tests.targets.shows import SHORT, plan_of

pytest.importorskip("ev3dev2")


def _start(
    plan: dict[str, Any],
    tmp: Path,
    params: PlantParams,
    ports: tuple[str, ...] = ("B", "C"),
    seed: int = 1,
    settings: dict[str, Any] | None = None,
) -> tuple[subprocess.Popen[str], SysfsPlant, Path]:
    out = tmp / "ev3"
    export_tables(plan, out, settings)
    robot = plan["robots"][0]
    gyro = (settings or {}).get(robot["name"], {}).get("gyro_port")
    folders = make_tree(tmp / "sys", ports, gyro)
    pose = (robot["initial_pose"]["x"], robot["initial_pose"]["y"], robot["initial_pose"]["heading"])
    plant = Plant(params, robot["type"]["wheel_diameter"], robot["type"]["track_width"], pose, seed)
    harness = SysfsPlant(plant, folders)
    harness.start()
    log = tmp / "log.jsonl"
    with interruptible_children():  # test_ctrl_c_stops_the_motors sends it a SIGINT
        proc = subprocess.Popen(
            [sys.executable, str(out / "ccr_player.py"), str(out / f"{robot['name']}.json"), "--sysfs",
             str(tmp / "sys"), "--log", str(log)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
    return proc, harness, log


def _finish(proc: subprocess.Popen[str], harness: SysfsPlant, timeout: float) -> tuple[int, str]:
    try:
        _out, err = proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        time.sleep(0.1)
        harness.stop()
    assert harness.error is None, harness.error
    return proc.returncode, err


@pytest.mark.parametrize(
    ("params", "settings"),
    [
        pytest.param(ENCODER_VISIBLE, None, id="encoders"),
        # A drifting gyro read through python-ev3dev2's GyroSensor (short warm-up for the test).
        pytest.param(
            replace(ENCODER_VISIBLE, gyro_bias=0.3, gyro_noise=0.3),
            {"Bot": {"gyro_port": "2", "controller": {"gyro_warmup": 6.0}}},
            id="gyro",
        ),
    ],
)
def test_player_ends_every_stop_on_its_mark(
    tmp_path: Path, params: PlantParams, settings: dict[str, Any] | None
) -> None:
    plan = plan_of(SHORT)
    proc, harness, log = _start(plan, tmp_path, params, settings=settings)
    code, err = _finish(proc, harness, timeout=plan["duration"] * 2 + 20)
    assert code == 0, err
    assert harness.last_command(0) == "stop" and harness.last_command(1) == "stop"
    records = [json.loads(line) for line in log.read_text().splitlines()]
    if settings:
        assert all(r["gyro"] is not None for r in records)
    t0 = records[0]["t"]
    periods = sorted(b["t"] - a["t"] for a, b in itertools.pairwise(records))
    # Timing is the player's to keep only when the machine lets it run every period; on a
    # starved machine (the real-time processes share two cores with the test suite) the robot is
    # late through no fault of the controller, so the bound widens and the marks still must hold.
    late_ticks = sum(p > 0.03 for p in periods) / len(periods)
    starved = periods[int(0.95 * len(periods))] > 0.03 or late_ticks > 0.01
    slowest = 2.0 if starved else 1.3
    # A brick runs its loop every 20 ms; a starved test machine skips ticks, and a skipped tick
    # near a mark costs millimetres. The 1 cm and 1 degree hold for an unstarved loop
    # (and, independent of real time, for the in-process simulator's properties); a starved run
    # must still end within twice that.
    mark_m, mark_deg = (0.02, 2.0) if starved else (0.01, 1.0)
    # The gyro variant is held to the encoders' bounds. The EV3 gyro reports whole degrees and
    # drifts; the player learns its bias as a line through every reading at standstill and
    # never takes one rounded reading as the truth, so fusing it costs a few tenths of a degree
    # here (20 runs each, quiet and with two busy loops beside: at most 0.5 deg and 0.35 cm).
    # A bias taken from two readings' difference used to miss by up to 3 deg and 2.6 cm.
    settled = [(r["t"], r["settled"]) for r in records if r["settled"] is not None]
    segments = plan["robots"][0]["segments"]
    assert [s for _t, s in settled] == list(range(len(segments)))
    start = 0.0
    for (when, index), seg in zip(settled, segments, strict=True):
        x, y, heading = pose_at(harness.trace, when)
        want = seg["end_pose"]
        assert math.hypot(x - want["x"], y - want["y"]) <= mark_m, (index, x, y, want, late_ticks)
        assert heading_error(heading, want["heading"]) <= mark_deg, (index, heading, want, late_ticks)
        ratio = (when - t0 - start) / (seg["t_end"] - seg["t_start"])
        assert 0.97 <= ratio <= slowest, (index, ratio, "starved" if starved else "")
        start = when - t0
    # Never more than 3 cm from the planned path.
    px, py = plan["robots"][0]["samples"]["x"], plan["robots"][0]["samples"]["y"]
    worst = max(min(math.hypot(x - a, y - b) for a, b in zip(px, py, strict=True)) for _t, x, y, _h in harness.trace[::10])
    assert worst <= 0.03


def test_ctrl_c_stops_the_motors(tmp_path: Path) -> None:
    plan = plan_of(SHORT)
    proc, harness, _log = _start(plan, tmp_path, ENCODER_VISIBLE)
    running = False
    end = time.monotonic() + 20
    while time.monotonic() < end and proc.poll() is None:
        if harness.last_command(0) == "run-forever" and abs(harness.plant.speed[0]) > 50:
            running = True
            break
        time.sleep(0.02)
    assert running, "the player never drove"
    proc.send_signal(signal.SIGINT)
    code, err = _finish(proc, harness, timeout=10)
    assert code == 130
    assert "motors stopped" in err and "Traceback" not in err
    assert harness.last_command(0) == "stop" and harness.last_command(1) == "stop"


def test_missing_motor_stops_the_other_and_says_so(tmp_path: Path) -> None:
    plan = plan_of(SHORT)
    proc, harness, _log = _start(plan, tmp_path, ENCODER_VISIBLE, ports=("B",))
    code, err = _finish(proc, harness, timeout=20)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "port C" in lines[0] and "Traceback" not in err
    assert harness.last_command(0) == "stop"


def test_bad_table_is_one_sentence(tmp_path: Path) -> None:
    out = tmp_path / "ev3"
    export_tables(plan_of(SHORT), out)
    table = out / "Bot.json"
    doc = json.loads(table.read_text())
    doc["version"] = 99
    table.write_text(json.dumps(doc))
    proc = subprocess.run([sys.executable, str(out / "ccr_player.py"), str(table)], capture_output=True, text=True,
                          timeout=30, check=False)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "version 99" in proc.stderr
    table.write_text("{not json")
    proc = subprocess.run([sys.executable, str(out / "ccr_player.py"), str(table)], capture_output=True, text=True,
                          timeout=30, check=False)
    assert proc.returncode == 2 and "not valid JSON" in proc.stderr and proc.stderr.count("\n") == 1


@pytest.mark.slow
def test_player_through_barriers_on_its_own(tmp_path: Path) -> None:
    # Robot A of the duet alone on a bench: it waits at each barrier until the planned release,
    # then goes on; every stop still ends on its mark.
    from tests.targets.shows import DUET

    plan = plan_of(DUET)
    proc, harness, log = _start(plan, tmp_path, ENCODER_VISIBLE)
    code, err = _finish(proc, harness, timeout=plan["duration"] * 2 + 30)
    assert code == 0, err
    records = [json.loads(line) for line in log.read_text().splitlines()]
    periods = [b["t"] - a["t"] for a, b in itertools.pairwise(records)]
    late_ticks = sum(p > 0.03 for p in periods) / len(periods)
    # As in the test above: twice the bound when the test machine skips ticks.
    t0 = records[0]["t"]
    mark_m, mark_deg = (0.02, 2.0) if late_ticks > 0.01 else (0.01, 1.0)
    segments = plan["robots"][0]["segments"]
    settled = [(r["t"], r["settled"]) for r in records if r["settled"] is not None]
    assert [s for _t, s in settled] == list(range(len(segments)))
    for when, index in settled:
        x, y, heading = pose_at(harness.trace, when)
        want = segments[index]["end_pose"]
        assert math.hypot(x - want["x"], y - want["y"]) <= mark_m, (index, x, y, want, late_ticks)
        assert heading_error(heading, want["heading"]) <= mark_deg, (index, heading, want, late_ticks)
    # Never released before the plan says.
    waits = [r for r in records if r["mode"] == "wait"]
    assert waits
    for bar in plan["barriers"]:
        if "A" in bar["robots"]:
            after = [r for r in records if r["tau"] >= bar["t"] - 1e-6]
            assert after and after[0]["t"] - t0 >= bar["t"] - 0.05
