"""What an MCAP log shows: gathered from a Plan (and a recording's executed.json).

The numbers drawn are those of the plan's published form, ``plan.to_json()`` (what plan.json holds,
at its documented precision), so Foxglove shows exactly what plan.json says; a recording of a run
(``executed.json``: plan.json's sample format for what happened) arrives the same way.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ccr.diagnostics import Diagnostic
from ccr.schedule import Plan

FloatArray = npt.NDArray[np.float64]

#: The sample arrays every track must have (plan.json's ``samples`` without ``curvature``).
TRACK_FIELDS = ("t", "x", "y", "heading", "v", "omega", "wheel_left", "wheel_right")

#: Foxglove's log levels (foxglove.LogLevel).
LOG_DEBUG, LOG_INFO, LOG_WARNING, LOG_ERROR = 1, 2, 3, 4


class ShowInputError(ValueError):
    """A plan, recording or report file that cannot be shown; the message names the file."""


@dataclass(frozen=True)
class Track:
    """One robot's sampled motion: planned (commanded) or executed (measured)."""

    robot: str
    t: FloatArray
    x: FloatArray
    y: FloatArray
    heading: FloatArray
    v: FloatArray
    omega: FloatArray
    wheel_left: FloatArray
    wheel_right: FloatArray


@dataclass(frozen=True)
class RobotLook:
    """How a robot is drawn: its name, the topic-safe form of it, colour and footprint (m)."""

    name: str
    slug: str
    color: tuple[int, int, int]
    length: float
    width: float
    offset: float


@dataclass(frozen=True)
class ForbiddenBox:
    """A forbidden area of the stage (m)."""

    name: str
    color: tuple[int, int, int]
    xmin: float
    ymin: float
    xmax: float
    ymax: float


@dataclass(frozen=True)
class LogEntry:
    """A line for Foxglove's log panel at show time ``t`` (s), with its script location."""

    t: float
    level: int
    name: str
    message: str
    file: str
    line: int


@dataclass(frozen=True)
class Show:
    """Everything the MCAP log draws: the stage, the robots, their tracks and the log lines."""

    source: str
    duration: float
    width: float
    depth: float
    grid: bool
    forbidden: tuple[ForbiddenBox, ...]
    reference_points: tuple[tuple[tuple[int, int, int], float, float], ...]
    robots: tuple[RobotLook, ...]
    planned: tuple[Track, ...]
    executed: tuple[Track, ...] = ()
    logs: tuple[LogEntry, ...] = ()


def show_of(
    plan: Plan,
    diagnostics: Iterable[Diagnostic] | None = None,
    executed: Mapping[str, Any] | None = None,
) -> Show:
    """The show of ``plan``: its diagnostics (``plan.diagnostics`` unless given) and optionally a
    recorded run (an ``executed.json`` document, whose robots must be the plan's)."""
    chosen = plan.diagnostics if diagnostics is None else tuple(diagnostics)
    return show_from_document(plan.to_json(), chosen, executed)


def show_from_document(
    doc: Mapping[str, Any],
    diagnostics: Iterable[Diagnostic] = (),
    executed: Mapping[str, Any] | None = None,
    origin: str = "plan.json",
) -> Show:
    """The show of a plan document (plan.json's content), ``diagnostics`` and optionally a run.

    Raises :class:`ShowInputError` naming ``origin`` when the document is not a CCR plan.
    """
    if doc.get("format") != "ccr-plan" or doc.get("version") != 1:
        raise ShowInputError(f"{origin}: not a CCR plan (expected format ccr-plan, version 1)")
    try:
        scene = doc["scene"]
        robots = tuple(_look(r, i) for i, r in enumerate(doc["robots"]))
        planned = tuple(_track(r["name"], r["samples"], origin) for r in doc["robots"])
        forbidden = tuple(
            ForbiddenBox(
                a["name"],
                _rgb(a["color"]),
                min(a["x1"], a["x2"]),
                min(a["y1"], a["y2"]),
                max(a["x1"], a["x2"]),
                max(a["y1"], a["y2"]),
            )
            for a in scene["forbidden_areas"]
        )
        points = tuple((_rgb(p["color"]), float(p["x"]), float(p["y"])) for p in scene["reference_points"])
        logs = _plan_logs(doc) + tuple(_diagnostic_log(d) for d in diagnostics)
        show = Show(
            source=str(doc["source"]),
            duration=float(doc["duration"]),
            width=float(scene["width"]),
            depth=float(scene["depth"]),
            grid=bool(scene["grid"]),
            forbidden=forbidden,
            reference_points=points,
            robots=_unique_slugs(robots),
            planned=planned,
            logs=tuple(sorted(logs, key=lambda e: (e.t, -e.level))),
        )
    except (KeyError, TypeError, IndexError) as exc:
        raise ShowInputError(f"{origin}: malformed plan ({type(exc).__name__}: {exc})") from None
    if executed is not None:
        show = with_executed(show, executed)
    return show


def with_executed(show: Show, doc: Mapping[str, Any], origin: str = "executed.json") -> Show:
    """``show`` with a recording's tracks added (``executed.json``: ``robots[].name, .samples``)."""
    names = {r.name for r in show.robots}
    try:
        entries = doc["robots"]
        tracks = tuple(_track(str(r["name"]), r["samples"], origin) for r in entries)
    except (KeyError, TypeError) as exc:
        raise ShowInputError(
            f"{origin}: expected {{\"robots\": [{{\"name\", \"samples\": {{{', '.join(TRACK_FIELDS)}}}}}]}} "
            f"({type(exc).__name__}: {exc})"
        ) from None
    for track in tracks:
        if track.robot not in names:
            raise ShowInputError(
                f"{origin}: robot {track.robot!r} is not in the plan (its robots: {', '.join(sorted(names))})"
            )
    if len({t.robot for t in tracks}) != len(tracks):
        raise ShowInputError(f"{origin}: a robot appears twice")
    return Show(**{**show.__dict__, "executed": tracks})


def read_json(path: str | Path, what: str) -> dict[str, Any]:
    """A JSON document from ``path``, or a :class:`ShowInputError` saying what is wrong with it."""
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ShowInputError(f"no {what} at {path}: check the file name") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ShowInputError(f"cannot read {path}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise ShowInputError(f"{path}:{exc.lineno}: not JSON ({exc.msg})") from None
    if not isinstance(doc, dict):
        raise ShowInputError(f"{path}: expected a JSON object for the {what}")
    return doc


def _rgb(value: Sequence[int]) -> tuple[int, int, int]:
    r, g, b = (int(c) for c in value)
    return (r, g, b)


def _look(robot: Mapping[str, Any], index: int) -> RobotLook:
    fp = robot["type"]["footprint"]
    name = str(robot["name"])
    # Foxglove's message paths (``/plan/NAME/state.v``) take letters, digits and _ unquoted.
    slug = re.sub(r"[^A-Za-z0-9_]+", "_", name).strip("_") or f"robot{index}"
    return RobotLook(name, slug, _rgb(robot["color"]), float(fp["length"]), float(fp["width"]), float(fp["offset"]))


def _unique_slugs(robots: tuple[RobotLook, ...]) -> tuple[RobotLook, ...]:
    """Topic names must differ even when two names differ only in punctuation."""
    seen: set[str] = set()
    out: list[RobotLook] = []
    for r in robots:
        slug, n = r.slug, 2
        while slug in seen:
            slug, n = f"{r.slug}_{n}", n + 1
        seen.add(slug)
        out.append(RobotLook(r.name, slug, r.color, r.length, r.width, r.offset))
    return tuple(out)


def _track(robot: str, samples: Mapping[str, Any], origin: str) -> Track:
    missing = [f for f in TRACK_FIELDS if f not in samples]
    if missing:
        raise ShowInputError(f"{origin}: robot {robot!r} has no samples {', '.join(missing)}")
    arrays = {f: np.asarray(samples[f], dtype=np.float64) for f in TRACK_FIELDS}
    n = arrays["t"].shape
    for f, a in arrays.items():
        if a.ndim != 1 or a.shape != n:
            raise ShowInputError(f"{origin}: robot {robot!r}: samples.{f} must be a list as long as samples.t")
        if not np.all(np.isfinite(a)):
            raise ShowInputError(f"{origin}: robot {robot!r}: samples.{f} holds a value that is not a number")
    if n[0] == 0:
        raise ShowInputError(f"{origin}: robot {robot!r} has no samples")
    if np.any(np.diff(arrays["t"]) <= 0) or arrays["t"][0] < 0:
        raise ShowInputError(f"{origin}: robot {robot!r}: samples.t must start at or after 0 and increase")
    return Track(robot, **arrays)


def _plan_logs(doc: Mapping[str, Any]) -> tuple[LogEntry, ...]:
    """A debug line when each segment starts, an info line when each barrier releases."""
    logs: list[LogEntry] = []
    for r in doc["robots"]:
        for seg in r["segments"]:
            src = seg.get("src") or {}
            logs.append(
                LogEntry(
                    float(seg["t_start"]),
                    LOG_DEBUG,
                    f"ccr.segment.{_slug_plain(r['name'])}",
                    f"{r['name']}: {seg['kind']} {seg['t_start']:.2f}–{seg['t_end']:.2f} s",
                    str(src.get("file", "")),
                    int(src.get("line", 0)),
                )
            )
    for b in doc["barriers"]:
        src = b.get("src") or {}
        waits = [
            f"{name} waits {b['t'] - t:.2f} s" for name, t in b["arrivals"].items() if b["t"] - t >= 0.005
        ]
        logs.append(
            LogEntry(
                float(b["t"]),
                LOG_INFO,
                "ccr.synchronize",
                f"synchronize({', '.join(b['robots'])}) released at {b['t']:.2f} s"
                + (f"; {'; '.join(waits)}" if waits else ""),
                str(src.get("file", "")),
                int(src.get("line", 0)),
            )
        )
    return tuple(logs)


def _slug_plain(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_]+", "_", name)


def _diagnostic_log(d: Diagnostic) -> LogEntry:
    loc = d.src[0] if d.src else None
    # A finding without a time (or before the show) is logged at the start: log times are unsigned.
    t = max(0.0, d.t_start) if d.t_start is not None and math.isfinite(d.t_start) else 0.0
    return LogEntry(
        t,
        LOG_ERROR if d.severity == "error" else LOG_WARNING,
        f"ccr.{d.code}",
        d.message,
        loc.file if loc else "",
        loc.line if loc else 0,
    )
