"""The conductor's decisions against fake players: releases, waits, offsets, the lost-robot policy.

The players here are :class:`tests.targets.stage.fakes.FakePlayer` threads behind the ``Link``
interface (the real protocol and real player processes are in test_stage.py and test_faults.py).
The assertions are about causality and order (a release after the last arrival, a stop before
anything else), with generous bounds on the clock, so that a loaded machine does not fail them.
"""

from __future__ import annotations

import threading
import time
from dataclasses import replace
from typing import Any

import pytest

from ccr.targets.stage.conductor import Conductor, LinkClosedError, LinkError, ShowResult
from ccr.targets.stage.events import StageEvent
from tests.targets.stage.fakes import FakePlayer, stage_of, synthetic_plan


def _run(
    players: dict[str, FakePlayer], plan: dict[str, Any], tables: dict[str, Any], lost_robot: str = "stop-all",
    late_margin: float | None = None, **kwargs: Any,
) -> tuple[ShowResult, list[StageEvent]]:
    def connect(host: str, port: int, key: bytes, timeout: float) -> FakePlayer:
        del host, key, timeout
        return players[sorted(players)[port - 10000]]

    stage = stage_of(sorted(players), lost_robot)
    if late_margin is not None:
        stage = replace(stage, late_margin=late_margin)
    conductor = Conductor(plan, tables, stage, connect=connect, log=lambda _line: None, **kwargs)
    events: list[StageEvent] = []
    conductor.subscribe(events.append)
    result = _bounded(conductor.run, 30.0)
    return result, events


def _bounded(fn: Any, timeout: float) -> Any:
    box: list[Any] = []
    thread = threading.Thread(target=lambda: box.append(fn()), daemon=True)
    thread.start()
    thread.join(timeout)
    assert box, f"the conductor did not finish within {timeout} s"
    return box[0]


def test_release_waits_for_the_slowest_arrival() -> None:
    plan, tables = synthetic_plan({"A": 1.2, "B": 1.2}, [(["A", "B"], {"A": 0.2, "B": 0.5})])
    players = {"A": FakePlayer(tables["A"]), "B": FakePlayer(tables["B"], slowness=2.0)}
    result, events = _run(players, plan, tables)
    assert result.ok, result.reason
    bar = result.barriers[0]
    release_sent = {n: p.got("release")[0][0] for n, p in players.items()}
    # Causality: nobody is released before B (the slow one) has arrived, and A held meanwhile.
    assert all(t >= players["B"].arrivals[0] for t in release_sent.values())
    assert bar.last == ("B",)
    assert bar.waited["A"] > bar.waited["B"] >= 0
    assert bar.latency is not None and 0 <= bar.latency < 0.5
    # The release instant is one for both, on each player's clock.
    ats = {n: p.got("release")[0][1]["at"] for n, p in players.items()}
    assert ats["A"] == pytest.approx(ats["B"])
    kinds = [e.kind for e in events]
    assert kinds.index("started") < kinds.index("arrived") < kinds.index("released") < kinds.index("ended")
    assert [e.data["ok"] for e in events if e.kind == "ended"] == [True]


def test_start_instant_and_clock_offsets() -> None:
    plan, tables = synthetic_plan({"A": 0.3, "B": 0.3}, [])
    players = {"A": FakePlayer(tables["A"], offset=100.0), "B": FakePlayer(tables["B"], offset=-3.5)}
    result, events = _run(players, plan, tables)
    assert result.ok, result.reason
    for name, player in players.items():
        r = result.robots[name]
        assert r.offset is not None and r.uncertainty is not None
        assert abs(r.offset - player.offset) <= r.uncertainty + 1e-3
    start_a = players["A"].got("start")[0][1]["at"]
    start_b = players["B"].got("start")[0][1]["at"]
    # The same instant on two clocks 103.5 s apart.
    assert start_a - start_b == pytest.approx(103.5, abs=0.01)
    synced = [e for e in events if e.kind == "synchronised"]
    assert {e.robot for e in synced} == {"A", "B"}


def test_table_is_sent_only_when_the_player_lacks_it() -> None:
    plan, tables = synthetic_plan({"A": 0.2, "B": 0.2}, [])
    players = {"A": FakePlayer(tables["A"], has_table=True), "B": FakePlayer(tables["B"])}
    result, events = _run(players, plan, tables)
    assert result.ok
    assert "table" not in players["A"].kinds() and players["B"].kinds().count("table") == 1
    assert result.robots["A"].sent_table is False and result.robots["B"].sent_table is True
    loaded = {e.robot: e.data["sent"] for e in events if e.kind == "loaded"}
    assert loaded == {"A": False, "B": True}
    # Everything is loaded before the start goes out.
    for player in players.values():
        kinds = player.kinds()
        assert kinds.index("load") < kinds.index("start")


def test_a_human_arrives_at_its_planned_time() -> None:
    # The performer H needs 0.8 s to the barrier; the robot is there at 0.1 s and waits for H.
    plan, tables = synthetic_plan({"A": 1.0}, [(["A", "H"], {"A": 0.1, "H": 0.8})], humans={"H": 1.2})
    players = {"A": FakePlayer(tables["A"])}
    result, _events = _run(players, plan, tables)
    assert result.ok, result.reason
    bar = result.barriers[0]
    assert bar.released is not None and bar.released >= 0.8
    assert bar.last == ("H",)
    assert bar.waited["A"] >= 0.6


def test_stop_all_stops_everyone_and_names_the_lost_robot() -> None:
    plan, tables = synthetic_plan({"A": 3.0, "B": 3.0}, [(["A", "B"], {"A": 0.2, "B": 0.2}),
                                                         (["A", "B"], {"A": 2.5, "B": 2.5})])
    players = {"A": FakePlayer(tables["A"]), "B": FakePlayer(tables["B"], silent_after=0)}
    result, events = _run(players, plan, tables, lost_robot="stop-all")
    assert result.outcome == "lost" and result.lost == ["B"]
    assert "B" in result.reason and "silent" in result.reason
    lost = [e for e in events if e.kind == "lost"]
    assert [e.robot for e in lost] == ["B"]
    # B went silent once it had arrived at barrier 0 (both are released there); A is stopped
    # after that, long before it reaches barrier 1.
    stop_at = players["A"].got("stop")[0][0]
    assert stop_at >= players["B"].arrivals[0]
    assert [m["barrier"] for _t, m in players["A"].got("release")] == [0]
    assert 1 not in players["A"].arrivals
    assert "done" not in players["A"].sent


def test_hold_at_barrier_lets_the_others_reach_their_next_barrier() -> None:
    plan, tables = synthetic_plan(
        {"A": 3.0, "B": 3.0},
        [(["A", "B"], {"A": 0.2, "B": 0.2}), (["A"], {"A": 0.8}), (["A", "B"], {"A": 1.6, "B": 1.6})],
    )
    players = {"A": FakePlayer(tables["A"]), "B": FakePlayer(tables["B"], silent_after=0)}
    result, _events = _run(players, plan, tables, lost_robot="hold-at-barrier")
    assert result.outcome == "lost" and result.lost == ["B"]
    # Both leave barrier 0 (B is lost only after it), then A plays on to barrier 1 (its own)
    # and holds there: no barrier is released once a robot is lost; then it is stopped.
    assert [m["barrier"] for _t, m in players["A"].got("release")] == [0]
    assert 1 in players["A"].arrivals and 2 not in players["A"].arrivals
    assert players["A"].got("stop")[0][0] >= players["A"].arrivals[1]


def test_unreachable_robot_fails_the_setup() -> None:
    plan, tables = synthetic_plan({"A": 0.2, "B": 0.2}, [])
    good = FakePlayer(tables["A"])

    def connect(host: str, port: int, key: bytes, timeout: float) -> FakePlayer:
        del host, key, timeout
        if port == 10001:
            raise LinkError("cannot connect to 127.0.0.1:10001 (connection refused); is its player running?")
        return good

    conductor = Conductor(plan, tables, stage_of(["A", "B"]), connect=connect, log=lambda _l: None)
    result = _bounded(conductor.run, 20.0)
    assert result.outcome == "setup-failed"
    assert "B" in result.reason and "connection refused" in result.reason
    assert "start" not in good.kinds()


def test_refused_message_is_reported_and_not_obeyed() -> None:
    plan, tables = synthetic_plan({"A": 0.6}, [])
    player = FakePlayer(tables["A"])
    player.refuse_next("forged: the tag does not match")
    result, events = _run({"A": player}, plan, tables)
    assert result.ok
    refused = [e for e in events if e.kind == "refused"]
    assert refused and "forged" in refused[0].data["reason"]


def test_stop_from_show_control_mid_show() -> None:
    plan, tables = synthetic_plan({"A": 5.0, "B": 5.0}, [])
    players = {"A": FakePlayer(tables["A"]), "B": FakePlayer(tables["B"])}

    def connect(host: str, port: int, key: bytes, timeout: float) -> FakePlayer:
        del host, key, timeout
        return players[sorted(players)[port - 10000]]

    conductor = Conductor(plan, tables, stage_of(["A", "B"]), connect=connect, log=lambda _l: None)

    def on_event(event: StageEvent) -> None:
        if event.kind == "progress" and event.t is not None and event.t > 0.3:
            conductor.stop()

    conductor.subscribe(on_event)
    result = _bounded(conductor.run, 20.0)
    assert result.outcome == "stopped" and "show control" in result.reason
    for player in players.values():
        assert [k for k in player.kinds() if k != "bye"][-1] == "stop"
        assert "done" not in player.sent


def test_wait_for_go_holds_the_start() -> None:
    plan, tables = synthetic_plan({"A": 0.2}, [])
    player = FakePlayer(tables["A"])

    def connect(host: str, port: int, key: bytes, timeout: float) -> FakePlayer:
        del host, port, key, timeout
        return player

    conductor = Conductor(plan, tables, stage_of(["A"]), connect=connect, wait_for_go=True, log=lambda _l: None)
    went: list[float] = []

    def on_event(event: StageEvent) -> None:
        # Go comes a while after loading; the heartbeats keep the idle player from being lost.
        if event.kind == "loaded":
            def later() -> None:
                went.append(1.0)
                conductor.go()

            threading.Timer(0.6, later).start()

    conductor.subscribe(on_event)
    result = _bounded(conductor.run, 20.0)
    assert result.ok, result.reason
    assert went and player.kinds().count("start") == 1
    assert player.got("start")[0][0] >= player.got("load")[0][0] + 0.5


def test_a_failing_subscriber_is_dropped_and_the_show_goes_on() -> None:
    plan, tables = synthetic_plan({"A": 0.3}, [])
    player = FakePlayer(tables["A"])
    logged: list[str] = []

    def connect(host: str, port: int, key: bytes, timeout: float) -> FakePlayer:
        del host, port, key, timeout
        return player

    conductor = Conductor(plan, tables, stage_of(["A"]), connect=connect, log=logged.append)
    calls: list[str] = []

    def broken(event: StageEvent) -> None:
        calls.append(event.kind)
        raise RuntimeError("observer bug")

    conductor.subscribe(broken)
    result = _bounded(conductor.run, 20.0)
    assert result.ok
    assert calls == ["connected"]
    assert any("observer bug" in line for line in logged)


def test_a_robot_that_talks_but_never_arrives_is_given_up_under_hold_at_barrier() -> None:
    plan, tables = synthetic_plan({"A": 1.0, "B": 1.0}, [(["A", "B"], {"A": 0.2, "B": 0.3})])
    # B reports progress as ever, but at this pace it would arrive after 300 s: it is stuck.
    players = {"A": FakePlayer(tables["A"]), "B": FakePlayer(tables["B"], slowness=1000.0)}
    result, events = _run(players, plan, tables, lost_robot="hold-at-barrier", late_margin=1.0)
    assert result.outcome == "lost" and result.lost == ["B"], result.reason
    assert result.robots["B"].lost is not None
    assert result.robots["B"].lost.startswith("late: not at barrier 0 (line 10) ")
    assert "after the latest planned arrival there (0.30 s of show time)" in result.robots["B"].lost
    [lost] = [e for e in events if e.kind == "lost"]
    assert (lost.robot, lost.barrier, lost.data["late"]) == ("B", 0, True)
    assert lost.t is not None and lost.t >= 0.3 + 1.0  # never before the margin has passed
    # A waited on its mark all along: never late itself; it was stopped once B was given up.
    assert 0 in players["A"].arrivals and not result.robots["A"].lost
    assert players["A"].got("stop") and not players["A"].got("release")


class _HangsUpMidShow(FakePlayer):
    """A player that gives the link up mid-show: its "stopped" (and why) and its close wait in
    the conductor's receive buffer while the conductor's next heartbeat finds the link broken."""

    def __init__(self, table: dict[str, Any]) -> None:
        super().__init__(table)
        self.hung_up = False

    def send(self, kind: str, **fields: Any) -> None:
        if kind == "ping" and self._start is not None and not self.hung_up and time.monotonic() >= self._start + 0.2:
            self.hung_up = True
            self.closed = True  # its robot stops playing
            raise LinkClosedError("the link to Bot broke while sending (Broken pipe)")
        super().send(kind, **fields)


def test_a_heartbeat_that_finds_the_link_broken_does_not_hide_why_the_player_went() -> None:
    # The heartbeat goes out from the conductor's thread while the robot's worker thread reads.
    # The player's last words are made readable only once the failed send has been handled:
    # the interleaving in which the send's "broken pipe" used to be the reason for the loss.
    plan, tables = synthetic_plan({"Bot": 3.0}, [])
    bot = _HangsUpMidShow(tables["Bot"])
    conductor = Conductor(plan, tables, stage_of(["Bot"]), connect=lambda *_a: bot, log=lambda _line: None)
    send = conductor._send

    def send_then_the_reader_reads(robot: Any, kind: str, **fields: Any) -> None:
        send(robot, kind, **fields)
        if bot.hung_up and bot.outbox.empty() and "stopped" not in bot.sent:
            bot.outbox.put({"type": "stopped", "reason": "silence"})
            bot.outbox.put(LinkClosedError("Bot closed the link"))

    conductor._send = send_then_the_reader_reads  # type: ignore[method-assign]
    result = _bounded(conductor.run, 30.0)
    assert result.outcome == "lost" and result.lost == ["Bot"], result.reason
    assert "it stopped itself (silence)" in result.reason, result.reason


def test_a_send_failure_the_reader_never_explains_still_loses_the_robot() -> None:
    # A player that stops reading but goes on talking: only the send knows; the robot is lost
    # for the send's reason after the silence limit, not kept forever.
    plan, tables = synthetic_plan({"Bot": 30.0}, [])

    class StopsReading(FakePlayer):
        def send(self, kind: str, **fields: Any) -> None:
            if kind == "ping" and self._start is not None:
                raise LinkClosedError("Bot does not read what is sent to it (9000 bytes pending)")
            super().send(kind, **fields)

    players: dict[str, FakePlayer] = {"Bot": StopsReading(tables["Bot"])}
    result, events = _run(players, plan, tables)
    assert result.outcome == "lost", result.reason
    assert "connection closed (Bot does not read what is sent to it" in result.reason, result.reason
    assert [e.kind for e in events if e.kind in ("lost", "stopped", "ended")] == ["lost", "stopped", "ended"]


def test_a_link_opened_after_the_show_ended_is_closed() -> None:
    # A fails at once; B's connection completes only after the run has returned (a slow network).
    # Left open, B's link would keep its player busy for the next conductor (a rehearsal's next run).
    plan, tables = synthetic_plan({"A": 1.0, "B": 1.0}, [])
    b = FakePlayer(tables["B"])
    ended = threading.Event()

    def connect(host: str, port: int, key: bytes, timeout: float) -> FakePlayer:
        del host, key, timeout
        if port == 10000:
            raise LinkError("cannot connect to 127.0.0.1:10000 (connection refused)")
        assert ended.wait(30)
        return b

    conductor = Conductor(plan, tables, stage_of(["A", "B"]), connect=connect, log=lambda _line: None)
    result = _bounded(conductor.run, 30.0)
    ended.set()
    assert result.outcome == "setup-failed" and "A (127.0.0.1:10000)" in result.reason, result.reason
    deadline = time.monotonic() + 30.0
    while not b.closed and time.monotonic() < deadline:
        time.sleep(0.01)
    assert b.closed, "B's link, opened after the show had ended, was left open"
    assert "start" not in b.kinds()
