"""Planned against actual: a conductor subscriber that records the run to MCAP (``[live] record``).

The file is ``ccr export mcap``'s (``ccr/targets/mcap``: the same writer, topics, Foxglove schemas
and layout), with the run added the way that exporter adds a recording: the plan under
``/plan/...`` and ``/tf``, the actual poses the players reported under ``/executed/NAME/pose``,
``/executed/NAME/state`` and ``/executed/tf`` (the robots drawn a second time, as measured), and
every stage event as a line of the ``/log`` topic (``ccr.stage.KIND``: arrivals, releases with
who waited, lost robots, stops, the end) beside the plan's own barrier and segment lines.

A rehearsal's drive to barrier K (``ccr run --from-barrier K``, or show control's from-barrier)
comes before the show and plays another plan, so it has no pose topics of its own here; its
events are ``/log`` lines named ``ccr.stage.rehearsal.KIND`` ("rehearsal drive to barrier K: ..."
with the drive's own time), logged just before the show's start at the pace they came, so that
Foxglove shows the drive, then the show from K (:meth:`Recorder.rehearsal`).

The subscriber only appends to lists (under a lock); :meth:`Recorder.write` builds and writes the
file at the end, atomically (``ccr.fileio``): an interrupted run leaves the previous file or none,
never half of one. Log times are show time from the common start, as ``ccr export mcap`` writes
them by default (the file's clock starts at the Unix epoch); events before the start are logged at 0.

The ``state`` of an actual track is derived from the poses (the players report poses at 10 Hz,
not speeds): ``v`` the signed speed along the heading, ``omega`` the turn rate (deg/s,
clockwise), the wheel speeds those imply for the robot type's wheels and track.
"""

from __future__ import annotations

import math
import os
import threading
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ccr.fileio import write_atomic
from ccr.targets.mcap.layout import layout_text
from ccr.targets.mcap.show import LOG_ERROR, LOG_INFO, LOG_WARNING, LogEntry, Show, Track, show_from_document
from ccr.targets.mcap.writer import write_mcap
from ccr.targets.stage.events import StageEvent
from ccr.targets.stage.live import describe_event

__all__ = ["Recorder", "layout_path"]

_LEVELS = {"lost": LOG_ERROR, "estop": LOG_ERROR, "refused": LOG_WARNING, "stopped": LOG_WARNING}


def layout_path(path: Path) -> Path:
    """The Foxglove layout written beside the recording: ``run.mcap`` -> ``run.layout.json``."""
    return path.with_name(path.stem + ".layout.json")


class Recorder:
    """Records the run of ``plan`` (the plan.json document) and writes it to ``path`` at the end.

    Subscribe it to the conductor; call :meth:`write` (or :meth:`close`) once the show is over.
    """

    def __init__(self, plan: Mapping[str, Any], path: str | os.PathLike[str], layout: bool = True) -> None:
        self.plan = plan
        self.path = Path(path)
        self.layout = layout
        self._show = show_from_document(plan, origin=str(plan.get("source", "plan.json")))
        self._types = {r["name"]: r["type"] for r in plan["robots"]}
        self._lock = threading.Lock()
        self._poses: dict[str, list[tuple[float, float, float, float]]] = {}
        self._events: list[StageEvent] = []
        self.written: int | None = None
        #: Show time of the start instant: reports before it are of robots waiting for the start.
        self._begin = 0.0
        #: Show time of the ``started`` event (the show set going), when it came.
        self._started: float | None = None
        #: The rehearsal drives' events, in order: (barrier driven to, event).
        self._drive: list[tuple[int, StageEvent]] = []

    def __call__(self, event: StageEvent) -> None:
        """Take one event (the subscriber call)."""
        with self._lock:
            if event.kind == "progress":
                self._progress(event)
            else:
                if event.kind == "started":
                    # The show (re)starts: what came before belongs to another run of it.
                    self._poses.clear()
                    lead = event.data.get("lead")
                    if isinstance(lead, (int, float)) and event.t is not None:
                        self._begin = event.t + lead  # from barrier K: K's planned release
                    self._started = event.t
                    self._events = [e for e in self._events if e.kind in ("connected", "synchronised", "loaded")]
                self._events.append(event)

    def rehearsal(self, barrier: int) -> Callable[[StageEvent], None]:
        """A subscriber for the conductor of the drive to ``barrier`` that comes before the show:
        its events (not its poses: they follow another plan) become ``ccr.stage.rehearsal.*`` lines."""

        def take(event: StageEvent) -> None:
            if event.kind != "progress":
                with self._lock:
                    self._drive.append((barrier, event))

        return take

    def _drive_logs(self) -> list[LogEntry]:
        """The drives' lines, ending when the show was set going (at 0 when the drive was longer)."""
        times = [e.t for _k, e in self._drive if e.t is not None and math.isfinite(e.t)]
        first, last = min(times, default=0.0), max(times, default=0.0)
        end = self._begin if self._started is None else self._started
        out = []
        for barrier, event in self._drive:
            drive_t = event.t if event.t is not None and math.isfinite(event.t) else None
            # Before the drive's start (its setup): at its first instant.
            t = max(0.0, end - (last - (first if drive_t is None else drive_t)))
            when = f" (drive time {drive_t:.2f} s)" if drive_t is not None else ""
            text = f"rehearsal drive to barrier {barrier}: {describe_event(event)}{when}"
            out.append(LogEntry(t, _level(event), f"ccr.stage.rehearsal.{event.kind}", text, "", 0))
        return out

    def _progress(self, event: StageEvent) -> None:
        d = event.data
        values = [event.t, d.get("x"), d.get("y"), d.get("heading")]
        if event.robot is None or event.robot not in self._types or not all(
            isinstance(v, (int, float)) and math.isfinite(v) for v in values
        ):
            return
        t, x, y, heading = (float(v) for v in values)  # type: ignore[arg-type]  # checked just above
        if t < max(0.0, self._begin - 1e-6):
            return
        track = self._poses.setdefault(event.robot, [])
        if track and t <= track[-1][0]:
            return  # a repeat or a late report: show time only moves on
        track.append((t, x, y, heading))

    def show(self) -> Show:
        """The plan with the run recorded so far (actual tracks and event log lines)."""
        with self._lock:
            poses = {name: list(track) for name, track in self._poses.items() if track}
            events = list(self._events)
            drive = self._drive_logs()
        tracks = tuple(self._track(name, poses[name]) for name in self._types if name in poses)
        logs = (*drive, *(_log_entry(e) for e in events))
        show = self._show
        return Show(
            **{
                **show.__dict__,
                "executed": tracks,
                "logs": tuple(sorted((*show.logs, *logs), key=lambda e: (e.t, -e.level))),
                "duration": max([show.duration, *(float(tr.t[-1]) for tr in tracks)]),
            }
        )

    def _track(self, name: str, samples: list[tuple[float, float, float, float]]) -> Track:
        a = np.asarray(samples, dtype=np.float64)
        t, x, y, heading = a[:, 0], a[:, 1], a[:, 2], a[:, 3]
        v = np.zeros_like(t)
        omega = np.zeros_like(t)
        if len(t) > 1:
            dt = np.diff(t)
            rad = np.radians(heading)
            # Compass heading: the robot faces (sin h, cos h). Speed along it, signed (backing < 0).
            along = (np.diff(x) * np.sin(rad[:-1]) + np.diff(y) * np.cos(rad[:-1])) / dt
            turn = ((np.diff(heading) + 180.0) % 360.0 - 180.0) / dt
            v[1:], omega[1:] = along, turn
        rtype = self._types[name]
        per_m = 360.0 / (math.pi * float(rtype["wheel_diameter"]))
        half = float(rtype["track_width"]) / 2.0
        spin = np.radians(omega) * half
        return Track(name, t, x, y, heading % 360.0, v, omega, (v + spin) * per_m, (v - spin) * per_m)

    def write(self) -> int:
        """Write the recording (and its Foxglove layout) atomically; returns the file's size."""
        show = self.show()
        size = write_mcap(show, self.path)
        if self.layout:
            write_atomic(layout_path(self.path), layout_text(show))
        self.written = size
        return size

    close = write


def _log_entry(event: StageEvent) -> LogEntry:
    t = event.t if event.t is not None and math.isfinite(event.t) and event.t > 0 else 0.0
    return LogEntry(t, _level(event), f"ccr.stage.{event.kind}", describe_event(event), "", 0)


def _level(event: StageEvent) -> int:
    if event.kind == "ended" and not event.data.get("ok"):
        return LOG_ERROR
    return _LEVELS.get(event.kind, LOG_INFO)
