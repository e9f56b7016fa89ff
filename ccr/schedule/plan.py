"""The plan: absolute times, barrier releases and sampled trajectories; ``plan.json``'s model.

``Plan.to_json`` produces the contract documented in ``docs/plan-format.md`` and checked by
``ccr/schemas/plan.schema.json``.  Every target and every outside tool reads that file.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ccr.diagnostics import Diagnostic, SrcLoc
from ccr.fileio import write_atomic_chunks
from ccr.ir import (
    ArcSpec,
    Barrier,
    FloatArray,
    Motion,
    PathTable,
    Pose,
    PoseSpec,
    RobotDecl,
    Scene,
    Segment,
    SegmentSpec,
    StraightSpec,
    named,
)
from ccr.ir.motion import ProfileTables
from ccr.schedule.json_text import float_list_json

PLAN_FORMAT = "ccr-plan"
PLAN_VERSION = 1


@dataclass(frozen=True, slots=True)
class Samples:
    """Uniform samples of one robot over the whole show (see ``docs/plan-format.md``).

    ``v`` is signed (negative when backing); ``omega`` is deg/s, clockwise positive; wheel speeds
    are deg/s of wheel rotation, positive driving forward.
    """

    t: FloatArray
    x: FloatArray
    y: FloatArray
    heading: FloatArray
    v: FloatArray
    omega: FloatArray
    curvature: FloatArray
    wheel_left: FloatArray
    wheel_right: FloatArray


@dataclass(frozen=True, slots=True)
class PlannedSegment:
    """A segment placed in show time."""

    segment: Segment
    motion: Motion
    t_start: float
    t_end: float


@dataclass(frozen=True, slots=True)
class RobotPlan:
    """One robot's part of the plan."""

    decl: RobotDecl
    segments: tuple[PlannedSegment, ...]
    samples: Samples

    @property
    def name(self) -> str:
        """The robot's name."""
        return self.decl.name

    def state_at(self, times: FloatArray) -> Samples:
        """Exact state at arbitrary show times (not just the sample grid).

        Used by verification to refine contacts between samples; holds the last pose after the
        robot's final segment and the initial pose before its first.
        """
        return evaluate_robot(self.decl, self.segments, np.asarray(times, dtype=np.float64))

    def segment_at(self, t: float) -> PlannedSegment | None:
        """The segment active at show time ``t`` (the later one at a boundary), if any."""
        found: PlannedSegment | None = None
        for ps in self.segments:
            if ps.t_start <= t <= ps.t_end:
                found = ps
            elif ps.t_start > t:
                break
        return found


@dataclass(frozen=True, slots=True)
class PlannedBarrier:
    """A barrier placed in show time: ``arrivals`` per robot, released at the latest one."""

    barrier: Barrier
    t: float
    arrivals: tuple[tuple[str, float], ...]


@dataclass(frozen=True)
class Plan:
    """The scheduled show."""

    source: str
    dt: float
    duration: float
    scene: Scene
    robots: tuple[RobotPlan, ...]
    barriers: tuple[PlannedBarrier, ...]
    diagnostics: tuple[Diagnostic, ...] = field(default=())

    def robot(self, name: str) -> RobotPlan:
        """The plan of robot ``name``."""
        return named(self.robots, name)

    def to_json(self) -> dict[str, Any]:
        """The ``plan.json`` document (format ``ccr-plan``, version 1)."""
        return self._document([_robot_json(rp) for rp in self.robots])

    def _document(self, robots: list[dict[str, Any]]) -> dict[str, Any]:
        scene = self.scene
        return {
            "format": PLAN_FORMAT,
            "version": PLAN_VERSION,
            "source": self.source,
            "dt": self.dt,
            "duration": _r(self.duration),
            "scene": {
                "width": scene.width,
                "depth": scene.depth,
                "grid": scene.grid,
                "forbidden_areas": [
                    {
                        "name": a.name,
                        "color": a.color.to_json(),
                        "x1": a.x1,
                        "y1": a.y1,
                        "x2": a.x2,
                        "y2": a.y2,
                        "src": _src(a.src),
                    }
                    for a in scene.forbidden_areas
                ],
                "src": _src(scene.src),
                "reference_points": [
                    {"color": p.color.to_json(), "x": p.x, "y": p.y, "src": _src(p.src)}
                    for p in scene.reference_points
                ],
            },
            "robots": robots,
            "barriers": [
                {
                    "robots": list(pb.barrier.robots),
                    "src": _src(pb.barrier.src),
                    "t": _r(pb.t),
                    "arrivals": {name: _r(t) for name, t in pb.arrivals},
                    "segments_before": dict(pb.barrier.after),
                }
                for pb in self.barriers
            ],
            "diagnostics": [d.to_json() for d in self.diagnostics],
        }

    def json_chunks(self, robot_texts: Iterable[str] | None = None) -> Iterator[str]:
        """``plan.json``'s text in pieces, one robot and one sample array at a time.

        The pieces join to :meth:`dumps`; written one after another (:meth:`write`), a plan of
        any size needs memory for one robot's segments and one block of samples, not for the
        document as Python objects (about four times the text) or the text in one piece.
        ``robot_texts``, if given, are the robots' texts (:func:`robot_text`, in order) rendered
        elsewhere, in place of :attr:`robots` (``ccr compile --jobs N`` renders them in its pool).
        """
        yield "{"
        for i, (key, value) in enumerate(self._document([]).items()):
            yield f"{',' if i else ''}{_dump(key)}:"
            if key == "robots":
                yield "["
                if robot_texts is None:
                    for k, rp in enumerate(self.robots):
                        if k:
                            yield ","
                        yield from _robot_chunks(rp)
                else:
                    for k, text in enumerate(robot_texts):
                        if k:
                            yield ","
                        yield text
                yield "]"
            else:
                yield _dump(value)
        yield "}"

    def dumps(self) -> str:
        """``plan.json`` text: stable key order, no NaN, compact sample arrays.

        The same text as ``json.dumps(plan.to_json(), allow_nan=False, separators=(",", ":"))``.
        """
        return "".join(self.json_chunks())

    def write(self, path: str | os.PathLike[str]) -> None:
        """Write ``plan.json`` to ``path`` atomically, piece by piece (see :meth:`json_chunks`)."""
        write_atomic_chunks(path, self.json_chunks())


def _dump(value: object) -> str:
    return json.dumps(value, allow_nan=False, separators=(",", ":"))


def _r(value: float, digits: int = 6) -> float:
    """Round for the file: micrometres and microseconds are far below anything physical."""
    out = round(float(value), digits)
    return 0.0 if out == 0.0 else out


def _arr(values: FloatArray, digits: int = 6) -> list[float]:
    return [0.0 if v == 0.0 else v for v in np.round(values, digits).tolist()]


def _src(src: SrcLoc | None) -> dict[str, Any] | None:
    return None if src is None else src.to_json()


def _heading(values: FloatArray, digits: int) -> FloatArray:
    """Headings folded into [0, 360) *after* rounding, so 359.9999999 never prints as 360."""
    return np.mod(np.round(values, digits), 360.0)


def _pose(p: Pose) -> dict[str, float]:
    return {"x": _r(p.x), "y": _r(p.y), "heading": float(_heading(np.array([p.heading]), 6)[0]) + 0.0}


#: Each sample array with the decimals it is rounded to in the file (heading is folded first).
SAMPLE_DIGITS: tuple[tuple[str, int], ...] = (
    ("t", 6),
    ("x", 6),
    ("y", 6),
    ("heading", 4),
    ("v", 6),
    ("omega", 4),
    ("curvature", 6),
    ("wheel_left", 3),
    ("wheel_right", 3),
)


def _sample_values(s: Samples, name: str, digits: int) -> FloatArray:
    values: FloatArray = getattr(s, name)
    return _heading(values, digits) if name == "heading" else values


def _robot_json(rp: RobotPlan, samples: bool = True) -> dict[str, Any]:
    doc = {
        "name": rp.decl.name,
        "color": rp.decl.color.to_json(),
        "initial_pose": _pose(rp.decl.initial_pose),
        "type": rp.decl.type.to_json(),
        "src": _src(rp.decl.src),
        "initial_src": _src(rp.decl.initial_src),
        "segments": [_segment_json(ps) for ps in rp.segments],
    }
    if samples:
        doc["samples"] = {
            name: _arr(_sample_values(rp.samples, name, digits), digits) for name, digits in SAMPLE_DIGITS
        }
    return doc


def robot_text(rp: RobotPlan) -> str:
    """One robot's object in ``plan.json`` (its part of the ``robots`` list), as one string."""
    return "".join(_robot_chunks(rp))


def _robot_chunks(rp: RobotPlan) -> Iterator[str]:
    """One robot's JSON text: its fields as :func:`_robot_json` has them, then its samples."""
    head = _dump(_robot_json(rp, samples=False))
    yield head[:-1]  # without the closing brace: the samples follow
    yield ',"samples":{'
    for i, (name, digits) in enumerate(SAMPLE_DIGITS):
        yield f"{',' if i else ''}{_dump(name)}:"
        yield from float_list_json(_sample_values(rp.samples, name, digits), digits)
    yield "}}"


def _segment_json(ps: PlannedSegment) -> dict[str, Any]:
    return {
        "kind": ps.segment.kind,
        "src": _src(ps.segment.src),
        "t_start": _r(ps.t_start),
        "t_end": _r(ps.t_end),
        "start_pose": _pose(ps.segment.start_pose),
        "end_pose": _pose(ps.segment.end_pose),
        "direction": ps.segment.direction,
        "control": ps.segment.control.text,
        "length": _r(ps.motion.path.length if ps.motion.path else 0.0),
        "motion": _motion_json(ps),
    }


def _exact_pose(p: Pose) -> dict[str, float]:
    return {"x": p.x, "y": p.y, "heading": p.heading}


def _spec_json(spec: SegmentSpec) -> dict[str, Any]:
    if isinstance(spec, StraightSpec):
        return {"type": "straight", "distance": spec.distance, "gear": spec.gear}
    if isinstance(spec, ArcSpec):
        return {"type": "arc", "radius": spec.radius, "angle": spec.angle, "side": spec.side, "gear": spec.gear}
    if isinstance(spec, PoseSpec):
        return {"type": "pose", "target": _exact_pose(spec.target), "mode": spec.mode}
    return {"type": "wait", "duration": spec.duration}


def _motion_json(ps: PlannedSegment) -> dict[str, Any]:
    """The exact motion (full float precision): what :func:`ccr.schedule.load_plan` rebuilds."""
    motion = ps.motion
    seg = motion.segment
    path = motion.path
    return {
        "t_start": ps.t_start,
        "t_end": ps.t_end,
        "start": _exact_pose(seg.start_pose),
        "end": _exact_pose(seg.end_pose),
        "spec": _spec_json(seg.spec),
        "speed": {
            "max_speed": seg.speed.max_speed,
            "acceleration": seg.speed.acceleration,
            "deceleration": seg.speed.deceleration,
        },
        "path": None
        if path is None
        else {
            "start": _exact_pose(path.start),
            "pieces": [[p.gear, p.length, p.k_start, p.k_end] for p in path.pieces],
        },
        "profile": motion.profile.to_json(),
    }


def evaluate_robot(
    decl: RobotDecl, segments: tuple[PlannedSegment, ...], times: FloatArray
) -> Samples:
    """The state of one robot at show times ``times`` from its placed motions.

    Each time belongs to the latest segment started at or before it; past a segment's own
    duration (waiting at a barrier) the robot holds that segment's end pose.
    """
    n = times.shape[0]
    x = np.full(n, decl.initial_pose.x)
    y = np.full(n, decl.initial_pose.y)
    h = np.full(n, decl.initial_pose.heading)
    v = np.zeros(n)
    k = np.zeros(n)
    if segments:
        starts = np.array([ps.t_start for ps in segments])
        owner = np.searchsorted(starts, times, side="right") - 1
        placed = np.flatnonzero(owner >= 0)
        seg = owner[placed]
        has_path = np.array([ps.motion.path is not None for ps in segments], dtype=bool)
        # A wait holds its segment's end pose.
        hold, held = placed[~has_path[seg]], seg[~has_path[seg]]
        if hold.size:
            ends = np.array([[p.x, p.y, p.heading] for p in (ps.segment.end_pose for ps in segments)])
            x[hold], y[hold], h[hold] = ends[held, 0], ends[held, 1], ends[held, 2]
        go, seg = placed[has_path[seg]], seg[has_path[seg]]
        if go.size:
            # Every moving segment's profile and path are evaluated together, in a few numpy
            # passes (ProfileTables, PathTable: each equal to the segment's own Profile.at and
            # Path.sample bit for bit): one call per segment cost most of loading a long show in
            # Python overhead.
            used = np.unique(seg)
            part = [segments[i].motion for i in used.tolist()]
            r = np.searchsorted(used, seg)
            local = times[go] - starts[seg]
            s_at, sdot = ProfileTables([m.profile for m in part]).at(r, local)
            smp = PathTable([m.path for m in part]).sample(r, s_at)
            x[go], y[go], h[go] = smp.x, smp.y, smp.heading
            signed = sdot * smp.gear
            durations = np.array([m.profile.duration for m in part])
            signed[local > durations[r]] = 0.0  # waiting past its end: at rest
            v[go] = signed
            k[go] = smp.curvature
    rtype = decl.type
    omega = np.degrees(v * k)
    half_track = rtype.track_width / 2.0
    per_m = rtype.wheel_deg_per_metre()
    wheel_left = v * (1.0 + k * half_track) * per_m
    wheel_right = v * (1.0 - k * half_track) * per_m
    return Samples(times, x, y, h, v, omega, k, wheel_left, wheel_right)


def sample_times(duration: float, dt: float) -> FloatArray:
    """The uniform grid 0, dt, 2 dt, ... up to and including the end of the show."""
    n = math.floor(duration / dt + 1e-9) + 1
    t = np.arange(n, dtype=np.float64) * dt
    if t[-1] < duration - 1e-9:
        t = np.append(t, t[-1] + dt)
    return t
