"""The conductor: connects to every robot's player, starts them together, releases the barriers.

One :class:`Conductor` runs one show.  :meth:`Conductor.run` blocks until the show is over and
returns a :class:`ShowResult`; everything that happens on the way is published as a
:class:`~ccr.targets.stage.events.StageEvent` to the subscribers (the console, OSC, the live view,
the recorder), and show control drives it through the :class:`~ccr.targets.stage.events.ShowControl`
methods, from any thread.

How it works (docs/stage-protocol.md has the messages):

- One worker thread per robot connects, handshakes, estimates the clock offset from several round
  trips (Cristian's method: the sample with the smallest round trip wins; its half round trip is
  the uncertainty), and loads the table by hash (sent only when the player lacks it).  Then the
  thread only reads: every message goes into one queue.
- The conductor's own thread takes the queue, sends a heartbeat to every robot every
  :data:`HEARTBEAT` seconds, declares a robot lost after :data:`SILENCE` (0.3) s without a valid
  message (or when its connection closes), and decides every release.  Nothing else sends, so the
  order of what a robot receives is the order of the decisions.
- The show starts at one instant of the conductor's clock, sent to each player on its own clock
  (instant + offset).  A barrier is released when its last participant has arrived and settled:
  the release instant is :data:`RELEASE_LEAD` after that arrival, so every participant receives the
  release before the instant and all leave together.  A human performer (no player) "arrives" at
  its planned time, shifted by the waits at the barriers before.
- A lost robot applies the stage file's ``[safety] lost_robot``: ``stop-all`` stops everyone at
  once; ``hold-at-barrier`` releases no barrier any more, so the others play on to their next
  barrier and hold there; the show then ends, not ok, naming the robot.
"""

from __future__ import annotations

import hashlib
import json
import queue
import sys
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

from ccr.targets.stage.config import DEFAULT_SILENCE, StageConfig
from ccr.targets.stage.events import EventKind, StageEvent, Subscriber

__all__ = [
    "HEARTBEAT",
    "RELEASE_LEAD",
    "SILENCE",
    "BarrierResult",
    "Conductor",
    "Link",
    "LinkClosedError",
    "LinkError",
    "MessageRefusedError",
    "RobotResult",
    "ShowResult",
    "table_text",
]

#: The conductor sends something to every robot at least this often (s); the players stop after
#: 0.3 s of silence, so three heartbeats may be lost before a robot stops.
HEARTBEAT = 0.05
#: A robot that sends nothing valid for this long (s) is lost (it sends progress at 10 Hz); the
#: stage file's ``[safety] silence`` may raise it for a simulated stage on a busy computer.
SILENCE = DEFAULT_SILENCE
#: Round trips per robot for the clock offset.
SYNC_ROUNDS = 12
#: The common start is this long (s) after every robot is ready, plus twice the worst round trip.
START_LEAD = 0.5
#: A barrier's release instant is this long (s) after its last arrival: long enough for the
#: release to reach every participant before the instant, on a LAN.
RELEASE_LEAD = 0.05
#: Time limits (s) of the setup: the connection, each reply, the whole setup of one robot.
CONNECT_TIMEOUT = 5.0
REPLY_TIMEOUT = 5.0
SETUP_TIMEOUT = 60.0
#: Once stopped (lost robot, stop, Ctrl-C), the conductor waits this long (s) for each robot to
#: confirm that its motors stopped before it closes the links.
STOP_CONFIRM = 1.0


class LinkError(Exception):
    """A robot cannot be reached or refused us; the message is one sentence for the technician."""


class LinkClosedError(LinkError):
    """The connection ended (the player died, the network dropped it)."""


class MessageRefusedError(LinkError):
    """One message failed authentication or parsing; it was dropped (the link itself goes on)."""


class Link(Protocol):
    """An authenticated session with one player (docs/stage-protocol.md), after the handshake."""

    #: What the player said at the handshake (its protocol version, its name ...).
    hello: dict[str, Any]

    def send(self, kind: str, **fields: Any) -> None:
        """Send one message of type ``kind``; raises :class:`LinkClosedError` if the connection is gone."""

    def receive(self, timeout: float) -> dict[str, Any] | None:
        """The next valid message, or None after ``timeout`` s; raises LinkClosedError / MessageRefusedError."""

    def close(self) -> None:
        """Close the connection (idempotent)."""


#: Opens a link: (host, port, key, timeout) -> Link, or raises LinkError with the reason.
Connect = Callable[[str, int, bytes, float], Link]


def table_text(doc: dict[str, Any]) -> str:
    """The table's JSON text exactly as sent and hashed (the same bytes ``ccr ev3 export`` writes)."""
    return json.dumps(doc, allow_nan=False, separators=(",", ":"))


@dataclass
class RobotResult:
    """What the conductor knows of one robot at the end."""

    name: str
    address: str
    offset: float | None = None  # s: player clock - conductor clock
    uncertainty: float | None = None  # s: half the best round trip
    rtt: float | None = None
    sha256: str = ""
    sent_table: bool = False
    done: bool = False
    lost: str | None = None  # why, when lost
    messages_in: int = 0
    messages_out: int = 0


@dataclass
class BarrierResult:
    """One barrier: when it was planned, when it was released, who waited for whom."""

    index: int
    line: int | None
    participants: tuple[str, ...]
    planned: float  # s of show time
    released: float | None = None  # s of show time
    arrivals: dict[str, float] = field(default_factory=dict)  # robot -> s of show time
    waited: dict[str, float] = field(default_factory=dict)  # robot -> s held before the release
    last: tuple[str, ...] = ()
    latency: float | None = None  # s from the last arrival to the release instant
    skipped: bool = False  # the show started at or after it (a rehearsal from a later barrier)

    @property
    def lateness(self) -> float | None:
        """Seconds the release came after the plan's release time (negative: early)."""
        return None if self.released is None else self.released - self.planned


#: ``rehearse``: show control asked for a rehearsal from a barrier (``ShowResult.rehearse_from``);
#: the robots were stopped if the show was running, and the command drives them there next.
Outcome = Literal["ended", "setup-failed", "lost", "stopped", "interrupted", "rehearse"]


@dataclass
class ShowResult:
    """How the show ended: ``outcome`` and its one-line ``reason``, per robot and per barrier."""

    outcome: Outcome
    reason: str
    robots: dict[str, RobotResult]
    barriers: list[BarrierResult]
    duration: float | None = None  # s of show time, when it started
    started: bool = False
    worst_gap: float = 0.0  # s: the longest the conductor's loop went without a turn
    rehearse_from: int | None = None  # the barrier show control asked to rehearse from

    @property
    def ok(self) -> bool:
        """Whether the whole show played."""
        return self.outcome == "ended"

    @property
    def lost(self) -> list[str]:
        """The robots that were lost, in the order they were lost."""
        return [r.name for r in sorted(self.robots.values(), key=lambda r: r.name) if r.lost]


@dataclass
class _Robot:
    """The conductor's live record of one robot (touched by the conductor's thread only)."""

    result: RobotResult
    table: dict[str, Any]
    host: str
    port: int
    link: Link | None = None
    ready: bool = False
    last_heard: float = 0.0
    last_sent: float = 0.0
    waiting_at: int | None = None
    stopped_confirmed: bool = False
    #: (conductor clock, reason) of the first send that failed: the worker's reader, which reads
    #: on to the player's last words and its close, names the cause; this is the fallback.
    send_failed: tuple[float, str] | None = None
    arrived: dict[int, float] = field(default_factory=dict)  # barrier -> conductor clock
    #: (releases so far, next barrier or None for the end, when due there in s of show time).
    due: tuple[int, int | None, float] | None = None


@dataclass
class _Human:
    """A performer without a player: follows its plan, shifted by the waits at its barriers."""

    name: str
    arrivals: dict[int, float]  # barrier -> planned show time of arrival
    end: float


class Conductor:
    """Runs one show on the robots of ``stage`` (implements ``ShowControl``; ``subscribe`` for events).

    ``plan`` is the plan.json document, ``tables`` every deployable robot's table document (by
    robot name, as ``ccr ev3 export`` makes them).  ``wait_for_go`` holds the start until
    :meth:`go`.  ``from_barrier`` K starts the show at barrier K's planned release, every robot
    standing where the plan has it then (``ccr run --from-barrier`` drives them there first).
    ``connect`` opens a link (the real protocol by default; tests pass fakes); ``clock`` is the
    conductor's monotonic clock.  ``load_tables=False`` gives no table to a player that already
    holds one of this robot (with ``wait_for_go``: the players report where they stand).
    ``cue_barriers`` is how many barriers a from-barrier cue may name (the show's, for the
    conductor of a rehearsal drive; this plan's by default).
    """

    def __init__(
        self,
        plan: dict[str, Any],
        tables: dict[str, dict[str, Any]],
        stage: StageConfig,
        *,
        wait_for_go: bool = False,
        from_barrier: int | None = None,
        load_tables: bool = True,
        connect: Connect | None = None,
        clock: Callable[[], float] = time.monotonic,
        silence: float | None = None,
        log: Callable[[str], None] | None = None,
        cue_barriers: int | None = None,
    ) -> None:
        self.plan = plan
        self.stage = stage
        self.wait_for_go = wait_for_go
        self.clock = clock
        self.silence = stage.silence if silence is None else silence
        self._log = log or (lambda line: print(line, file=sys.stderr))
        self._connect = connect or _default_connect
        self._subscribers: list[Subscriber] = []
        self._subscribers_lock = threading.Lock()
        self._inbox: queue.Queue[tuple[str, str | None, Any]] = queue.Queue()
        self._closing = threading.Event()
        missing = sorted(set(tables) - set(stage.robots))
        if missing:
            raise ValueError(
                f"{stage.path}: the show's robot {missing[0]} has no [robots.{missing[0]}] address; add one"
            )
        extra = sorted(set(stage.robots) - set(tables))
        if extra:
            raise ValueError(f"{stage.path}: [robots.{extra[0]}] is not a robot of the show; remove it or fix the name")
        self.robots: dict[str, _Robot] = {}
        for name, doc in tables.items():
            rc = stage.robots[name]
            text = table_text(doc)
            result = RobotResult(name, rc.address, sha256=hashlib.sha256(text.encode("utf-8")).hexdigest())
            self.robots[name] = _Robot(result, doc, rc.host, rc.port)
        self._texts = {name: table_text(doc) for name, doc in tables.items()}
        self.barriers = [
            BarrierResult(
                index=k,
                line=(bar.get("src") or {}).get("line"),
                participants=tuple(bar["robots"]),
                planned=float(bar["t"]),
            )
            for k, bar in enumerate(plan["barriers"])
        ]
        self._planned_arrivals = [{r: float(t) for r, t in bar["arrivals"].items()} for bar in plan["barriers"]]
        self.start_barrier = self._check_from_barrier(from_barrier)
        self._cue_barriers = len(self.barriers) if cue_barriers is None else cue_barriers
        self.load_tables = load_tables
        self.humans = {
            r["name"]: _Human(
                r["name"],
                {k: a[r["name"]] for k, a in enumerate(self._planned_arrivals) if r["name"] in a},
                max([float(s["t_end"]) for s in r["segments"]], default=0.0),
            )
            for r in plan["robots"]
            if r["name"] not in tables
        }
        #: Each robot's planned end (s of plan time): when its ``done`` is due.
        self._ends = {
            r["name"]: max([float(seg["t_end"]) for seg in r["segments"]], default=0.0) for r in plan["robots"]
        }
        self.start_at: float | None = None
        self._go = False
        self._lost_any = False
        self._stopping: str | None = None
        #: Barriers released during this run: what a robot is due next changes with it.
        self._releases = 0
        #: The longest time (s) between two turns of the conductor's loop: the worst heartbeat gap.
        self.worst_gap = 0.0

    def _check_from_barrier(self, index: int | None) -> int | None:
        """``index`` when the show can start there (a ``ValueError`` otherwise); every barrier
        released by then in the plan counts as released at its planned time."""
        if index is None:
            return None
        if not 0 <= index < len(self.barriers):
            span = f"0 to {len(self.barriers) - 1}" if self.barriers else "none: the show has no synchronize()"
            raise ValueError(f"--from-barrier {index}: no such barrier (the show's barriers: {span})")
        begin = self.barriers[index].planned
        for bar in self.barriers:
            if bar.index == index or bar.planned <= begin + 1e-9:
                bar.released, bar.skipped = bar.planned, True
        return index

    # --- show control (any thread) ----------------------------------------------------------

    def subscribe(self, callback: Subscriber) -> None:
        """Call ``callback`` with every event from now on (on the conductor's thread)."""
        with self._subscribers_lock:
            self._subscribers.append(callback)

    def unsubscribe(self, callback: Subscriber) -> None:
        """Stop calling ``callback``."""
        with self._subscribers_lock:
            if callback in self._subscribers:
                self._subscribers.remove(callback)

    def go(self) -> None:
        """Start the show once every robot is ready (with ``wait_for_go``; else it starts by itself)."""
        self._inbox.put(("control", None, ("go", None)))

    def stop(self) -> None:
        """Stop every robot where it is; the show ends, not ok."""
        self._inbox.put(("control", None, ("stop", None)))

    def estop(self) -> None:
        """Emergency stop: every motor off at once; the show ends, not ok."""
        self._inbox.put(("control", None, ("estop", None)))

    def from_barrier(self, index: int) -> None:
        """Rehearsal from barrier ``index``: the run ends (stopping every robot if the show runs),
        with outcome ``rehearse``; ``ccr run`` then drives the robots there and waits for go."""
        self._inbox.put(("control", None, ("from_barrier", index)))

    # --- the show ---------------------------------------------------------------------------

    def run(self) -> ShowResult:
        """Play the show; returns when it has ended, failed or was interrupted (Ctrl-C: stops all)."""
        workers = [
            threading.Thread(target=self._worker, args=(robot,), name=f"ccr-link-{name}", daemon=True)
            for name, robot in self.robots.items()
        ]
        for worker in workers:
            worker.start()
        try:
            result = self._loop()
        except KeyboardInterrupt:
            self._stop_all("stop", "interrupted (Ctrl-C)")
            result = self._result("interrupted", "interrupted (Ctrl-C); every robot was sent a stop")
        finally:
            self._closing.set()
            for robot in self.robots.values():
                if robot.link is not None:
                    if robot.ready and robot.result.lost is None:
                        self._send(robot, "bye")  # the player stops, holds and listens again
                    robot.link.close()
        self._publish("ended", data={"ok": result.ok, "reason": result.reason})
        return result

    def show_time(self, when: float | None = None) -> float | None:
        """Seconds since the common start (conductor's clock); None before the start is chosen."""
        if self.start_at is None:
            return None
        return (self.clock() if when is None else when) - self.start_at

    # --- the worker threads -------------------------------------------------------------------

    def _worker(self, robot: _Robot) -> None:
        name = robot.result.name
        try:
            link = self._setup(robot)
        except LinkError as exc:
            self._inbox.put(("failed", name, str(exc)))
            self._close_if_over(robot)
            return
        except Exception as exc:
            self._inbox.put(("failed", name, f"{type(exc).__name__}: {exc}"))
            self._close_if_over(robot)
            return
        if self._close_if_over(robot):
            return
        self._inbox.put(("ready", name, link))
        while not self._closing.is_set():
            try:
                message = link.receive(0.1)
            except MessageRefusedError as exc:
                self._inbox.put(("refused", name, str(exc)))
                continue
            except LinkError as exc:
                if not self._closing.is_set():
                    self._inbox.put(("closed", name, str(exc)))
                return
            if message is not None:
                self._inbox.put(("message", name, message))

    def _close_if_over(self, robot: _Robot) -> bool:
        """Close ``robot``'s link if the show ended while its worker set it up; whether it did.

        ``run`` closes the links it finds when it ends; a link opened after that (a slow
        connection, a setup another robot's failure cut short) would hold the player busy, and
        the next conductor (a rehearsal's next run) would find it so.  ``robot.link`` is set
        before this check and ``_closing`` before ``run`` reads the links: one of the two closes it.
        """
        if not self._closing.is_set():
            return False
        if robot.link is not None:
            robot.link.close()
        return True

    def _setup(self, robot: _Robot) -> Link:
        """Connect, synchronise, load: everything before the show (in the robot's worker thread)."""
        name = robot.result.name
        deadline = self.clock() + SETUP_TIMEOUT
        link = self._connect(robot.host, robot.port, self.stage.key, CONNECT_TIMEOUT)
        robot.link = link
        self._inbox.put(("connected", name, dict(link.hello)))
        best: tuple[float, float] | None = None  # (rtt, offset)
        for _ in range(SYNC_ROUNDS):
            t0 = self.clock()
            link.send("sync", t=t0)
            reply = self._reply(name, link, ("clock",), deadline)
            while reply.get("t_conductor", t0) != t0:  # the answer to an earlier round
                reply = self._reply(name, link, ("clock",), deadline)
            t1 = self.clock()
            player_time = float(reply["t"])
            rtt = t1 - t0
            offset = player_time - 0.5 * (t0 + t1)
            if best is None or rtt < best[0]:
                best = (rtt, offset)
        assert best is not None
        robot.result.rtt, robot.result.offset = best
        robot.result.uncertainty = 0.5 * best[0]
        self._inbox.put(("synchronised", name, None))
        if not self.load_tables and link.hello.get("robot") == name:
            # Asking where the robots stand: a new table would reset the player's estimate to the
            # table's start. A player that holds none was just started, on its initial mark: it
            # gets the table (it reports progress only with one).
            return link
        link.send("load", sha256=robot.result.sha256)
        reply = self._reply(name, link, ("have", "need"), deadline)
        if reply["type"] == "need":
            link.send("table", sha256=robot.result.sha256, text=self._texts[name])
            reply = self._reply(name, link, ("have",), deadline)
            robot.result.sent_table = True
        if reply.get("sha256") not in (None, robot.result.sha256):
            raise LinkError(f"{name} loaded table {reply.get('sha256')}, not {robot.result.sha256}")
        self._inbox.put(("loaded", name, None))
        return link

    def _reply(self, name: str, link: Link, kinds: tuple[str, ...], deadline: float) -> dict[str, Any]:
        """The next message of one of ``kinds`` (others are dropped), with heartbeats while waiting.

        A player that takes long over a message (checking and caching a large table on a slow
        brick) must still hear from us every 0.1 s, or it gives the link up as silent.
        """
        waited_since = self.clock()
        while True:
            if self._closing.is_set():
                raise LinkError("the show ended during the setup")
            now = self.clock()
            left = min(REPLY_TIMEOUT - (now - waited_since), deadline - now)
            if left <= 0:
                raise LinkError(f"no {' or '.join(kinds)} reply within {REPLY_TIMEOUT:g} s")
            try:
                message = link.receive(min(left, HEARTBEAT))
            except MessageRefusedError as exc:
                self._inbox.put(("refused", name, str(exc)))
                continue
            if message is None:
                link.send("ping")
                continue
            if message.get("type") == "error":
                raise LinkError(f"the player refused: {message.get('message') or message.get('reason')}")
            if message.get("type") in kinds:
                return message

    # --- the conductor's thread ---------------------------------------------------------------

    def _loop(self) -> ShowResult:
        setup_deadline = self.clock() + SETUP_TIMEOUT + CONNECT_TIMEOUT
        last = self.clock()
        while True:
            now = self.clock()
            self.worst_gap = max(self.worst_gap, now - last)
            last = now
            self._heartbeat(now)
            wait = max(0.0, HEARTBEAT - (self.clock() - now))
            try:
                kind, name, payload = self._inbox.get(timeout=wait)
            except queue.Empty:
                kind, name, payload = "tick", None, None
            result = self._handle(kind, name, payload)
            if result is not None:
                return result
            result = self._check(setup_deadline)
            if result is not None:
                return result

    def _handle(self, kind: str, name: str | None, payload: Any) -> ShowResult | None:
        if kind == "control":
            return self._control(*payload)
        if name is None:
            return None
        robot = self.robots[name]
        if kind in ("ready", "message"):
            robot.last_heard = self.clock()  # only a valid message counts as hearing from it
        if kind == "failed":
            if self.start_at is None:
                self._stop_all("stop", "setup failed")
                return self._result("setup-failed", f"{name} ({robot.result.address}): {payload}")
            return self._lose(robot, str(payload))
        if kind == "closed":
            return self._lose(robot, f"connection closed ({payload})")
        if kind == "message":
            robot.result.messages_in += 1
            return self._message(robot, payload)
        if kind == "ready":
            robot.ready = True
            robot.link = payload
        elif kind == "refused":
            self._log(f"ccr: refused a message from {name}: {payload}")
            self._publish("refused", name, data={"reason": payload})
        else:
            self._publish_setup(kind, robot, payload)
        return None

    def _publish_setup(self, kind: str, robot: _Robot, payload: Any) -> None:
        r = robot.result
        if kind == "connected":
            self._publish("connected", r.name, data={"address": r.address, **payload})
        elif kind == "synchronised":
            self._publish("synchronised", r.name, data={"offset": r.offset, "uncertainty": r.uncertainty})
        elif kind == "loaded":
            self._publish("loaded", r.name, data={"sha256": r.sha256, "sent": r.sent_table})

    def _message(self, robot: _Robot, message: dict[str, Any]) -> ShowResult | None:
        kind = message.get("type")
        if kind == "progress":
            self._progress(robot, message)
        elif kind == "arrived":
            self._arrived(robot, message)
        elif kind == "done":
            robot.result.done = True
        elif kind == "stopped":
            robot.stopped_confirmed = True
            if self._stopping is None and not robot.result.done:
                return self._lose(robot, f"it stopped itself ({message.get('reason', 'no reason given')})")
        elif kind == "error":
            why = message.get("message") or message.get("reason") or "no reason given"
            if message.get("code") in ("refused", "bad-message"):
                # The player dropped a frame of ours (it says which); it goes on, so do we.
                self._log(f"ccr: {robot.result.name} refused a message: {why}")
                return None
            return self._lose(robot, f"its player reported an error: {why}")
        return None

    def _progress(self, robot: _Robot, message: dict[str, Any]) -> None:
        data: dict[str, Any] = {k: message[k] for k in ("x", "y", "heading", "segment", "lateness") if k in message}
        pose = message.get("pose")
        if isinstance(pose, list) and len(pose) == 3:
            data.update(x=pose[0], y=pose[1], heading=pose[2])
        planned_time = message.get("tau")
        if planned_time is None and "lateness" in message and self.start_at is not None:
            planned_time = (self.show_time() or 0.0) - float(message["lateness"])
        if planned_time is not None:
            smp = robot.table["samples"]
            i = max(0, min(len(smp["x"]) - 1, round(float(planned_time) / float(robot.table["dt"]))))
            data.update(planned_x=smp["x"][i], planned_y=smp["y"][i], planned_heading=smp["heading"][i])
        self._publish("progress", robot.result.name, data=data)

    def _arrived(self, robot: _Robot, message: dict[str, Any]) -> None:
        index = int(message["barrier"])
        if not 0 <= index < len(self.barriers) or robot.result.name not in self.barriers[index].participants:
            self._log(f"ccr: {robot.result.name} reports barrier {index}, which is not one of its barriers; ignored")
            return
        now = self.clock()
        when = message.get("t")
        # The player's own instant of arrival, on our clock, when it says; else when we heard it.
        arrived = now if when is None or robot.result.offset is None else min(now, float(when) - robot.result.offset)
        robot.arrived[index] = arrived
        robot.waiting_at = index
        bar = self.barriers[index]
        show = self.show_time(arrived) or 0.0
        bar.arrivals[robot.result.name] = show
        lateness = message.get("lateness")
        if not isinstance(lateness, (int, float)):
            planned = self._planned_arrivals[index].get(robot.result.name, bar.planned)
            lateness = show - planned - self._delay_before(index)
        self._publish("arrived", robot.result.name, index, {"lateness": float(lateness)})

    def _control(self, command: str, argument: Any) -> ShowResult | None:
        if command == "go":
            self._go = True
        elif command in ("stop", "estop"):
            what = "stop" if command == "stop" else "emergency stop"
            self._stop_all(command, f"{what} from show control")
            return self._result("stopped", f"{what} from show control; every robot was sent a {command}")
        elif command == "from_barrier":
            if not isinstance(argument, int) or not 0 <= argument < self._cue_barriers:
                self._log(f"ccr: from-barrier {argument!r}: no such barrier; ignored")
                return None
            if self.start_at is not None:
                self._stop_all("stop", f"rehearsal from barrier {argument} (show control)")
            result = self._result("rehearse", f"rehearsal from barrier {argument} asked by show control")
            result.rehearse_from = argument
            return result
        return None

    def _check(self, setup_deadline: float) -> ShowResult | None:
        now = self.clock()
        result = self._check_links(now)
        if result is not None:
            return result
        if self.start_at is None:
            if all(r.ready for r in self.robots.values()):
                if not self.wait_for_go or self._go:
                    self._start()
            elif now > setup_deadline:
                late = sorted(r.result.name for r in self.robots.values() if not r.ready)
                self._stop_all("stop", "setup timed out")
                return self._result("setup-failed", f"{', '.join(late)} not ready within {SETUP_TIMEOUT:g} s")
            return None
        if not self._lost_any:
            self._release_ready()
        return self._overdue(now) or self._ending()

    def _check_links(self, now: float) -> ShowResult | None:
        """Lose the robots silent for longer than the limit, or whose link failed unexplained."""
        for robot in self.robots.values():
            if robot.ready and robot.result.lost is None and now - robot.last_heard > self.silence:
                result = self._lose(robot, f"silent for {now - robot.last_heard:.2f} s")
                if result is not None:
                    return result
            failed = robot.send_failed
            if failed is not None and robot.result.lost is None and now - failed[0] > self.silence:
                # The reader did not report the end of the link within the silence limit (a
                # player that stopped reading but still talks): the send's reason is the cause.
                result = self._lose(robot, f"connection closed ({failed[1]})")
                if result is not None:
                    return result
        return None

    def _start(self) -> None:
        worst = max((r.result.rtt or 0.0) for r in self.robots.values())
        lead = START_LEAD + 2.0 * worst
        at = self.clock() + lead
        # From barrier K the show clock reads plan time: it starts at K's planned release.
        begin = 0.0 if self.start_barrier is None else self.barriers[self.start_barrier].planned
        self.start_at = at - begin
        participants = () if self.start_barrier is None else self.barriers[self.start_barrier].participants
        for name, robot in self.robots.items():
            extra: dict[str, Any] = {}
            if self.start_barrier is not None:
                # A robot not in barrier K starts at K's planned release on its own table's clock.
                extra = {"from_barrier": self.start_barrier} if name in participants else {"from_time": begin}
            self._send(robot, "start", at=at + (robot.result.offset or 0.0), **extra)
        self._publish("started", data={"from_barrier": self.start_barrier, "lead": lead})

    def _release_ready(self) -> None:
        now = self.clock()
        for bar in self.barriers:
            if bar.released is not None:
                continue
            arrivals = self._arrivals(bar, now)
            if arrivals is None:
                continue
            last_at = max(arrivals.values(), default=now)
            release_at = max(now, last_at) + RELEASE_LEAD
            bar.released = release_at - (self.start_at or 0.0)
            self._releases += 1
            latest = max(arrivals.values(), default=last_at)
            bar.last = tuple(sorted(n for n, t in arrivals.items() if t >= latest - 1e-6))
            bar.waited = {n: release_at - t for n, t in arrivals.items()}
            bar.latency = release_at - latest
            for name in bar.participants:
                robot = self.robots.get(name)
                if robot is None or robot.result.lost is not None:
                    continue
                self._send(robot, "release", barrier=bar.index, at=release_at + (robot.result.offset or 0.0))
                robot.waiting_at = None
            self._publish(
                "released", None, bar.index,
                {"waited": dict(bar.waited), "last": list(bar.last), "latency": bar.latency},
            )

    def _arrivals(self, bar: BarrierResult, now: float) -> dict[str, float] | None:
        """Every participant's arrival (conductor clock) when all have arrived by ``now``; else None."""
        start = self.start_at or 0.0
        arrivals: dict[str, float] = {}
        for name in bar.participants:
            robot = self.robots.get(name)
            if robot is not None:
                if bar.index not in robot.arrived:
                    return None
                arrivals[name] = robot.arrived[bar.index]
                continue
            human = self.humans[name]
            # A performer arrives at its planned time, later by the waits at its earlier barriers.
            earlier = [b for b in self.barriers[: bar.index] if name in b.participants]
            if any(b.released is None for b in earlier):
                return None
            at = start + human.arrivals.get(bar.index, bar.planned) + self._delay_of(name, bar.index)
            if at > now:
                return None
            arrivals[name] = at
        return arrivals

    def _delay_of(self, name: str, before: int) -> float:
        """How far a performer's plan has shifted by the releases of its barriers before ``before``."""
        shifts = [
            (b.released or 0.0) - b.planned
            for b in self.barriers[:before]
            if name in b.participants and b.released is not None
        ]
        return max(shifts, default=0.0)

    def _delay_before(self, index: int) -> float:
        """The show clock's shift when barrier ``index`` comes: the lateness of the release before."""
        before = [b for b in self.barriers[:index] if b.released is not None]
        return max(((b.released or 0.0) - b.planned for b in before), default=0.0)

    def _ending(self) -> ShowResult | None:
        now = self.clock()
        alive = [r for r in self.robots.values() if r.result.lost is None]
        if self._lost_any:
            # hold-at-barrier: the others play on until each holds at a barrier or has finished.
            if all(r.result.done or r.waiting_at is not None for r in alive):
                self._stop_all("stop", "a robot was lost")
                return self._result("lost", self._lost_reason())
            return None
        start = self.start_at or 0.0
        humans_done = all(
            now >= start + h.end + self._delay_of(h.name, len(self.barriers)) for h in self.humans.values()
        )
        if all(r.result.done for r in alive) and humans_done:
            return self._result("ended", "the show has ended")
        return None

    def _lose(self, robot: _Robot, why: str) -> ShowResult | None:
        if not self._mark_lost(robot, why):
            return None
        return self._after_loss([robot])

    def _mark_lost(
        self, robot: _Robot, why: str, barrier: int | None = None, data: dict[str, Any] | None = None
    ) -> bool:
        """Declare ``robot`` lost and stop it; False when it is not to be lost (already, done, stopping)."""
        if robot.result.lost is not None or self._stopping is not None:
            return False
        if robot.result.done:
            return False  # a robot that has finished may hang up
        robot.result.lost = why
        self._lost_any = True
        self._log(f"ccr: lost {robot.result.name} ({robot.result.address}): {why}")
        self._publish("lost", robot.result.name, barrier, {"reason": why, **(data or {})})
        if robot.link is not None:
            # If it is still there at all, it must not drive on: stop it (it also stops by itself
            # when it hears nothing for 0.3 s).
            self._send(robot, "stop", reason=f"lost: {why}")
        return True

    def _after_loss(self, robots: list[_Robot]) -> ShowResult | None:
        """The stage file's ``[safety] lost_robot`` once ``robots`` are lost."""
        first = robots[0]
        if self.start_at is None:
            self._stop_all("stop", "setup failed")
            return self._result("setup-failed", f"{first.result.name} ({first.result.address}): {first.result.lost}")
        if self.stage.lost_robot == "stop-all":
            names = ", ".join(r.result.name for r in robots)
            self._stop_all("stop", f"{names} {'was' if len(robots) == 1 else 'were'} lost")
            return self._result("lost", self._lost_reason())
        self._log("ccr: hold-at-barrier: the others play on to their next barrier and hold there")
        return None

    def _overdue(self, now: float) -> ShowResult | None:
        """Give up on the robots that are ``[safety] late_margin`` past the plan (lost, named).

        A robot's next barrier is late once the margin has passed since the latest planned arrival
        of its participants (shifted, as the show clock is, by the waits at the barriers before):
        the barrier would be released by then in any show that can still go on. A robot past its
        barriers is late once the margin has passed since its planned end without its ``done``.
        Only a robot that has not arrived is late: one that waits at a barrier waits for the others.
        """
        if self.start_at is None or self._stopping is not None:
            return None
        margin = self.stage.late_margin
        late: list[tuple[_Robot, str, int | None, dict[str, Any]]] = []
        for name, robot in self.robots.items():
            if robot.result.lost is not None or robot.result.done or not robot.ready:
                continue
            if robot.due is None or robot.due[0] != self._releases:
                # What is due changes only with a release: computed once per release, not per turn.
                robot.due = (self._releases, *self._due(name))
            _releases, index, expected = robot.due
            if index is not None and index in robot.arrived:
                continue  # it waits on its mark: it waits for the others
            overdue = now - (self.start_at + expected)
            if overdue <= margin:
                continue
            if index is None:
                why = f"late: not done {overdue:.1f} s after its planned end ({expected:.2f} s of show time)"
                late.append((robot, why, None, {"late": True}))
                continue
            bar = self.barriers[index]
            where = f" (line {bar.line})" if bar.line else ""
            why = (f"late: not at barrier {index}{where} {overdue:.1f} s after the latest planned "
                   f"arrival there ({expected:.2f} s of show time)")
            late.append((robot, why, index, {"late": True, "line": bar.line}))
        lost = []
        for robot, why, barrier, data in late:
            given_up = f"{why}; given up after [safety] late_margin = {margin:g} s"
            if self._mark_lost(robot, given_up, barrier, data):
                lost.append(robot)
        return self._after_loss(lost) if lost else None

    def _due(self, name: str) -> tuple[int | None, float]:
        """Robot ``name``'s next barrier (None: its end) and when it is due there (s of show time)."""
        bar = next((b for b in self.barriers if b.released is None and name in b.participants), None)
        if bar is None:
            return None, self._ends[name] + self._delay_of(name, len(self.barriers))
        expected = max(t + self._delay_of(p, bar.index) for p, t in self._planned_arrivals[bar.index].items())
        return bar.index, expected

    def _lost_reason(self) -> str:
        lost = [r for r in self.robots.values() if r.result.lost is not None]
        return "; ".join(f"lost {r.result.name} ({r.result.address}): {r.result.lost}" for r in lost)

    def _stop_all(self, command: str, reason: str) -> None:
        """Send ``command`` (stop or estop) to every robot still connected; wait briefly for their word."""
        if self._stopping is not None:
            return
        self._stopping = reason
        targets = [r for r in self.robots.values() if r.link is not None and r.result.lost is None]
        for robot in targets:
            self._send(robot, command, reason=reason)
        self._publish("estop" if command == "estop" else "stopped", data={"reason": reason})
        deadline = self.clock() + STOP_CONFIRM
        # A robot our stop could not reach (its link failed) will not confirm it: not waited for.
        while self.clock() < deadline and not all(
            r.stopped_confirmed or r.result.lost or r.send_failed for r in targets
        ):
            try:
                kind, name, payload = self._inbox.get(timeout=0.02)
            except queue.Empty:
                continue
            if kind == "message" and name is not None and payload.get("type") == "stopped":
                self.robots[name].stopped_confirmed = True

    def _heartbeat(self, now: float) -> None:
        for robot in self.robots.values():
            if (robot.ready and robot.result.lost is None and robot.send_failed is None
                    and now - robot.last_sent >= HEARTBEAT):
                self._send(robot, "ping")

    def _send(self, robot: _Robot, kind: str, **fields: Any) -> None:
        if robot.link is None:
            return
        try:
            robot.link.send(kind, **fields)
        except LinkError as exc:
            # Not lost here: a player that hung up usually said why first (a "stopped" with its
            # reason, a truncated frame), and those bytes wait in the receive buffer for the
            # worker, which reports them and then the close in order. Losing the robot for the
            # send's "broken pipe" would race them (the first reason to reach the queue won).
            if robot.send_failed is None:
                robot.send_failed = (self.clock(), str(exc))
            return
        robot.last_sent = self.clock()
        robot.result.messages_out += 1

    def _result(self, outcome: Outcome, reason: str) -> ShowResult:
        duration = self.show_time()
        return ShowResult(
            outcome=outcome,
            reason=reason,
            robots={n: r.result for n, r in self.robots.items()},
            barriers=self.barriers,
            duration=duration if self.start_at is not None else None,
            started=self.start_at is not None,
            worst_gap=self.worst_gap,
        )

    def _publish(
        self, kind: EventKind, robot: str | None = None, barrier: int | None = None, data: dict[str, Any] | None = None
    ) -> None:
        event = StageEvent(kind, self.show_time(), robot, barrier, data or {})
        with self._subscribers_lock:
            subscribers = list(self._subscribers)
        for callback in subscribers:
            try:
                callback(event)
            except Exception as exc:
                self._log(f"ccr: an event subscriber failed ({type(exc).__name__}: {exc}); unsubscribed it")
                self.unsubscribe(callback)


#: How long (s) a connection refused as "busy" is tried again: a player notices that the
#: previous conductor hung up within its heartbeat (0.3 s), e.g. between a rehearsal's runs.
BUSY_RETRY = 1.5


def _default_connect(host: str, port: int, key: bytes, timeout: float) -> Link:
    from ccr.targets.stage.link import connect

    deadline = time.monotonic() + BUSY_RETRY
    while True:
        try:
            return connect(host, port, key, timeout)
        except LinkError as exc:
            if "busy" not in str(exc) or time.monotonic() > deadline:
                raise
        time.sleep(0.05)


def lateness_summary(result: ShowResult) -> Iterable[str]:
    """The end-of-show lines: one per barrier (planned, released, late by, who everyone waited for)."""
    for bar in result.barriers:
        where = f" (line {bar.line})" if bar.line else ""
        if bar.skipped:
            yield f"barrier {bar.index}{where}: before the start (planned at {bar.planned:.2f} s)"
            continue
        if bar.released is None:
            yield f"barrier {bar.index}{where}: not released (planned at {bar.planned:.2f} s)"
            continue
        late = bar.lateness or 0.0
        waited = ", ".join(f"{n} {w:.2f} s" for n, w in sorted(bar.waited.items()))
        yield (
            f"barrier {bar.index}{where}: planned {bar.planned:.2f} s, released {bar.released:.2f} s, "
            f"{'late' if late >= 0 else 'early'} {abs(late):.2f} s; last {', '.join(bar.last)}; waited {waited}"
        )
