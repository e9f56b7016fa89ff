"""Closed-loop execution of a plan: the EV3 player's own controller driving simulated robots.

Every deployable robot gets its table (exactly what ``ccr ev3 export`` writes), a
:class:`~ccr.targets.ev3.player.Controller` built from it, and a seeded :class:`Plant`.  The loop
does what the player's ``play`` loop does each period (fixes, read, step, command), with periods
that jitter as the plant says, and releases barriers as a conductor would: when every participant
has settled there, never before the planned release.  Human performers follow their plan exactly
and wait at barriers like everyone else.  The result is an ``executed.json`` document
(docs/simulator.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ccr.targets.ev3 import player
from ccr.targets.ev3.table import robot_table
from ccr.targets.sim.plant import STAGE, Plant, PlantParams

EXECUTED_FORMAT = "ccr-executed"
EXECUTED_VERSION = 1
SENSORS = ("encoders", "gyro", "fixes")
#: A run that takes this many times the planned show (plus a minute) is cut off as lost.
GIVE_UP_FACTOR = 3.0


@dataclass
class _Trace:
    """What one robot did, on the plan's uniform grid."""

    t: list[float] = field(default_factory=list)
    x: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)
    heading: list[float] = field(default_factory=list)
    v: list[float] = field(default_factory=list)
    omega: list[float] = field(default_factory=list)
    wheel_left: list[float] = field(default_factory=list)
    wheel_right: list[float] = field(default_factory=list)
    tau: list[float] = field(default_factory=list)


class _Barriers:
    """The conductor's rule: release when all participants wait there, not before the planned time."""

    def __init__(self, plan: dict[str, Any]) -> None:
        self.participants = [tuple(b["robots"]) for b in plan["barriers"]]
        self.released: dict[int, float] = {}
        self.actors: dict[str, _Actor] = {}

    def release(self, barrier: int, show_time: float, release_at: float) -> bool:
        if barrier in self.released:
            return True
        if show_time < release_at - 1e-9:
            return False
        if all(self.actors[name].waiting_at() == barrier for name in self.participants[barrier]):
            self.released[barrier] = show_time
            return True
        return False


class _Actor:
    """One performer in the loop."""

    name: str
    table: player.Table
    trace: _Trace
    next_t: float
    finished: bool
    ends: dict[int, tuple[float, tuple[float, float, float]]]
    starts: dict[int, float]

    def waiting_at(self) -> int | None:
        raise NotImplementedError

    def tick(self, now: float, grid: list[float]) -> None:
        raise NotImplementedError

    def hold_until(self, end: float, grid: list[float]) -> None:
        raise NotImplementedError


def _record_to(actor: _Actor, plant: Plant, until: float, grid: list[float], tau: float, with_fixes: bool) -> None:
    """Advance ``plant`` to ``until``, recording the true state at each grid time passed."""
    trace = actor.trace
    k = len(trace.t)
    while k < len(grid) and grid[k] <= until + 1e-12:
        plant.advance(grid[k], with_fixes)
        x, y, heading = plant.pose()
        trace.t.append(grid[k])
        trace.x.append(x)
        trace.y.append(y)
        trace.heading.append(heading)
        trace.v.append(plant.v)
        trace.omega.append(plant.omega)
        trace.wheel_left.append(plant.speed[0])
        trace.wheel_right.append(plant.speed[1])
        trace.tau.append(tau)
        k += 1
    plant.advance(until, with_fixes)


class _Robot(_Actor):
    """A robot: the player's controller on a plant."""

    def __init__(
        self,
        table: player.Table,
        plant: Plant,
        release: Callable[[int, float, float], bool],
        sensors: str,
    ) -> None:
        self.name = table.robot
        self.table = table
        self.plant = plant
        self.controller = player.Controller(table, release=release)
        self.controller.filter.with_covariance = sensors == "fixes"
        self.gyro = sensors in ("gyro", "fixes")
        self.fixes = sensors == "fixes"
        self.trace = _Trace()
        self.next_t = 0.0
        self.finished = False
        self.ends = {}
        self.starts = {}
        self.segment = -1
        self.events_seen = 0
        if self.gyro:
            # As the player does: stand still before the show while the gyro's drift is learnt.
            warmup = self.controller.gains["gyro_warmup"]
            plant.t = -warmup
            t = -warmup
            while t < -1e-9:
                plant.advance(t)
                left, right = plant.encoders()
                plant.command(*_pair(self.controller.prepare(t, left, right, plant.gyro())))
                t += table.dt
            plant.advance(0.0)

    def waiting_at(self) -> int | None:
        found = self.controller.waiting_at()
        return None if found is None else int(found)  # type: ignore[call-overload]

    def tick(self, now: float, grid: list[float]) -> None:
        c = self.controller
        _record_to(self, self.plant, now, grid, c.tau, self.fixes)
        if self.fixes:
            for taken, fx, fy, fh in self.plant.fixes(now):
                c.filter.fix(taken, fx, fy, fh)
        left, right = self.plant.encoders()
        cmd = c.step(now, left, right, self.plant.gyro() if self.gyro else None)
        self.plant.command(cmd.left, cmd.right)
        self._segment_bookkeeping(now)
        self.finished = c.finished
        self.next_t = now + self.plant.next_period(self.table.dt)

    def _segment_bookkeeping(self, now: float) -> None:
        c = self.controller
        segment = int(c.record["segment"])
        pose = self.plant.pose()
        # The reference left a segment: it ended (unless a settle there ends it later) and the
        # next began.
        for index in range(self.segment, segment):
            if index >= 0:
                self.ends.setdefault(index, (now, pose))
            self.starts.setdefault(index + 1, now)
        self.segment = max(self.segment, segment)
        segments = self.table.segments
        for event in c.events[self.events_seen :]:
            if event[0] != "settled":
                continue
            if event[2] is None:
                if event[1] == player.END and segments:
                    self.ends.setdefault(segments[-1][0], (now, pose))
                continue
            index = int(event[2])
            # A stop ends when the robot has settled on its mark; the next segment starts then
            # if it follows at once (after a gap, when the reference reaches it).
            self.ends[index] = (now, pose)
            if index + 1 < len(segments) and segments[index + 1][1] <= segments[index][2] + 1e-9:
                self.starts[index + 1] = now
        self.events_seen = len(c.events)

    def hold_until(self, end: float, grid: list[float]) -> None:
        self.plant.command(0.0, 0.0)
        _record_to(self, self.plant, end, grid, self.controller.tau, self.fixes)


class _Human(_Actor):
    """A performer who follows the plan exactly, waiting at barriers until they are released."""

    def __init__(self, table: player.Table, release: Callable[[int, float, float], bool]) -> None:
        self.name = table.robot
        self.table = table
        self.release = release
        self.trace = _Trace()
        self.next_t = 0.0
        self.finished = False
        self.ends = {}
        self.starts = {}
        self.tau = 0.0
        self.hold = 0
        self.last = 0.0
        self.waiting = False

    def waiting_at(self) -> int | None:
        hold = self.table.holds[self.hold]
        return hold.barrier if self.waiting and hold.kind == player.BARRIER else None

    def tick(self, now: float, grid: list[float]) -> None:
        dt = now - self.last
        self.last = now
        self._record(now, grid)
        hold = self.table.holds[self.hold]
        while hold.kind == player.STOP:
            self.hold += 1
            hold = self.table.holds[self.hold]
        if self.waiting:
            if hold.kind == player.END:
                self.finished = True
            elif self.release(hold.barrier, now, hold.release):
                self.tau = max(self.tau, hold.release)
                self.hold += 1
                self.waiting = False
        else:
            self.tau += dt
            if self.tau >= hold.t:
                self.tau = hold.t
                self.waiting = True
        self.next_t = now + self.table.dt

    def _record(self, now: float, grid: list[float]) -> None:
        trace = self.trace
        k = len(trace.t)
        while k < len(grid) and grid[k] <= now + 1e-12:
            x, y, theta, v, w = self.table.reference(self.tau)
            trace.t.append(grid[k])
            trace.x.append(x)
            trace.y.append(y)
            trace.heading.append(player.math_to_compass(theta))
            trace.v.append(v)
            trace.omega.append(-math.degrees(w))
            trace.wheel_left.append(0.0)
            trace.wheel_right.append(0.0)
            trace.tau.append(self.tau)
            k += 1

    def hold_until(self, end: float, grid: list[float]) -> None:
        self._record(end, grid)


class _OpenLoop(_Actor):
    """The table's wheel speeds sent at their planned times, without feedback (a reference run)."""

    def __init__(self, table: player.Table, doc: dict[str, Any], plant: Plant) -> None:
        self.name = table.robot
        self.table = table
        self.plant = plant
        self.wheel_left = doc["samples"]["wheel_left"]
        self.wheel_right = doc["samples"]["wheel_right"]
        self.trace = _Trace()
        self.next_t = 0.0
        self.finished = False
        self.ends = {}
        self.starts = {}

    def waiting_at(self) -> int | None:
        return None

    def tick(self, now: float, grid: list[float]) -> None:
        _record_to(self, self.plant, now, grid, now, False)
        i = min(round(now / self.table.dt), len(self.wheel_left) - 1)
        self.plant.command(self.wheel_left[i], self.wheel_right[i])
        for index, _start, end in self.table.segments:
            if index not in self.ends and now >= end:
                self.ends[index] = (now, self.plant.pose())
                self.starts[index] = _start
        self.finished = now >= self.table.duration
        self.next_t = now + self.plant.next_period(self.table.dt)

    def hold_until(self, end: float, grid: list[float]) -> None:
        self.plant.command(0.0, 0.0)
        _record_to(self, self.plant, end, grid, end, False)


def _pair(cmd: player.Command) -> tuple[float, float]:
    return cmd.left, cmd.right


def simulate(
    plan: dict[str, Any],
    plant: PlantParams = STAGE,
    seed: int = 0,
    sensors: str = "encoders",
    settings: dict[str, dict[str, Any]] | None = None,
    open_loop: bool = False,
    noise_seed: int | None = None,
) -> dict[str, Any]:
    """Execute ``plan`` (a plan.json document); the ``executed.json`` document.

    ``sensors`` is ``encoders``, ``gyro`` (encoders + gyro) or ``fixes`` (encoders + gyro +
    external fixes); ``settings`` are the per-robot settings of ``ccr ev3 export --robots``
    (calibration, gains); ``open_loop`` plays the wheel tables without feedback instead;
    ``noise_seed`` repeats the run of the same robots (the same build errors) with new noise.
    """
    if sensors not in SENSORS:
        raise ValueError(f"unknown sensors {sensors!r}; use one of {', '.join(SENSORS)}")
    dt = float(plan["dt"])
    barriers = _Barriers(plan)
    actors: list[_Actor] = []
    docs: dict[str, dict[str, Any]] = {}
    for robot in plan["robots"]:
        doc = robot_table(plan, robot, settings)
        docs[robot["name"]] = doc
        table = player.Table(doc, f"table of {robot['name']}")
        pose = (robot["initial_pose"]["x"], robot["initial_pose"]["y"], robot["initial_pose"]["heading"])
        if robot["type"].get("simulated_only", False):
            actors.append(_Human(table, barriers.release))
            continue
        rtype = robot["type"]
        body = Plant(plant, rtype["wheel_diameter"], rtype["track_width"], pose, f"{seed}:{robot['name']}", noise_seed)
        if open_loop:
            actors.append(_OpenLoop(table, doc, body))
        else:
            actors.append(_Robot(table, body, barriers.release, sensors))
    barriers.actors = {a.name: a for a in actors}
    give_up = GIVE_UP_FACTOR * float(plan["duration"]) + 60.0
    grid = [k * dt for k in range(int(give_up / dt) + 2)]
    now = 0.0
    while actors and not all(a.finished for a in actors):
        actor = min((a for a in actors if not a.finished), key=lambda a: a.next_t)
        now = actor.next_t
        if now > give_up:
            break
        actor.tick(now, grid)
    end = max(now, float(plan["duration"]))
    end = math.ceil(end / dt - 1e-9) * dt
    for actor in actors:
        actor.hold_until(end, grid)
    return _executed(plan, docs, actors, barriers, end, plant, seed, sensors, open_loop)


def _executed(
    plan: dict[str, Any],
    docs: dict[str, dict[str, Any]],
    actors: list[_Actor],
    barriers: _Barriers,
    end: float,
    plant: PlantParams,
    seed: int,
    sensors: str,
    open_loop: bool,
) -> dict[str, Any]:
    robots = []
    by_name = {a.name: a for a in actors}
    for robot in plan["robots"]:
        actor = by_name[robot["name"]]
        trace = actor.trace
        segments = []
        for seg in docs[robot["name"]]["segments"]:
            index = seg["index"]
            entry = {k: seg[k] for k in ("kind", "src", "t_start", "t_end", "start_pose", "end_pose", "direction")}
            entry["stops"] = seg["stops"]
            done = actor.ends.get(index)
            if done is None:
                entry.update(executed_t_end=None, executed_end_pose=None, end_error=None, lateness=None)
            else:
                t_done, (x, y, h) = done
                want = seg["end_pose"]
                start = actor.starts.get(index, seg["t_start"])
                planned = seg["t_end"] - seg["t_start"]
                entry.update(
                    executed_t_start=_r(start),
                    executed_t_end=_r(t_done),
                    executed_end_pose={"x": _r(x), "y": _r(y), "heading": _r(h % 360.0, 4)},
                    end_error={
                        "position": _r(math.hypot(x - want["x"], y - want["y"])),
                        "heading": _r(abs((h - want["heading"] + 180.0) % 360.0 - 180.0), 4),
                    },
                    lateness=_r(t_done - seg["t_end"]),
                    time_ratio=_r((t_done - start) / planned, 4) if planned > 1e-9 else None,
                )
            segments.append(entry)
        path_error = _path_errors(robot["samples"], trace)
        omega = np.asarray(trace.omega)
        v = np.asarray(trace.v)
        with np.errstate(divide="ignore", invalid="ignore"):
            curvature = np.where(np.abs(v) > 1e-6, np.radians(omega) / np.where(v == 0, 1, v), 0.0)
        robots.append(
            {
                "name": robot["name"],
                "color": robot["color"],
                "initial_pose": robot["initial_pose"],
                "type": robot["type"],
                "simulated": "plan" if isinstance(actor, _Human) else ("open-loop" if open_loop else "player"),
                "truth": actor.plant.truth() if isinstance(actor, (_Robot, _OpenLoop)) else None,
                "segments": segments,
                "worst_path_error": _r(float(np.max(path_error)) if path_error.size else 0.0),
                "finished": actor.finished,
                "samples": {
                    "t": _arr(trace.t),
                    "x": _arr(trace.x),
                    "y": _arr(trace.y),
                    "heading": _arr(np.mod(trace.heading, 360.0), 4),
                    "v": _arr(trace.v),
                    "omega": _arr(trace.omega, 4),
                    "curvature": _arr(curvature),
                    "wheel_left": _arr(trace.wheel_left, 3),
                    "wheel_right": _arr(trace.wheel_right, 3),
                    "reference_time": _arr(trace.tau),
                    "path_error": _arr(path_error),
                },
            }
        )
    return {
        "format": EXECUTED_FORMAT,
        "version": EXECUTED_VERSION,
        "source": plan["source"],
        "dt": plan["dt"],
        "duration": _r(end),
        "planned_duration": plan["duration"],
        "show_time": _r(max((max((e[0] for e in a.ends.values()), default=0.0) for a in actors), default=0.0)),
        "seed": seed,
        "sensors": "open-loop" if open_loop else sensors,
        "plant": plant.to_json(),
        "scene": plan["scene"],
        "robots": robots,
        "barriers": [
            {
                "robots": bar["robots"],
                "src": bar["src"],
                "t": bar["t"],
                "executed_t": _r(barriers.released[i]) if i in barriers.released else None,
                "lateness": _r(barriers.released[i] - bar["t"]) if i in barriers.released else None,
            }
            for i, bar in enumerate(plan["barriers"])
        ],
    }


def _path_errors(planned: dict[str, list[float]], trace: _Trace, window: float = 2.0) -> np.ndarray:
    """Distance of each executed position from the planned path near its reference time (m)."""
    px = np.asarray(planned["x"])
    py = np.asarray(planned["y"])
    pt = np.asarray(planned["t"])
    out = np.zeros(len(trace.t))
    for k, (x, y, tau) in enumerate(zip(trace.x, trace.y, trace.tau, strict=True)):
        lo = int(np.searchsorted(pt, tau - window))
        hi = int(np.searchsorted(pt, tau + window)) + 1
        ax, ay = px[lo:hi], py[lo:hi]
        if ax.size < 2:
            out[k] = math.hypot(x - px[min(lo, px.size - 1)], y - py[min(lo, py.size - 1)])
            continue
        bx, by = ax[1:] - ax[:-1], ay[1:] - ay[:-1]
        length2 = bx * bx + by * by
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.clip(np.where(length2 > 0, ((x - ax[:-1]) * bx + (y - ay[:-1]) * by) / length2, 0.0), 0.0, 1.0)
        out[k] = float(np.min(np.hypot(ax[:-1] + u * bx - x, ay[:-1] + u * by - y)))
    return out


def _r(value: float, digits: int = 6) -> float:
    out = round(float(value), digits)
    return 0.0 if out == 0.0 else out


def _arr(values: Any, digits: int = 6) -> list[float]:
    return [0.0 if v == 0.0 else v for v in np.round(np.asarray(values, dtype=np.float64), digits).tolist()]
