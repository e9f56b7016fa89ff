"""The player's server mode in-process, on simulated time: ``StageServer`` with the simulator's
plant standing in for the motors, a real conductor ``Channel`` over 127.0.0.1.

The real-process tests (test_player_net.py) show the timing on real time; these check what the
protocol promises about motion exactly, period by period: a stop's deceleration, a release that
comes before the arrival, the lateness and the shift of the plan after a barrier wait.
"""

from __future__ import annotations

import hashlib
import io
import itertools
import json
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from ccr.targets.ev3 import player
from ccr.targets.ev3.table import robot_table
from ccr.targets.sim.plant import ENCODER_VISIBLE, Plant
from tests.targets.ev3.test_player_net import BARRIER_SHOW
from tests.targets.shows import SHORT, plan_of

KEY = b"in-process key, 32 bytes long!!!"
DT = 0.02


class PlantDrive:
    """What ``Ev3Drive`` does, on the simulator's plant: reads encoders, sends speeds, stops."""

    def __init__(self, plant: Plant) -> None:
        self.plant = plant
        self.gyro = None
        self.commands: list[tuple[float, float, float]] = []
        self.stops: list[tuple[float, str]] = []

    def read(self) -> tuple[float, float, None]:
        left, right = self.plant.encoders()
        return left, right, None

    def command(self, cmd: player.Command) -> None:
        self.plant.command(cmd.left, cmd.right)
        self.commands.append((self.plant.t, cmd.left, cmd.right))

    def stop(self, action: str = "brake") -> None:
        self.plant.command(0.0, 0.0)
        self.stops.append((self.plant.t, action))


class Stage:
    """A server, its plant and a connected conductor; ``run`` advances simulated time."""

    def __init__(self, tmp: Path, plan: dict[str, Any]) -> None:
        robot = plan["robots"][0]
        self.text = json.dumps(robot_table(plan, robot))
        self.sha = hashlib.sha256(self.text.encode("utf-8")).hexdigest()
        pose = (robot["initial_pose"]["x"], robot["initial_pose"]["y"], robot["initial_pose"]["heading"])
        self.plant = Plant(ENCODER_VISIBLE, robot["type"]["wheel_diameter"], robot["type"]["track_width"], pose, 3)
        self.drive = PlantDrive(self.plant)
        listener = socket.socket()
        listener.bind(("127.0.0.1", 0))
        listener.listen(4)
        self.err = io.StringIO()
        self.server = player.StageServer(listener, KEY, str(tmp / "cache"), err=self.err,
                                         make_drive=lambda _table: self.drive)
        self.inbox: list[dict[str, Any]] = []
        result: dict[str, Any] = {}

        def connect() -> None:
            result["link"] = player.Channel.connect(socket.create_connection(listener.getsockname(), timeout=2.0), KEY)

        thread = threading.Thread(target=connect)
        thread.start()
        end = time.monotonic() + 5.0
        while thread.is_alive() and time.monotonic() < end:
            self.server.service(time.monotonic())
            time.sleep(0.001)
        thread.join(timeout=1.0)
        self.link: player.Channel = result["link"]
        self.t = 0.0
        # The simulated monotonic clock's reading at plant time 0: just after the real one at the
        # connection (the server counts its progress from there).
        self.base = time.monotonic() + 1.0

    def pump(self) -> None:
        """Let the server handle what the conductor sent; collect what it answered."""
        for _ in range(3):
            self.server.service(time.monotonic())
            time.sleep(0.002)
        while True:
            msg = self.link.receive(0.0)
            if msg is None:
                break
            self.inbox.append(msg)

    def send(self, kind: str, **fields: Any) -> None:
        self.link.send(kind, **fields)
        self.pump()

    def answer(self, kind: str) -> dict[str, Any]:
        found = [m for m in self.inbox if m["type"] == kind]
        assert found, (kind, [m["type"] for m in self.inbox])
        return found[-1]

    def run(self, until: float, stop_when: Any = None) -> None:
        """Simulated periods up to plant time ``until`` (the conductor pings every 0.1 s)."""
        n = 0
        while self.t < until - 1e-9:
            self.t += DT
            self.plant.advance(self.t)
            self.server.tick(self.base + self.t)
            n += 1
            if n % 5 == 0:
                self.send("ping")
            if stop_when is not None and stop_when():
                return

    def close(self) -> None:
        self.link.close()
        self.server.close()


@pytest.fixture(autouse=True)
def _no_silence_limit(monkeypatch: pytest.MonkeyPatch) -> None:
    """The server here runs period by period on simulated time, but its heartbeat counts real
    time: a loaded machine may let 0.25 s pass between two of the test's own steps (encoding a
    table), and the server would give the link up for silence. The silence promise is tested on
    real time, on real processes (test_player_net.py); here the limit is out of the way."""
    monkeypatch.setattr(player, "SILENCE_TIMEOUT", 60.0)


@pytest.fixture
def short_stage(tmp_path: Path) -> Iterator[Stage]:
    stage = Stage(tmp_path, plan_of(SHORT))
    try:
        yield stage
    finally:
        stage.close()


def _load_and_start(stage: Stage, at: float) -> None:
    stage.send("table", sha256=stage.sha, text=stage.text)
    assert stage.answer("have")["sha256"] == stage.sha
    stage.send("start", at=stage.base + at)


def test_stop_decelerates_within_the_limit_then_holds(short_stage: Stage) -> None:
    stage = short_stage
    _load_and_start(stage, 0.1)
    stage.run(1.2)
    moving = stage.drive.commands[-1]
    assert max(abs(moving[1]), abs(moving[2])) > 100  # cruising
    stage.send("stop")
    stopped_at = len(stage.drive.commands)
    stage.run(5.0, stop_when=lambda: stage.server.mode == "held")
    assert stage.server.mode == "held"
    ramp = stage.drive.commands[stopped_at - 1:]
    accel = stage.server.table.max_wheel_acceleration if stage.server.table else 0.0
    for (_t0, l0, r0), (_t1, l1, r1) in itertools.pairwise(ramp):
        assert abs(l1) <= abs(l0) + 1e-9 and abs(r1) <= abs(r0) + 1e-9
        assert abs(l0 - l1) <= accel * DT + 1e-6 and abs(r0 - r1) <= accel * DT + 1e-6
    # As quick as the limit allows: top speed / acceleration, plus a period.
    top = max(abs(moving[1]), abs(moving[2]))
    assert (len(ramp) - 1) * DT <= top / accel + DT
    assert stage.drive.stops[-1][1] == "hold"
    stage.pump()
    assert stage.answer("stopped")["reason"] == "stop"


def test_a_progress_that_finds_the_link_reset_still_reads_the_conductors_goodbye(short_stage: Stage) -> None:
    # The conductor says goodbye and closes with our progress unread (its kernel resets the
    # connection). If the player's next progress goes out before its loop has read the goodbye,
    # that send fails; the player must still read the goodbye (and say so), not report a broken
    # pipe as the reason it stopped.
    stage = short_stage
    _load_and_start(stage, 0.1)
    stage.run(1.2)
    assert stage.server.mode == "running"
    for _ in range(3):
        stage.server.tick(stage.base + stage.t)  # progress the conductor will not read
    stage.link.send("bye")
    stage.link.close()
    for _ in range(20):  # periods only, no service in between: the progress meets the reset
        stage.t += DT
        stage.plant.advance(stage.t)
        stage.server.tick(stage.base + stage.t)
    assert stage.server.link is not None and stage.server.link.send_failed
    stage.server.service(time.monotonic())
    said = stage.err.getvalue()
    assert stage.server.link is None and stage.server.mode == "held", said
    assert "said goodbye; motors stopped and holding" in said and "while sending" not in said, said


def test_progress_reports_pose_segment_and_lateness(short_stage: Stage) -> None:
    stage = short_stage
    _load_and_start(stage, 0.1)
    stage.run(3.0)
    stage.pump()
    progress = [m for m in stage.inbox if m["type"] == "progress" and m["mode"] in ("track", "settle")]
    assert len(progress) >= 20
    last = progress[-1]
    x, y, _h = stage.plant.pose()
    assert abs(last["x"] - x) < 0.02 and abs(last["y"] - y) < 0.02
    table = stage.server.table
    assert table is not None and last["segment"] == table.segment_index(last["tau"])
    # Lateness is show time less the reference clock: never negative, small on an easy plant.
    assert all(-1e-6 <= p["lateness"] < 0.3 for p in progress)


def test_a_barrier_wait_shifts_the_rest_of_the_table(tmp_path: Path) -> None:
    plan = plan_of(BARRIER_SHOW)
    stage = Stage(tmp_path, plan)
    try:
        _load_and_start(stage, 0.0)
        planned = plan["barriers"][0]["t"]
        wait = 2.0
        stage.run(planned + wait)
        stage.pump()
        arrived = stage.answer("arrived")
        assert arrived["barrier"] == 0 and arrived["lateness"] < 0.3
        assert stage.server.controller is not None and stage.server.controller.waiting_at() == 0
        release_at = stage.base + stage.t
        stage.send("release", barrier=0, at=release_at)
        stage.run(plan["duration"] + wait + 5.0, stop_when=lambda: stage.server.mode == "done")
        stage.pump()
        released, done = stage.answer("released"), stage.answer("done")
        assert 0.0 <= released["at"] - release_at <= DT + 1e-6
        # The remaining table played after the actual release, late by no more than the settle.
        remaining = plan["duration"] - planned
        assert remaining - DT <= done["t"] - released["at"] <= remaining + 1.5
        assert 0.0 <= done["lateness"] <= 1.5
        after = [m for m in stage.inbox if m["type"] == "progress" and m["t"] > released["at"] + 0.05
                 and m["mode"] == "track"]
        assert after and max(p["lateness"] for p in after) < 0.3  # the wait itself is no lateness
    finally:
        stage.close()


def test_a_release_that_comes_before_the_arrival_is_kept(tmp_path: Path) -> None:
    plan = plan_of(BARRIER_SHOW)
    stage = Stage(tmp_path, plan)
    try:
        _load_and_start(stage, 0.0)
        stage.send("release", barrier=0, at=stage.base)  # everyone else is already there
        stage.run(plan["duration"] + 5.0, stop_when=lambda: stage.server.mode == "done")
        stage.pump()
        arrived, released = stage.answer("arrived"), stage.answer("released")
        assert released["at"] - arrived["t"] <= DT + 1e-6
        assert stage.answer("done")["t"] - stage.base < plan["duration"]  # no planned wait either
    finally:
        stage.close()
