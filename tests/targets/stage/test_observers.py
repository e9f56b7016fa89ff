"""``ccr run --simulate`` with show control and every observer: OSC in and out, the live view, MCAP.

Real processes over 127.0.0.1 (the command, one player per robot); the view server runs in this
process; every wait is bounded and the command is killed in ``finally``.
"""

from __future__ import annotations

import contextlib
import socket
import subprocess
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from pythonosc.osc_message import OscMessage
from pythonosc.udp_client import SimpleUDPClient

from ccr.targets.stage.config import new_key
from tests.targets.mcap.test_writer import read_back, validator
from tests.targets.shows import side_by_side
from tests.targets.stage.stagehelp import LONG_PAIR, PAIR, TEST_SILENCE, FollowedRun
from tests.targets.stage.test_live import view

pytest.importorskip("ev3dev2")

LOOPBACK = "127.0.0.1"


def _free_udp_port() -> int:
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind((LOOPBACK, 0))
    port = int(probe.getsockname()[1])
    probe.close()
    return port


def _stage_file(folder: Path, osc_port: int, receiver: int, view_port: int | None, record: str | None) -> Path:
    new_key(folder / "show.key")
    lines = [
        'key = "show.key"',
        "[robots.A]",
        'address = "127.0.0.1:1"',  # --simulate puts its own players here
        "[robots.B]",
        'address = "127.0.0.1:2"',
        "[osc]",
        f'listen = "127.0.0.1:{osc_port}"',
        "[osc.send]",
        f'targets = ["127.0.0.1:{receiver}"]',
        "[safety]",
        f"silence = {TEST_SILENCE}",  # the shared test machine can starve a player for 0.3 s
    ]
    if view_port is not None or record is not None:
        lines.append("[live]")
    if view_port is not None:
        lines.append(f'url = "http://127.0.0.1:{view_port}"')
    if record is not None:
        lines.append(f'record = "{record}"')
    path = folder / "stage.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


class Receiver:
    """Where lighting and sound would listen: a UDP socket collecting OSC messages."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((LOOPBACK, 0))
        self.sock.settimeout(0.1)
        self.port = int(self.sock.getsockname()[1])
        self.got: list[tuple[str, list[object]]] = []

    def poll(self) -> None:
        try:
            while True:
                msg = OscMessage(self.sock.recv(65536))
                self.got.append((msg.address, list(msg.params)))
        except TimeoutError:
            pass

    def wait_for(self, address: str, timeout: float) -> list[object]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for a, args in self.got:
                if a == address:
                    return args
            self.poll()
        raise AssertionError(f"no {address} within {timeout} s; got {self.got}")

    def close(self) -> None:
        self.sock.close()


@dataclass
class OscRun:
    """``ccr run --simulate`` of a show under show control: the run, QLab's client, the lights."""

    run: FollowedRun
    client: SimpleUDPClient
    receiver: Receiver

    def finish(self, timeout: float) -> tuple[int, str, str]:
        """Wait for the run's exit (see :meth:`FollowedRun.finish`), then take what the lights got."""
        ended = self.run.finish(timeout)
        self.receiver.poll()
        return ended


@contextlib.contextmanager
def osc_run(
    tmp_path: Path, source: str, *options: str, view_port: int | None = None, record: str | None = None
) -> Iterator[OscRun]:
    """Start ``source`` on a simulated stage with OSC in and out (and ``options``); everything is
    closed and the run killed on the way out, whatever happens."""
    script = tmp_path / "show.py"
    script.write_text(source, encoding="utf-8")
    receiver = Receiver()
    osc_port = _free_udp_port()
    stage = _stage_file(tmp_path, osc_port, receiver.port, view_port, record)
    client = SimpleUDPClient(LOOPBACK, osc_port)
    try:
        with FollowedRun("run", "--simulate", str(script), "--stage", str(stage), *options) as run:
            yield OscRun(run, client, receiver)
    finally:
        client.close()
        receiver.close()


def test_a_simulated_show_feeds_osc_the_live_view_and_a_recording(tmp_path: Path) -> None:
    with view() as (server, state), osc_run(tmp_path, PAIR, view_port=server.port, record="run.mcap") as show:
        ended = show.receiver.wait_for("/ccr/ended", timeout=180)
        code, out, err = show.run.finish(timeout=60)
        received = list(state.received)
        receiver = show.receiver
    assert code == 0, out + err
    assert ended[0] == 1
    addresses = [a for a, _args in receiver.got]
    assert addresses[0] == "/ccr/started"
    arrivals = sorted(str(args[0]) for a, args in receiver.got if a == "/ccr/arrived")
    assert arrivals == ["A", "B"]
    assert addresses.count("/ccr/arrived/0") == 2
    released = next(args for a, args in receiver.got if a == "/ccr/released")
    assert released[0] == 0 and set(str(released[2]).split(",")) <= {"A", "B"}
    assert addresses.index("/ccr/released") > max(i for i, a in enumerate(addresses) if a == "/ccr/arrived")
    # The live view: poses of both robots while the show ran, the events, and the end.
    poses = [m for m in received if m is not None and m["robots"]]
    assert poses and {r["name"] for m in poses for r in m["robots"]} == {"A", "B"}
    texts = [e["text"] for m in received if m is not None for e in m.get("events", [])]
    assert "show started" in texts and "show ended" in texts, "\n".join(texts)
    assert any(t.startswith("barrier 0 released") for t in texts)
    assert received[-1] is None  # {"end": true}
    # The recording: the actual poses beside the plan, the events in the log.
    recording = tmp_path / "run.mcap"
    assert f"recorded the run to {recording}" in err
    topics, schemas = read_back(recording.read_bytes())
    for topic in ("/executed/A/pose", "/executed/B/pose", "/log"):
        check = validator(schemas[topic])
        for _ns, doc in topics[topic]:
            check.validate(doc)
    xs = [doc["pose"]["position"]["x"] for _ns, doc in topics["/executed/A/pose"]]
    assert xs[0] == pytest.approx(-1.0, abs=0.02) and xs[-1] == pytest.approx(-0.2, abs=0.05)  # it drove 0.8 m
    logged = [doc["message"] for _ns, doc in topics["/log"] if doc["name"].startswith("ccr.stage.")]
    assert "show ended" in logged and any(m.startswith("A arrived at barrier 0") for m in logged)


def test_osc_go_then_osc_stop_mid_move(tmp_path: Path) -> None:
    with osc_run(tmp_path, LONG_PAIR, "--wait-for-go") as show:
        receiver = show.receiver
        # QLab's go: repeated until the show starts (the server may not be listening yet).
        deadline = time.monotonic() + 120
        while not any(a == "/ccr/started" for a, _ in receiver.got):
            assert time.monotonic() < deadline, f"no start after the go; {receiver.got}"
            assert show.run.proc.poll() is None, show.run.finish(10)
            show.client.send_message("/ccr/go", [])
            receiver.poll()
        started = next(args for a, args in receiver.got if a == "/ccr/started")
        assert started[1] == -1
        time.sleep(max(0.0, -float(str(started[0]))) + 1.5)  # the lead to the start, then well into the move
        show.client.send_message("/ccr/stop", [])
        stopped = receiver.wait_for("/ccr/stopped", timeout=10)
        ended = receiver.wait_for("/ccr/ended", timeout=30)
        code, out, err = show.run.finish(timeout=60)
    assert code == 1, out + err
    assert "stop from show control" in str(stopped[1])
    assert ended[0] == 0
    assert "OSC from 127.0.0.1" in err and ": stop" in err
    assert "the show did not end" in err


def test_a_taken_osc_port_is_bad_input(tmp_path: Path) -> None:
    script = tmp_path / "pair.py"
    script.write_text(PAIR, encoding="utf-8")
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind((LOOPBACK, 0))
    receiver = Receiver()
    try:
        stage = _stage_file(tmp_path, int(taken.getsockname()[1]), receiver.port, None, None)
        with FollowedRun("run", "--simulate", str(script), "--stage", str(stage)) as run:
            code, out, err = run.finish(timeout=120)
    finally:
        taken.close()
        receiver.close()
    assert code == 2, out + err
    assert "[osc] listen" in err and "cannot listen there" in err and "Traceback" not in err


@pytest.mark.slow  # several runs of a show; .ci/run runs tests/targets/stage with -m ''
def test_from_barrier_drives_to_the_marks_then_plays_on(tmp_path: Path) -> None:
    """``--from-barrier 0`` on the simulated stage: each robot drives from where it stands (the top
    of the show) to its barrier-0 mark along the verified drive, then the show plays on from
    there; the recording holds the show's part, which starts on the marks."""
    from tests.targets.stage.stagehelp import cli

    script = tmp_path / "pair.py"
    script.write_text(PAIR, encoding="utf-8")
    receiver = Receiver()
    try:
        stage = _stage_file(tmp_path, _free_udp_port(), receiver.port, None, "run.mcap")
        done = cli("run", "--simulate", str(script), "--stage", str(stage), "--from-barrier", "0", timeout=240)
        receiver.poll()
    finally:
        receiver.close()
    out = done.stdout
    assert done.returncode == 0, out + done.stderr
    assert "rehearsal: A, B to barrier 0 (all at once)" in out and "verified" in out
    assert out.index("rehearsal: every robot at barrier 0") < out.index("the show starts from barrier 0")
    assert "barrier 0 (line 10): before the start" in out
    assert "the show has ended" in out
    starts = [args for a, args in receiver.got if a == "/ccr/started"]
    assert [s[1] for s in starts] == [-1, 0]  # the drive, then the show from barrier 0
    topics, _schemas = read_back((tmp_path / "run.mcap").read_bytes())
    xs = [doc["pose"]["position"]["x"] for _ns, doc in topics["/executed/A/pose"]]
    assert xs[0] == pytest.approx(-0.6, abs=0.03) and xs[-1] == pytest.approx(-0.2, abs=0.05)
    refused = cli("run", "--simulate", str(script), "--from-barrier", "3", timeout=120)
    assert refused.returncode == 2 and "no such barrier (the show's barriers: 0 to 0)" in refused.stderr


@pytest.mark.slow  # several runs of a show; .ci/run runs tests/targets/stage with -m ''
def test_after_a_show_the_players_report_where_they_really_stand(tmp_path: Path) -> None:
    """The pose a rehearsal drives from is the player's estimate, not its table's start: after a
    whole show the robots stand at the end, and that is where --from-barrier plans from."""
    from ccr.targets.stage.command import _current_poses
    from ccr.targets.stage.config import load_stage
    from ccr.targets.stage.simulate import SimulatedStage
    from tests.targets.shows import plan_of
    from tests.targets.stage.stagehelp import ConductorThread, tables_of

    plan = plan_of(PAIR)
    with SimulatedStage(plan, silence=TEST_SILENCE, directory=tmp_path / "stage") as sim:
        first = _current_poses(plan, tables_of(plan), load_stage(sim.stage_file))
        assert first == {"A": (-1.0, 1.0, 90.0), "B": (-1.0, 2.0, 90.0)}  # fresh players: on their marks
        result = ConductorThread(sim.stage_file, plan).start().join(120)
        assert result.ok, result.reason
        poses = _current_poses(plan, tables_of(plan), load_stage(sim.stage_file))
    assert isinstance(poses, dict), poses
    for name, y in (("A", 1.0), ("B", 2.0)):
        x, py, heading = poses[name]
        assert (x, py) == pytest.approx((-0.2, y), abs=0.02), poses
        assert abs((heading - 90.0 + 180.0) % 360.0 - 180.0) < 2.0


def test_a_player_survives_a_conductor_that_hangs_up_right_after_its_goodbye(tmp_path: Path) -> None:
    """A conductor that says goodbye and closes at once (as every ccr run does at its end) must
    leave the player listening for the next one (it crashed on the closed socket once)."""
    from ccr.targets.ev3 import player
    from ccr.targets.stage.simulate import SimulatedStage
    from tests.targets.shows import plan_of

    plan = plan_of(PAIR)
    with SimulatedStage(plan, directory=tmp_path / "stage") as sim:
        key = player.read_key(str(sim.key_file))
        robot = sim.robots["A"]

        def session() -> player.Channel:
            # The player is busy until it has read the last goodbye (one control period or so).
            deadline = time.monotonic() + 5
            while True:
                sock = socket.create_connection(robot.address, timeout=5)
                try:
                    return player.Channel.connect(sock, key)
                except player.HandshakeError as exc:
                    sock.close()
                    if "busy" not in str(exc) or time.monotonic() > deadline:
                        raise
                    time.sleep(0.01)

        for _ in range(20):
            link = session()
            link.send("ping")
            link.send("stop")
            link.send("bye")
            link.close()
        last = session()  # a dead player fails here
        assert last.established
        last.close()
        assert robot.process is not None and robot.process.poll() is None, robot.stderr.read_text()


@pytest.mark.slow  # several runs of a show; .ci/run runs tests/targets/stage with -m ''
def test_osc_from_barrier_while_waiting_for_go(tmp_path: Path) -> None:
    """QLab's ``/ccr/from-barrier 0`` before the go: the robots drive to barrier 0, wait for the
    go, and the show plays on from there."""
    with osc_run(tmp_path, PAIR, "--wait-for-go") as show:
        receiver = show.receiver

        def until(address: str, send: str, *args: int) -> list[object]:
            deadline = time.monotonic() + 120
            while True:
                receiver.poll()
                for a, got in receiver.got:
                    if a == address and (not got or address != "/ccr/started" or got[1] == 0):
                        return got
                assert time.monotonic() < deadline, f"no {address}; {receiver.got}"
                assert show.run.proc.poll() is None, show.run.finish(10)
                show.client.send_message(send, list(args))

        ended = until("/ccr/ended", "/ccr/from-barrier", 0)  # the waiting run ends for the rehearsal
        assert ended[0] == 0 and "rehearsal from barrier 0" in str(ended[2])
        started = until("/ccr/started", "/ccr/go")  # after the drive, the show waits for its go
        assert started[1] == 0
        code, out, err = show.finish(timeout=120)
    assert code == 0, out + err
    assert "show control: rehearse from barrier 0" in out
    assert out.index("rehearsal: every robot at barrier 0") < out.index("the show starts from barrier 0")
    assert "the show has ended" in out
    assert [args[0] for a, args in receiver.got if a == "/ccr/ended"] == [0, 1, 1]  # waiting run, drive, show


# --- one OSC server for the whole run ---------------------------------------------------------


class _Target:
    """A phase's conductor as the router sees it: the cues it got, in order."""

    def __init__(self) -> None:
        self.cues: list[tuple[str, int | None]] = []

    def go(self) -> None:
        self.cues.append(("go", None))

    def stop(self) -> None:
        self.cues.append(("stop", None))

    def estop(self) -> None:
        self.cues.append(("estop", None))

    def from_barrier(self, index: int) -> None:
        self.cues.append(("from_barrier", index))


def test_the_router_keeps_a_cue_between_phases_and_gives_go_to_the_show_only() -> None:
    from ccr.targets.stage.observers import CueRouter

    said: list[str] = []
    cues = CueRouter(said.append)
    probe, drive, show = _Target(), _Target(), _Target()
    cues.attach(probe, "probe")
    cues.go()
    cues.from_barrier(2)
    cues.detach(probe)
    cues.stop()  # between two phases: kept for the next one
    cues.go()
    assert probe.cues == [("from_barrier", 2)]
    cues.attach(drive, "drive")
    assert drive.cues == [("stop", None)]
    cues.estop()
    cues.detach(drive)
    cues.detach(probe)  # a phase long over detaches nothing
    cues.go()
    cues.attach(show, "show")
    cues.from_barrier(1)
    assert drive.cues == [("stop", None), ("estop", None)]
    assert show.cues == [("go", None), ("from_barrier", 1)]
    assert len(said) == 2
    assert said[0].startswith("ccr: go while the robots are asked where they stand: ignored")
    assert said[1].startswith("ccr: go during the rehearsal drive: ignored (the robots are not on their marks yet)")


@pytest.mark.slow  # several runs of a show; .ci/run runs tests/targets/stage with -m ''
def test_a_go_right_after_the_drive_starts_the_show_and_the_drive_is_recorded(tmp_path: Path) -> None:
    """One go, sent the moment the drive has ended and before the show is set up (the OSC port
    used to be closed then, and the go lost): the show plays. The recording logs the drive."""
    from tests.targets.mcap.test_command import doctor

    with osc_run(tmp_path, PAIR, "--from-barrier", "0", "--wait-for-go", record="run.mcap") as show:
        show.run.wait_line("rehearsal: every robot at barrier 0", timeout=240)
        show.client.send_message("/ccr/go", [])
        code, out, err = show.finish(timeout=120)
        receiver = show.receiver
    assert code == 0, out + err
    assert "the show has ended" in out and "OSC from 127.0.0.1" in err and ": go" in err
    assert [args[0] for a, args in receiver.got if a == "/ccr/ended"] == [1, 1]  # the drive, the show
    recording = tmp_path / "run.mcap"
    topics, schemas = read_back(recording.read_bytes())
    check = validator(schemas["/log"])
    for _ns, doc in topics["/log"]:
        check.validate(doc)
    drive = [(ns, doc) for ns, doc in topics["/log"] if doc["name"].startswith("ccr.stage.rehearsal.")]
    names = [doc["name"] for _ns, doc in drive]
    assert names[0] == "ccr.stage.rehearsal.connected" and names[-1] == "ccr.stage.rehearsal.ended", names
    assert {"ccr.stage.rehearsal.started", "ccr.stage.rehearsal.arrived", "ccr.stage.rehearsal.released"} <= set(names)
    assert all(doc["message"].startswith("rehearsal drive to barrier 0: ") for _ns, doc in drive)
    # Logged before the show from barrier 0, which starts at the barrier's planned release.
    show_start = next(ns for ns, doc in topics["/log"] if doc["name"] == "ccr.stage.started")
    assert max(ns for ns, _doc in drive) <= show_start
    assert [ns for ns, _doc in topics["/log"]] == sorted(ns for ns, _doc in topics["/log"])
    tool = doctor()
    if tool is not None:
        done = subprocess.run([tool, "doctor", str(recording)], capture_output=True, text=True, timeout=120,
                              check=False)
        assert done.returncode == 0, done.stdout + done.stderr


#: Three barriers in a row (robots side by side, 0.4 m between marks): a drive towards one
#: barrier can be turned to the next one ahead.
THREE_BARRIERS = side_by_side([(0.4, 0.4)] * 4)


@pytest.mark.slow  # several runs of a show; .ci/run runs tests/targets/stage with -m ''
def test_a_from_barrier_cue_during_the_drive_replans_to_the_new_barrier(tmp_path: Path) -> None:
    """Driving to barrier 1, show control asks for barrier 2: the drive stops, a new one is planned
    and verified from where the robots stopped, they drive to barrier 2, and the show plays on
    from there on its go."""

    with osc_run(tmp_path, THREE_BARRIERS, "--from-barrier", "1", "--wait-for-go") as show:
        show.run.wait_line("rehearsal: A, B to barrier 1", timeout=240)
        show.receiver.wait_for("/ccr/started", timeout=120)  # the drive's start
        time.sleep(1.0)  # the drive starts 0.5 s after this; the robots are on their way then
        show.client.send_message("/ccr/from-barrier", [2])
        show.run.wait_line("rehearsal: every robot at barrier 2", timeout=240)
        show.client.send_message("/ccr/go", [])
        code, out, err = show.finish(timeout=120)
        receiver = show.receiver
    assert code == 0, out + err
    assert "show control: rehearse from barrier 2 instead of 1" in out
    assert "rehearsal: every robot at barrier 1" not in out
    assert out.index("rehearse from barrier 2 instead") < out.index("rehearsal: A, B to barrier 2")
    assert "the show starts from barrier 2" in out and "the show has ended" in out
    ended = [(str(args[2]) if len(args) > 2 else "", args[0]) for a, args in receiver.got if a == "/ccr/ended"]
    assert [ok for _why, ok in ended] == [0, 1, 1]  # the first drive stopped, the second one, the show
    assert "rehearsal from barrier 2" in ended[0][0]
    # The show from barrier 2 started with the robots on their marks there (0.4 m before the end).
    assert "barrier 1 (line 13): before the start" in out and "barrier 2 (line 16): before the start" in out
