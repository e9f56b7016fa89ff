"""Faults on a simulated stage: real player processes, a real conductor, real sockets on 127.0.0.1.

Each test makes one thing go wrong mid-show and checks what the robots do, at the motor files the
players write (python-ev3dev2's ``command`` files on the fake sysfs trees), and what the conductor
says and returns.  Every wait is bounded; the processes are killed in ``finally`` (the simulated
stage's context manager, and each conductor process explicitly).  Wall-time bounds are generous
(the machine running the tests is shared); the order of events is asserted exactly.
"""

from __future__ import annotations

import contextlib
import json
import signal
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from ccr.targets.ev3 import player
from ccr.targets.sim.plant import IDEAL
from ccr.targets.stage.config import DEFAULT_SILENCE, new_key, write_stage
from ccr.targets.stage.simulate import SimulatedRobot, SimulatedStage
from tests.targets.shows import SHORT, plan_of
from tests.targets.stage.stagehelp import (
    LONG_PAIR,
    PAIR,
    TEST_SILENCE,
    ConductorThread,
    FollowedRun,
    driving,
    frozen_process,
    wait_until,
)

pytest.importorskip("ev3dev2")
pytestmark = pytest.mark.slow

#: What a stop must take at most, measured at the motor files: the protocol's 0.3 s, plus what a
#: shared test machine may add (the benchmark reports the figure on a quiet run).
STOP_BOUND = 1.0


def _script(tmp_path: Path, source: str) -> Path:
    path = tmp_path / "show.py"
    path.write_text(source, encoding="utf-8")
    return path


def _plan_file(tmp_path: Path, plan: dict[str, Any]) -> Path:
    """``plan`` as a plan.json, so that the command and an in-process conductor load one table."""
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plan), encoding="utf-8")
    return path


@contextlib.contextmanager
def cli_show_driving(
    tmp_path: Path, show: Path | None = None, **stage: Any
) -> Iterator[tuple[SimulatedStage, FollowedRun, list[SimulatedRobot]]]:
    """LONG_PAIR on a simulated stage (``stage``: its settings) conducted by ``ccr run`` (``show``:
    the file it is given, the script by default), once every robot drives; the run is killed and
    the stage closed on the way out."""
    plan = plan_of(LONG_PAIR)
    with SimulatedStage(plan, **{"silence": TEST_SILENCE, **stage}) as sim:
        given = show or _script(tmp_path, LONG_PAIR)
        with FollowedRun("run", str(given), "--stage", str(sim.stage_file)) as conductor:
            robots = list(sim.robots.values())
            wait_until(lambda: all(driving(r) for r in robots), 60, "both robots driving")
            yield sim, conductor, robots


@pytest.mark.parametrize("policy", ["stop-all", "hold-at-barrier"])
def test_a_player_killed_mid_show(tmp_path: Path, policy: str) -> None:
    with cli_show_driving(tmp_path, lost_robot=policy) as (sim, conductor, _robots):
        a = sim.robots["A"]
        sim.kill("B")
        killed = time.monotonic()
        if policy == "stop-all":
            stopped = wait_until(a.stopped, STOP_BOUND + 2.0, "A stopped after B was killed")
            assert stopped - killed <= STOP_BOUND + 2.0
        code, out, err = conductor.finish(60)
        assert code == 1, out + err
        assert "lost B (127.0.0.1" in err and "Traceback" not in err
        assert a.stopped()
        if policy == "hold-at-barrier":
            # A played on to its barrier and held there; it was never released.
            assert "A arrived at barrier 0" in out and "barrier 0 released" not in out, out
        else:
            assert "A arrived at barrier 0" not in out, out


def test_the_conductor_killed_stops_every_robot_and_a_new_conductor_is_accepted(tmp_path: Path) -> None:
    plan = plan_of(LONG_PAIR)
    with cli_show_driving(tmp_path, _plan_file(tmp_path, plan)) as (sim, conductor, robots):
        conductor.kill()
        killed = time.monotonic()
        stopped = {r.name: wait_until(r.stopped, STOP_BOUND + 2.0, f"{r.name} stopped") for r in robots}
        for name, when in stopped.items():
            assert when - killed <= STOP_BOUND, (name, when - killed)
        for robot in robots:
            log = robot.stderr.read_text(encoding="utf-8")
            # A killed process's sockets are closed by the kernel: the player hears the close at
            # once (a conductor that hangs or loses its network is the silent case, below).
            # (a close, or a reset when our last bytes were still unread there).
            assert "motors stopped and holding" in log and ("closed the link" in log or "reset" in log), log
        # The players listen again: a new conductor connects, synchronises and finds the tables
        # cached (nothing is sent); it stops them again at once (they are not at their marks).
        run = ConductorThread(sim.stage_file, plan, wait_for_go=True)
        run.conductor.subscribe(lambda e: run.conductor.stop() if e.kind == "loaded" and len(run.kinds("loaded")) == 2 else None)
        result = run.start().join(60)
        assert result.outcome == "stopped", (result.reason, run.logged)
        assert [e.data["sent"] for e in run.kinds("loaded")] == [False, False]
        assert all(robot.stopped() for robot in robots)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_ctrl_c_stops_every_robot_and_exits_130(tmp_path: Path, sig: signal.Signals) -> None:
    with cli_show_driving(tmp_path, _plan_file(tmp_path, plan_of(LONG_PAIR))) as (_sim, conductor, robots):
        conductor.proc.send_signal(sig)
        code, out, err = conductor.finish(30)
        assert code == 130, out + err
        assert "interrupted" in err and "Traceback" not in err
        assert all(r.stopped() for r in robots)
        for robot in robots:  # the conductor's stop, not the players' heartbeat, stopped them
            log = robot.stderr.read_text(encoding="utf-8")
            assert "no valid message" not in log and "closed the link" not in log, log


def test_a_silent_conductor_stops_the_robots(tmp_path: Path) -> None:
    with cli_show_driving(tmp_path) as (_sim, conductor, robots):
        with frozen_process(conductor.proc):  # the link stays open; nothing more is sent
            frozen = time.monotonic()
            for robot in robots:
                when = wait_until(robot.stopped, STOP_BOUND + 2.0, f"{robot.name} stopped")
                assert when - frozen <= STOP_BOUND
        code, out, err = conductor.finish(60)
        # Woken, the conductor finds the players gone from its session: lost, named, exit 1.
        assert code == 1, out + err
        assert "lost A" in err or "lost B" in err, err


def test_a_silent_player_is_lost_and_the_others_stop(tmp_path: Path) -> None:
    # The protocol's 0.3 s, not a simulation's.
    with cli_show_driving(tmp_path, silence=DEFAULT_SILENCE) as (sim, conductor, _robots):
        a, b_process = sim.robots["A"], sim.robots["B"].process
        assert b_process is not None
        with frozen_process(b_process):  # a frozen brick: its socket open, nothing said
            frozen = time.monotonic()
            when = wait_until(a.stopped, STOP_BOUND + 2.0, "A stopped")
            assert when - frozen <= STOP_BOUND + 1.0
            code, out, err = conductor.finish(60)
        assert code == 1, out + err
        assert "lost B (127.0.0.1" in err and "silent for" in err, err


def test_a_robot_30_percent_slow_is_waited_for(tmp_path: Path) -> None:
    plan = plan_of(PAIR)
    # Motors that give 52.5 % of the commanded speed: the player's wheel-gain estimate (clamped
    # at 25 %) brings B to 70 % of its planned speed, 30 % slow.
    slow = replace(IDEAL, gain_left=0.525, gain_right=0.525)
    with SimulatedStage(plan, silence=TEST_SILENCE, plants={"B": slow}) as sim:
        run = ConductorThread(sim.stage_file, plan).start()
        result = run.join(120)
    assert result.ok, (result.reason, run.logged)
    bar = result.barriers[0]
    assert bar.last == ("B",), bar
    assert bar.arrivals["B"] - bar.arrivals["A"] >= 0.3  # B needs about 1.5 s more for 0.4 m
    assert bar.waited["A"] >= bar.arrivals["B"] - bar.arrivals["A"]
    assert bar.released is not None and bar.released >= bar.arrivals["B"]
    order = [(e.kind, e.robot) for e in run.events if e.kind in ("arrived", "released")]
    assert order.index(("arrived", "B")) < order.index(("released", None))
    assert order.index(("arrived", "A")) < order.index(("arrived", "B"))


def test_stop_from_show_control_mid_move(tmp_path: Path) -> None:
    # OSC's /ccr/stop calls Conductor.stop(); here the test calls it, from another thread.
    plan = plan_of(LONG_PAIR)
    with SimulatedStage(plan, silence=TEST_SILENCE) as sim:
        run = ConductorThread(sim.stage_file, plan).start()
        robots = list(sim.robots.values())
        wait_until(lambda: all(driving(r) for r in robots), 60, "both robots driving")
        asked = time.monotonic()
        threading.Thread(target=run.conductor.stop).start()
        stopped = {r.name: wait_until(r.stopped, STOP_BOUND + 3.0, f"{r.name} stopped") for r in robots}
        result = run.join(30)
        positions = [r.position() for r in robots]
        time.sleep(0.5)
        # Held where they stopped: a holding motor may still settle by an encoder count or two
        # (1 mm of wheel travel), but no robot drives on.
        for before, after in zip(positions, (r.position() for r in robots), strict=True):
            assert max(abs(a - b) for a, b in zip(before, after, strict=True)) <= 2.0, (before, after)
    assert result.outcome == "stopped" and "show control" in result.reason
    for name, when in stopped.items():
        assert when - asked <= STOP_BOUND + 2.0, name  # the stop decelerates at the type's limit
    assert run.kinds("stopped") and not [r for r in result.robots.values() if r.done]


# --- bad frames sent to the conductor ---------------------------------------------------------


class ScriptedPlayer:
    """A player in a thread that speaks the real protocol, then sends bad frames on cue."""

    def __init__(self, key: bytes) -> None:
        self.key = key
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listener.bind(("127.0.0.1", 0))
        self.listener.listen(1)
        self.port = int(self.listener.getsockname()[1])
        self.started = threading.Event()
        self.finished = threading.Event()
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._serve, daemon=True)

    def _frame(self, channel: player.Channel, **payload: Any) -> bytes:
        channel.sent_seq += 1
        payload.update(seq=channel.sent_seq, session=channel.session)
        return player.encode_frame(payload, channel.session_key)

    def _serve(self) -> None:
        try:
            self.listener.settimeout(30)
            sock, _addr = self.listener.accept()
            channel = player.Channel.accept(sock, self.key)
            while not self.started.is_set():
                msg = channel.receive(0.05)
                if msg is None:
                    continue
                if msg["type"] == "sync":
                    channel.send("clock", echo=msg["seq"], t=time.monotonic(), t_conductor=msg.get("t"))
                elif msg["type"] == "load":
                    channel.send("need", sha256=msg["sha256"])
                elif msg["type"] == "table":
                    channel.send("have", sha256=msg["sha256"])
                elif msg["type"] == "start":
                    channel.send("started", at=msg["at"])
                    self.started.set()
            self._misbehave(channel)
        except BaseException as exc:  # reported to the test
            self.error = exc
        finally:
            self.finished.set()

    def _progress(self, channel: player.Channel, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            channel.send("progress", t=time.monotonic(), x=0.0, y=0.0, heading=90.0, segment=0, lateness=0.0)
            with contextlib.suppress(player.Refused):
                channel.receive(0.05)

    def _misbehave(self, channel: player.Channel) -> None:
        self._progress(channel, 0.3)
        # Forged: a "done" tagged with a key that is not the session's.
        forged = {"type": "done", "seq": channel.sent_seq + 1, "session": channel.session, "t": time.monotonic()}
        channel.send_raw(player.encode_frame(forged, b"f" * 32))
        self._progress(channel, 0.3)
        # Replayed: a valid progress, then the very same bytes again, then a "done" (validly
        # tagged) that reuses that seq.
        frame = self._frame(channel, type="progress", t=time.monotonic(), x=0.0, y=0.0, heading=90.0)
        channel.send_raw(frame)
        channel.send_raw(frame)
        replayed_done = {"type": "done", "seq": channel.sent_seq, "session": channel.session, "t": time.monotonic()}
        channel.send_raw(player.encode_frame(replayed_done, channel.session_key))
        self._progress(channel, 0.3)
        # Truncated: half of a valid frame, then the connection closes.
        frame = self._frame(channel, type="done", t=time.monotonic())
        channel.send_raw(frame[: len(frame) // 2])
        # End the stream (FIN) but keep reading: closing with the conductor's heartbeats unread
        # would reset the connection (RST) and the half frame might never be read.
        channel.sock.shutdown(socket.SHUT_WR)
        end = time.monotonic() + 5.0
        with contextlib.suppress(player.ProtocolError):
            while time.monotonic() < end:
                channel.receive(0.05)
        channel.close()


def test_forged_replayed_and_truncated_frames_are_refused(tmp_path: Path) -> None:
    plan = plan_of(SHORT)
    key_file = new_key(tmp_path / "show.key")
    fake = ScriptedPlayer(player.read_key(str(key_file)))
    fake.thread.start()
    stage = tmp_path / "stage.toml"
    # The frames are the subject, not the silence limit: a starved test thread must not be "silent".
    write_stage(stage, key_file, {"Bot": ("127.0.0.1", fake.port)}, silence=TEST_SILENCE)

    run = ConductorThread(stage, plan).start()
    try:
        result = run.join(60)
    finally:
        fake.listener.close()
    assert fake.finished.wait(10) and fake.error is None, fake.error
    reasons = [e.data["reason"] for e in run.kinds("refused")]
    assert any("does not verify: forged or altered" in r for r in reasons), reasons
    assert sum("replayed" in r for r in reasons) == 2, reasons
    assert all(any(r in line for line in run.logged) for r in reasons)
    # Nothing refused was obeyed: the forged and the replayed "done" did not end the show.
    assert not result.robots["Bot"].done
    assert result.outcome == "lost" and "truncated frame" in result.reason, result.reason


def test_wrong_key_leaves_the_player_listening(tmp_path: Path) -> None:
    plan = plan_of(PAIR)
    with SimulatedStage(plan, silence=TEST_SILENCE) as sim:
        wrong = new_key(tmp_path / "wrong.key")
        stage = tmp_path / "wrong.toml"
        write_stage(stage, wrong, {n: r.address for n, r in sim.robots.items()})
        with FollowedRun("run", str(_script(tmp_path, PAIR)), "--stage", str(stage)) as conductor:
            code, _out, err = conductor.finish(60)
        assert code == 2 and "wrong key" in err
        # The right key still works afterwards: the players went on listening.
        run = ConductorThread(sim.stage_file, plan, wait_for_go=True)
        run.conductor.subscribe(lambda e: run.conductor.stop() if e.kind == "loaded" and len(run.kinds("loaded")) == 2 else None)
        result = run.start().join(60)
        assert result.outcome == "stopped", result.reason
        assert all(r.process is not None and r.process.poll() is None for r in sim.robots.values())


#: Motors that do not turn at all (a blocked wheel, an unplugged cable): the player keeps talking,
#: its reference waits for the robot, and the robot never arrives anywhere.
DEAD_MOTORS = replace(IDEAL, gain_left=0.0, gain_right=0.0)
#: The ``[safety] late_margin`` of the give-up tests: short, so that the tests are quick.
LATE_MARGIN = 2.0


def test_a_robot_that_never_arrives_is_given_up_at_its_barrier(tmp_path: Path) -> None:
    plan = plan_of(PAIR)
    bar = plan["barriers"][0]
    latest = max(float(t) for t in bar["arrivals"].values())
    with SimulatedStage(plan, silence=TEST_SILENCE, late_margin=LATE_MARGIN, plants={"A": DEAD_MOTORS}) as sim:
        run = ConductorThread(sim.stage_file, plan).start()
        result = run.join(120)
        b_stopped = sim.robots["B"].stopped()
    assert result.outcome == "lost" and result.lost == ["A"], result.reason
    assert "late: not at barrier 0 (line 10)" in result.reason, result.reason
    assert "[safety] late_margin = 2 s" in result.reason
    [lost] = run.kinds("lost")
    assert (lost.robot, lost.barrier, lost.data["late"], lost.data["line"]) == ("A", 0, True, 10)
    # Not before the margin has passed since the latest planned arrival; the upper bound is the
    # shared machine's (the conductor's loop turns every 50 ms when it gets the CPU).
    assert lost.t is not None and latest + LATE_MARGIN <= lost.t <= latest + LATE_MARGIN + 5.0
    assert [e.kind for e in run.events if e.kind in ("lost", "stopped", "ended")] == ["lost", "stopped", "ended"]
    assert "B" in result.barriers[0].arrivals and b_stopped  # B waited on its mark, then was stopped


def test_a_robot_that_never_finishes_is_given_up_after_its_end(tmp_path: Path) -> None:
    plan = plan_of(SHORT)
    end = max(float(s["t_end"]) for s in plan["robots"][0]["segments"])
    with SimulatedStage(plan, silence=TEST_SILENCE, late_margin=LATE_MARGIN, plant=DEAD_MOTORS) as sim:
        run = ConductorThread(sim.stage_file, plan).start()
        result = run.join(120)
    assert result.outcome == "lost" and result.lost == ["Bot"], result.reason
    assert "late: not done" in result.reason and "after its planned end" in result.reason, result.reason
    [lost] = run.kinds("lost")
    assert lost.barrier is None and lost.data["late"] is True
    assert lost.t is not None and end + LATE_MARGIN <= lost.t <= end + LATE_MARGIN + 5.0
