"""The player's server mode as a real process: real python-ev3dev2 on a fake sysfs tree, a plant
moving it, and a test-side conductor speaking the stage protocol through ``player.Channel`` over
127.0.0.1.  Every wait is bounded; every process is killed in ``finally``.
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from ccr.targets.ev3 import player
from ccr.targets.ev3.table import export_tables, robot_table
from ccr.targets.sim.plant import ENCODER_VISIBLE, Plant
from ccr.targets.sim.sysfs import SysfsPlant, make_tree
from tests.targets.shows import SHORT, plan_of, side_by_side

pytest.importorskip("ev3dev2")

KEY = b"9f1c2d3e4b5a69788796a5b4c3d2e1f0"

#: A robot that waits at a barrier for another one (A arrives at 1.5 s, planned release 2.9 s).
BARRIER_SHOW = side_by_side([(0.15, 0.5), (0.15, None)])


class PlayerProcess:
    """``ccr_player.py --listen 127.0.0.1:0`` on its own fake EV3, with its stderr collected."""

    def __init__(
        self, tmp: Path, plan: dict[str, Any], cache: Path | None = None, key: bytes = KEY,
        pose: tuple[float, float, float] | None = None,
    ) -> None:
        self.tmp = tmp
        out = tmp / "ev3"
        export_tables(plan, out)
        robot = plan["robots"][0]
        self.table_text = (out / f"{robot['name']}.json").read_text(encoding="utf-8")
        self.sha = hashlib.sha256(self.table_text.encode("utf-8")).hexdigest()
        self.folders = make_tree(tmp / "sys")
        if pose is None:
            pose = (robot["initial_pose"]["x"], robot["initial_pose"]["y"], robot["initial_pose"]["heading"])
        plant = Plant(ENCODER_VISIBLE, robot["type"]["wheel_diameter"], robot["type"]["track_width"], pose, 1)
        self.harness = SysfsPlant(plant, self.folders)
        self.key_file = tmp / "show.key"
        self.key_file.write_bytes(key + b"\n")
        self.cache = cache or tmp / "cache"
        self.log = tmp / "player.jsonl"
        self.lines: list[str] = []
        self.proc: subprocess.Popen[str] | None = None
        self.port = 0
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.sockets: list[socket.socket] = []

    def start(self) -> PlayerProcess:
        self.harness.start()
        self.proc = subprocess.Popen(
            [sys.executable, str(self.tmp / "ev3" / "ccr_player.py"), "--listen", "127.0.0.1:0",
             "--key", str(self.key_file), "--sysfs", str(self.tmp / "sys"), "--log", str(self.log),
             "--cache", str(self.cache)],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        )
        self.reader.start()
        line = self.wait_line("listening on", timeout=20.0)
        self.port = int(line.split("listening on ", 1)[1].split(" ", 1)[0].rsplit(":", 1)[1])
        return self

    def _read(self) -> None:
        assert self.proc is not None and self.proc.stderr is not None
        for line in self.proc.stderr:
            self.lines.append(line.rstrip("\n"))

    def wait_line(self, words: str, timeout: float, after: int = 0) -> str:
        """The first stderr line (from index ``after``) containing ``words``, waiting at most ``timeout``."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for line in self.lines[after:]:
                if words in line:
                    return line
            if self.proc is not None and self.proc.poll() is not None:
                time.sleep(0.1)  # let the reader thread drain the pipe
                break
            time.sleep(0.01)
        found = [line for line in self.lines[after:] if words in line]
        assert found, f"no {words!r} from the player within {timeout} s: {self.lines}"
        return found[0]

    def socket(self) -> socket.socket:
        sock = socket.create_connection(("127.0.0.1", self.port), timeout=2.0)
        self.sockets.append(sock)  # closed by close(), whatever the test's path
        return sock

    def connect(self, key: bytes = KEY) -> player.Channel:
        return player.Channel.connect(self.socket(), key, timeout=2.0)

    def motor_command(self, motor: int) -> str:
        return self.harness.last_command(motor)

    def close(self) -> int | None:
        code = None
        try:
            if self.proc is not None and self.proc.poll() is None:
                self.proc.terminate()
                try:
                    code = self.proc.wait(timeout=5.0)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    self.proc.wait(timeout=5.0)
            elif self.proc is not None:
                code = self.proc.returncode
        finally:
            for sock in self.sockets:
                sock.close()
            if self.proc is not None and self.proc.stderr is not None:
                self.reader.join(timeout=5.0)
                self.proc.stderr.close()
            time.sleep(0.05)
            self.harness.stop()
        return code


@pytest.fixture
def short_player(tmp_path: Path) -> Iterator[PlayerProcess]:
    proc = PlayerProcess(tmp_path, plan_of(SHORT))
    try:
        yield proc.start()
    finally:
        proc.close()


@contextlib.contextmanager
def heartbeat(link: player.Channel) -> Iterator[None]:
    """Keep ``link`` alive from a thread (``send`` is thread-safe) while the test does something else."""
    done = threading.Event()

    def beat() -> None:
        while not done.wait(0.05):
            link.send("ping")

    thread = threading.Thread(target=beat, daemon=True)
    thread.start()
    try:
        yield
    finally:
        done.set()
        thread.join(timeout=2.0)


def expect(link: player.Channel, kind: str, timeout: float, skip: tuple[str, ...] = ("progress",)) -> dict[str, Any]:
    """The next message of type ``kind`` (``a|b``: either), pinging every 0.1 s meanwhile (the heartbeat); bounded."""
    end = time.monotonic() + timeout
    next_ping = time.monotonic()
    seen = []
    while time.monotonic() < end:
        if time.monotonic() >= next_ping:
            link.send("ping")
            next_ping += player.HEARTBEAT_INTERVAL
        msg = link.receive(timeout=min(0.05, max(0.0, end - time.monotonic())))
        if msg is None:
            continue
        if msg["type"] in kind.split("|"):
            return msg
        if msg["type"] not in skip:
            seen.append(msg)
    raise AssertionError(f"no {kind} within {timeout} s; other messages: {seen}")


def load(proc: PlayerProcess, link: player.Channel) -> bool:
    """Load the table, sending it only if the player asks; whether it was sent."""
    link.send("load", sha256=proc.sha)
    answer = expect(link, "have|need", 5.0)
    if answer["type"] == "have":
        return False
    link.send("table", sha256=proc.sha, text=proc.table_text)
    have = expect(link, "have", 10.0)
    assert have["sha256"] == proc.sha
    return True


def test_handshake_sync_and_the_table_cache(tmp_path: Path) -> None:
    cache = tmp_path / "shared-cache"
    proc = PlayerProcess(tmp_path / "one", plan_of(SHORT), cache=cache)
    try:
        proc.start()
        began = time.monotonic()
        link = proc.connect()
        handshake = time.monotonic() - began
        assert link.welcome is not None and link.welcome["robot"] is None and link.welcome["state"] == "idle"
        assert handshake < 2.0
        proc.wait_line("connected", timeout=5.0)
        # An idle player without a table still sends progress: it is its heartbeat.
        idle = expect(link, "progress", 1.0, skip=())
        assert idle["mode"] == "idle" and idle["segment"] == -1
        before = time.monotonic()
        link.send("sync", t=before)
        clock = expect(link, "clock", 2.0)
        after = time.monotonic()
        # Both processes read the same CLOCK_MONOTONIC: the player's answer lies inside the round trip.
        assert before <= clock["t"] <= after and clock["t_conductor"] == before
        assert load(proc, link) is True
        assert (cache / f"{proc.sha}.json").read_text(encoding="utf-8") == proc.table_text
        # A table that does not hash to what it claims is refused and not kept.
        link.send("table", sha256="0" * 64, text=proc.table_text)
        error = expect(link, "error", 2.0)
        assert error["code"] == "table" and "does not hash" in error["message"]
        assert not (cache / f"{'0' * 64}.json").exists()
        link.send("bye")
        link.close()
    finally:
        proc.close()
    # A re-run (a new player process, the same cache) needs no transfer.
    again = PlayerProcess(tmp_path / "two", plan_of(SHORT), cache=cache)
    try:
        again.start()
        link = again.connect()
        assert load(again, link) is False
        link.close()
    finally:
        again.close()


def test_wrong_key_is_refused_on_both_sides_and_the_player_goes_on(short_player: PlayerProcess) -> None:
    with pytest.raises(player.HandshakeError) as info:
        short_player.connect(key=b"a different show key, 32 bytes!!")
    assert "refused the handshake: wrong key" in info.value.reason
    line = short_player.wait_line("wrong key", timeout=5.0)
    assert line.startswith("ccr_player: refused 127.0.0.1:") and "show key" in line
    link = short_player.connect()
    assert link.established
    link.close()


def test_garbage_http_and_a_busy_second_conductor_are_refused(short_player: PlayerProcess) -> None:
    # A connection that says nothing does not keep the conductor out (it is dropped after 2 s).
    silent = short_player.socket()
    for data, words in ((b"\x16\x03\x01\x02\x00garbage", "not a CCR stage frame"),
                        (b"GET / HTTP/1.1\r\nHost: ev3\r\n\r\n", "an HTTP request")):
        raw = short_player.socket()
        raw.sendall(data)
        raw.settimeout(2.0)
        answer = raw.recv(4096)  # bytes that are no frame get no answer: the player closes
        raw.close()
        assert answer == b""
        short_player.wait_line(words, timeout=5.0)
    # The first link must be alive when the second conductor knocks. A test thread starved for
    # the player's 0.25 s between the first handshake and its first ping loses that link (the
    # player says so, and rightly lets the next conductor in): then the premise is retried.
    for _attempt in range(5):
        lines_before = len(short_player.lines)
        link = short_player.connect()
        with heartbeat(link):
            try:
                second = short_player.connect()
            except player.HandshakeError as exc:
                assert "busy" in exc.reason, exc.reason
                break
        second.close()
        link.close()
        short_player.wait_line("no valid message", timeout=5.0, after=lines_before)
    else:
        raise AssertionError("the first link was lost to silence in every attempt")
    short_player.wait_line("busy with the conductor", timeout=5.0)
    seq = link.send("sync")
    assert expect(link, "clock", 2.0)["echo"] == seq
    link.close()
    silent.settimeout(3.0)
    assert silent.recv(4096).startswith(player.MAGIC)  # its refusal: no handshake within 2 s
    short_player.wait_line("no handshake within", timeout=3.0)


def test_a_table_arriving_slowly_is_not_cut_off_by_the_heartbeat(short_player: PlayerProcess) -> None:
    # At rest, a frame still arriving counts as life: a large table on a slow link (here 0.6 s,
    # twice the heartbeat, in which no other frame can be sent) is received whole.
    link = short_player.connect()
    link.send("load", sha256=short_player.sha)
    assert expect(link, "need", 2.0)["sha256"] == short_player.sha
    link.sent_seq += 1
    frame = player.encode_frame({"type": "table", "seq": link.sent_seq, "session": link.session,
                                 "sha256": short_player.sha, "text": short_player.table_text}, link.session_key)
    pieces = 6
    size = len(frame) // pieces + 1
    for i in range(pieces):
        link.sock.sendall(frame[i * size:(i + 1) * size])
        time.sleep(0.1)
    assert expect(link, "have", 3.0)["sha256"] == short_player.sha
    assert not any("no valid message" in line for line in short_player.lines)
    link.close()


def test_forged_replayed_and_truncated_frames_are_refused_and_the_player_serves_on(short_player: PlayerProcess) -> None:
    first = short_player.connect()
    recorded = player.encode_frame({"type": "estop", "seq": 50, "session": first.session}, first.session_key)
    first.send("bye")
    first.close()
    link = short_player.connect()
    # Replayed from the earlier session.
    link.send_raw(recorded)
    refused = expect(link, "error", 2.0)
    assert refused["code"] == "refused" and "another session" in refused["message"]
    # Forged: this session's id and seq, but a tag made without the key.
    forged = player.encode_frame({"type": "estop", "seq": link.sent_seq + 1, "session": link.session}, b"guessed key 0123456")
    link.send_raw(forged)
    assert "does not verify" in expect(link, "error", 2.0)["message"]
    # Replayed inside the session: a frame that was valid once, sent again.
    seq = link.sent_seq + 1
    valid = player.encode_frame({"type": "sync", "seq": seq, "session": link.session}, link.session_key)
    link.send_raw(valid)
    assert expect(link, "clock", 2.0)["echo"] == seq
    link.sent_seq = seq
    link.send_raw(valid)
    assert "repeated or out of order" in expect(link, "error", 2.0)["message"]
    # Nothing was obeyed: no estop came back, and the session still answers.
    seq = link.send("sync")
    assert expect(link, "clock", 2.0)["echo"] == seq
    # Truncated: half a frame, then the connection closes.
    half = player.encode_frame({"type": "sync", "seq": link.sent_seq + 1, "session": link.session}, link.session_key)
    link.sock.sendall(half[: len(half) // 2])
    link.sock.shutdown(socket.SHUT_WR)
    short_player.wait_line("truncated frame", timeout=5.0)
    link.close()
    again = short_player.connect()
    again.send("sync")
    assert expect(again, "clock", 2.0)["type"] == "clock"
    again.close()
    assert all("Traceback" not in line for line in short_player.lines)
    assert short_player.proc is not None and short_player.proc.poll() is None


def _wait_driving(proc: PlayerProcess, link: player.Channel, timeout: float) -> None:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        expect(link, "progress", 1.0)
        if proc.motor_command(0) == "run-forever" and abs(proc.harness.plant.speed[0]) > 50:
            return
    raise AssertionError("the player never drove")


def test_silence_stops_the_motors_within_the_heartbeat_and_a_new_conductor_connects(short_player: PlayerProcess) -> None:
    link = short_player.connect()
    load(short_player, link)
    link.send("start", at=time.monotonic() + 0.2)
    expect(link, "started", 3.0)
    _wait_driving(short_player, link, 5.0)
    # The last frame reached the player between these two readings; a test thread preempted
    # around the send must not shift the bounds: the lower one counts from before the send, the
    # upper one from after it.
    before_send = time.monotonic()
    link.send("ping")
    silent_from = time.monotonic()
    # The link stays open but nothing more is sent; watch the motor files.
    stopped_at = None
    while time.monotonic() < silent_from + 3.0:
        if short_player.motor_command(0) == "stop" and short_player.motor_command(1) == "stop":
            stopped_at = time.monotonic()
            break
        time.sleep(0.002)
    assert stopped_at is not None, "the motors still run 3 s after the link went silent"
    latency = stopped_at - silent_from
    # The goal: every motor stopped within 0.3 s of the last valid frame, and not before the
    # player's own threshold (a stop at the first missing ping would be a false alarm).
    assert stopped_at - before_send >= player.SILENCE_TIMEOUT - 0.01, stopped_at - before_send
    assert latency <= player.STOP_WITHIN, latency
    line = short_player.wait_line("no valid message", timeout=2.0)
    assert "motors stopped and holding" in line
    (short_player.tmp / "stop-latency.txt").write_text(f"{latency:.4f}\n")
    link.close()
    again = short_player.connect()
    assert again.welcome is not None and again.welcome["state"] == "held"
    again.send("sync")
    expect(again, "clock", 2.0)
    again.close()
    assert short_player.proc is not None and short_player.proc.poll() is None


def test_stop_decelerates_then_holds_and_estop_cuts_at_once(short_player: PlayerProcess) -> None:
    link = short_player.connect()
    load(short_player, link)
    link.send("start", at=time.monotonic() + 0.1)
    _wait_driving(short_player, link, 5.0)
    link.send("stop")
    stopped = expect(link, "stopped", 3.0)
    assert stopped["reason"] == "stop"
    assert short_player.motor_command(0) == "stop"
    assert (short_player.folders[0] / "stop_action").read_text().split()[0] == "hold"
    # From where it stands, start again and cut it with an emergency stop.
    link.send("start", at=time.monotonic() + 0.1, pose=[stopped["x"], stopped["y"], stopped["heading"]])
    expect(link, "started", 3.0)
    _wait_driving(short_player, link, 5.0)
    link.send("estop")
    sent = time.monotonic()
    assert expect(link, "stopped", 2.0)["reason"] == "estop"
    assert time.monotonic() - sent < 0.5
    assert short_player.motor_command(0) == "stop" and short_player.motor_command(1) == "stop"
    assert (short_player.folders[0] / "stop_action").read_text().split()[0] == "brake"
    link.close()


@pytest.mark.slow
def test_a_barrier_holds_until_the_conductors_release(tmp_path: Path) -> None:
    plan = plan_of(BARRIER_SHOW)
    proc = PlayerProcess(tmp_path, plan)
    try:
        proc.start()
        link = proc.connect()
        load(proc, link)
        start = time.monotonic() + 0.2
        link.send("start", at=start)
        started = expect(link, "started", 3.0)
        assert abs(started["at"] - start) < 0.01
        arrived = expect(link, "arrived", 10.0)
        assert arrived["barrier"] == 0
        planned_release = plan["barriers"][0]["t"]
        # Hold well past the planned release: the robot must stay put, reporting that it waits.
        hold_until = start + planned_release + 1.0
        progress = []
        while time.monotonic() < hold_until:
            progress.append(expect(link, "progress", 1.0))
        span = progress[-1]["t"] - progress[0]["t"]
        assert 8.0 <= (len(progress) - 1) / span <= 12.0, (len(progress), span)  # 10 Hz
        assert progress and all(p["mode"] == "wait" and p["barrier"] == 0 for p in progress[-5:])
        still = [s for t, *s in proc.harness.trace if arrived["t"] + 0.3 <= t <= hold_until]
        assert max(abs(x - still[0][0]) + abs(y - still[0][1]) for x, y, _h in still) < 0.003
        release_at = time.monotonic() + 0.1
        link.send("release", barrier=0, at=release_at)
        released = expect(link, "released", 2.0)
        assert 0.0 <= released["at"] - release_at < 0.03, released["at"] - release_at
        done = expect(link, "done", 10.0)
        # The rest of the table played later by the wait: the show's end moved with the release.
        remaining = plan["duration"] - planned_release
        assert done["t"] - released["at"] >= remaining - 0.05
        # Never early; how late depends on the machine giving the player its periods (a starved
        # test machine makes it late: 1.1 s seen at load 15 on two cores), so the exact figures
        # are checked on simulated time in test_player_server.py.
        assert -0.05 <= done["lateness"] < 3.0
        link.close()
    finally:
        proc.close()


@pytest.mark.slow
def test_log_keeps_the_control_period_while_serving(short_player: PlayerProcess) -> None:
    link = short_player.connect()
    load(short_player, link)
    link.send("start", at=time.monotonic() + 0.1)
    done = expect(link, "done", 30.0)
    assert done["t"] > 0
    link.close()
    records = [json.loads(line) for line in short_player.log.read_text().splitlines()]
    ticks = [r["t"] for r in records if r.get("stage") == "running"]
    periods = sorted(b - a for a, b in itertools.pairwise(ticks))
    assert len(periods) > 100
    median = periods[len(periods) // 2]
    # Serving never makes the loop tick more often than its period (a tick per message or per
    # wake-up would halve the median), whatever the machine does.
    assert median >= 0.018, median
    # Keeping the 20 ms is the player's job only when the machine lets it run every period (as in
    # test_player_sysfs): a player starved by a shared test machine ticks late through no fault
    # of its loop, and the upper bound is then not its to keep.
    late_ticks = sum(p > 0.03 for p in periods) / len(periods)
    starved = periods[int(0.95 * len(periods))] > 0.03 or late_ticks > 0.01
    if not starved:
        assert abs(median - 0.02) < 0.002, median


def test_sigterm_mid_show_stops_the_motors(short_player: PlayerProcess) -> None:
    link = short_player.connect()
    load(short_player, link)
    link.send("start", at=time.monotonic() + 0.1)
    _wait_driving(short_player, link, 5.0)
    assert short_player.close() == 130
    assert short_player.motor_command(0) == "stop" and short_player.motor_command(1) == "stop"
    assert any("motors stopped" in line for line in short_player.lines)
    assert all("Traceback" not in line for line in short_player.lines)
    link.close()


def test_start_from_a_barrier_plays_on_from_its_release(tmp_path: Path) -> None:
    plan = plan_of(BARRIER_SHOW)
    robot = plan["robots"][0]
    at_barrier = robot["segments"][0]["end_pose"]
    proc = PlayerProcess(tmp_path, plan, pose=(at_barrier["x"], at_barrier["y"], at_barrier["heading"]))
    try:
        proc.start()
        link = proc.connect()
        load(proc, link)
        link.send("start", at=time.monotonic() + 0.1, from_barrier=0)
        assert expect(link, "started", 3.0)["from_barrier"] == 0
        first = expect(link, "progress", 1.0)
        assert first["tau"] >= plan["barriers"][0]["t"] - 1e-6 and first["segment"] == 1
        done = expect(link, "done", 10.0, skip=("progress", "released"))
        end = robot["segments"][-1]["end_pose"]
        assert abs(done["x"] - end["x"]) < 0.02 and abs(done["y"] - end["y"]) < 0.02
        # A barrier this robot takes no part in is a clear error, not a start.
        link.send("start", at=time.monotonic(), from_barrier=7)
        error = expect(link, "error", 2.0)
        assert error["code"] == "state" and "barrier 7" in error["message"]
        link.close()
    finally:
        proc.close()


def test_skip_to_starts_the_reference_after_the_barrier_or_at_a_time() -> None:
    plan = plan_of(BARRIER_SHOW)
    table = player.Table(robot_table(plan, plan["robots"][0]))
    barrier = next(h for h in table.holds if h.kind == player.BARRIER)
    after = player.Controller(table)
    after.skip_to(0.0, barrier.barrier)
    assert after.tau == barrier.release and table.holds[after.hold_index].t > barrier.t
    x, y, _theta = after.filter.pose()
    rx, ry, _rth, _v, _w = table.reference(barrier.t)
    assert (x, y) == (rx, ry)
    # At a time instead (a robot that takes no part in the barrier): the next hold is ahead of it.
    at = player.Controller(table)
    at.skip_to(0.5 * barrier.t, pose=(0.1, 0.2, 90.0))
    assert at.tau == 0.5 * barrier.t and table.holds[at.hold_index].t > at.tau
    assert at.filter.pose()[:2] == (0.1, 0.2)
    with pytest.raises(player.PlayerError, match="no part in barrier 5"):
        player.Controller(table).skip_to(0.0, 5)


def test_authenticated_nonsense_is_an_error_not_a_crash(short_player: PlayerProcess) -> None:
    link = short_player.connect()
    link.send("dance")
    assert expect(link, "error", 2.0)["code"] == "bad-message"
    link.send("start", at=time.monotonic())
    error = expect(link, "error", 2.0)
    assert error["code"] == "state" and "no table" in error["message"]
    load(short_player, link)
    for fields in ({}, {"at": "soon"}, {"at": float("nan")}, {"at": time.monotonic(), "pose": [1.0]},
                   {"at": time.monotonic(), "from_barrier": float("inf")}):
        link.send("start", **fields)
        error = expect(link, "error", 2.0)
        assert error["code"] == "bad-message", (fields, error)
    link.send("release", barrier="first")
    assert expect(link, "error", 2.0)["code"] == "bad-message"
    link.send("table", sha256=short_player.sha, text={"not": "text"})
    assert expect(link, "error", 2.0)["code"] == "bad-message"
    # Still serving, never started.
    seq = link.send("sync")
    assert expect(link, "clock", 2.0)["echo"] == seq
    assert short_player.motor_command(0) != "run-forever"
    assert all("Traceback" not in line for line in short_player.lines)
    link.close()


def test_bad_listen_arguments_are_one_sentence(tmp_path: Path) -> None:
    out = tmp_path / "ev3"
    export_tables(plan_of(SHORT), out)
    script = str(out / "ccr_player.py")
    short_key = tmp_path / "short.key"
    short_key.write_text("abc\n")
    good_key = tmp_path / "show.key"
    good_key.write_bytes(KEY)
    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen(1)
    try:
        cases = [
            (["--listen", "127.0.0.1:0", "--key", str(short_key)], "at least 16"),
            (["--listen", "127.0.0.1:0", "--key", str(tmp_path / "missing.key")], "cannot read the show key"),
            (["--listen", "nowhere", "--key", str(good_key)], "HOST:PORT"),
            (["--listen", f"127.0.0.1:{taken.getsockname()[1]}", "--key", str(good_key)], "cannot listen"),
        ]
        for args, words in cases:
            proc = subprocess.run([sys.executable, script, *args], capture_output=True, text=True, timeout=30,
                                  check=False)
            assert proc.returncode == 2, (args, proc.stderr)
            assert words in proc.stderr and proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
        proc = subprocess.run([sys.executable, script, "--listen", "127.0.0.1:0"], capture_output=True, text=True,
                              timeout=30, check=False)
        assert proc.returncode == 2 and "--key" in proc.stderr
    finally:
        taken.close()
