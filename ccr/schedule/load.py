"""Reading ``plan.json`` back into a :class:`~ccr.schedule.plan.Plan`.

``plan.json`` carries every segment's exact motion (spec, speed settings, path pieces and profile
pieces in full float precision), so the loaded plan drives and verifies like the compiled one: a
technician who receives only the plan can run ``ccr verify plan.json`` or any target on it.
Samples are re-evaluated from the motions rather than read back (the file's are rounded), so
:func:`load_plan` does not even build the file's sample arrays (:func:`~ccr.schedule.json_text.loads_plan`).
"""

from __future__ import annotations

import gc
import json
import math
import os
from collections.abc import Callable, Iterator
from pathlib import Path as FilePath
from typing import Any, TypeVar, cast

from ccr.defaults import MAX_LENGTH, MAX_SAMPLES, MAX_SAMPLES_PER_ROBOT, MAX_SHOW_SECONDS
from ccr.diagnostics import Diagnostic, SrcLoc
from ccr.ir import (
    ArcSpec,
    Barrier,
    Color,
    Footprint,
    ForbiddenArea,
    Gear,
    Motion,
    Path,
    PathPiece,
    Pose,
    PoseSpec,
    Profile,
    ReferencePoint,
    RobotDecl,
    RobotType,
    Scene,
    Segment,
    SegmentSpec,
    SpeedSettings,
    StraightSpec,
    WaitSpec,
    parse_control,
)
from ccr.schedule.json_text import loads_plan
from ccr.schedule.plan import (
    PLAN_FORMAT,
    PLAN_VERSION,
    Plan,
    PlannedBarrier,
    PlannedSegment,
    RobotPlan,
    evaluate_robot,
    sample_times,
)

__all__ = ["PlanFileError", "load_plan", "plan_from_json"]

T = TypeVar("T")


class PlanFileError(ValueError):
    """A file that is not a plan this CCR can read; the message says where and what to do."""


def load_plan(path: str | os.PathLike[str]) -> Plan:
    """The plan in the ``plan.json`` file at ``path``; :class:`PlanFileError` if it is not one."""
    where = str(path)
    try:
        text = FilePath(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise PlanFileError(f"{where}: no such file") from None
    except IsADirectoryError:
        raise PlanFileError(f"{where}: is a folder; give the plan.json inside it") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise PlanFileError(f"{where}: cannot read it ({exc})") from None
    # Loading creates millions of objects and no garbage cycles; the cyclic collector, run every
    # few hundred allocations, went over the growing heap again and again (a third of loading a
    # long show's plan).  It is paused while the plan is built, as it was found if it ran.
    collecting = gc.isenabled()
    gc.disable()
    try:
        try:
            # The sample arrays are skipped, not built: the plan re-evaluates them from its motions.
            data = loads_plan(text)
        except json.JSONDecodeError as exc:
            raise PlanFileError(f"{where}:{exc.lineno}: not JSON ({exc.msg}); is this a plan.json?") from None
        del text  # the text is no longer needed while the samples are evaluated
        # The document is this function's own: each robot's part of it is dropped once read, so
        # the parsed JSON (several times the plan's objects) is gone before the samples are
        # evaluated.
        return _Reader(where).plan(data, consume=True)
    finally:
        if collecting:
            gc.enable()


def plan_from_json(data: object, where: str = "plan.json") -> Plan:
    """The plan of a parsed ``plan.json`` document."""
    reader = _Reader(where)
    return reader.plan(data)


class _Reader:
    """Walks the document, naming the place of the first thing that is wrong."""

    def __init__(self, where: str) -> None:
        self.where = where
        self.at: list[str] = []

    def fail(self, what: str) -> PlanFileError:
        place = ".".join(self.at) or "top level"
        return PlanFileError(
            f"{self.where}: {place}: {what}; recompile the script with `ccr compile` to get a valid plan"
        )

    def get(self, obj: object, key: str, kind: Callable[[Any], T]) -> T:
        if not isinstance(obj, dict):
            raise self.fail(f"expected an object with {key!r}")
        if key not in obj:
            raise self.fail(f"missing {key!r}")
        self.at.append(key)
        try:
            return kind(obj[key])
        finally:
            self.at.pop()

    def num(self, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self.fail(f"expected a finite number, not {value!r}")
        return float(value)

    def text(self, value: Any) -> str:
        if not isinstance(value, str):
            raise self.fail(f"expected text, not {value!r}")
        return value

    def obj(self, value: Any) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(f"expected an object, not {type(value).__name__}")
        return value

    def bounded(self, value: Any, limit: float, what: str) -> float:
        """A finite number of at most ``limit`` in size: see :data:`MAX_PIECE_VALUE`."""
        number = self.num(value)
        if abs(number) > limit:
            raise self.fail(f"{what} of {number:g} is beyond any plan CCR writes (at most {limit:g})")
        return number

    def items(self, value: Any) -> list[Any]:
        if not isinstance(value, list):
            raise self.fail(f"expected a list, not {type(value).__name__}")
        return value

    def src(self, value: Any) -> SrcLoc | None:
        if value is None:
            return None
        return SrcLoc(self.get(value, "file", self.text), int(self.get(value, "line", self.num)))

    def opt_src(self, obj: dict[str, Any], key: str) -> SrcLoc | None:
        return self.get(obj, key, self.src) if key in obj else None

    def color(self, value: Any) -> Color:
        parts = self.items(value)
        if len(parts) != 3:
            raise self.fail("a colour is [r, g, b]")
        r, g, b = (int(self.num(c)) for c in parts)
        return Color(r, g, b)

    def pose(self, value: Any) -> Pose:
        def coordinate(number: Any) -> float:
            return self.bounded(number, MAX_POSE_VALUE, "a pose coordinate or heading")

        return Pose(
            self.get(value, "x", coordinate), self.get(value, "y", coordinate), self.get(value, "heading", coordinate)
        )

    def plan(self, data: object, consume: bool = False) -> Plan:
        """The plan of the document ``data``; ``consume`` drops each robot's entry of it once read."""
        if not isinstance(data, dict) or data.get("format") != PLAN_FORMAT:
            raise PlanFileError(
                f'{self.where}: not a CCR plan (no "format": "{PLAN_FORMAT}"); '
                "give a plan.json written by `ccr compile`"
            )
        version = data.get("version")
        if version != PLAN_VERSION:
            raise PlanFileError(
                f"{self.where}: plan format version {version!r}, but this CCR reads version {PLAN_VERSION}; "
                "recompile the script with this CCR"
            )
        dt = self.get(data, "dt", self.num)
        duration = self.get(data, "duration", self.num)
        if dt <= 0 or duration < 0:
            raise self.fail("dt must be positive and duration not negative")
        scene = self.get(data, "scene", self.scene)
        robots_json = self.get(data, "robots", self.items)
        barriers_json = self.get(data, "barriers", self.items)
        barriers = [self.barrier(i, b) for i, b in enumerate(barriers_json)]
        self.at.append("robots")
        parsed: list[tuple[RobotDecl, tuple[PlannedSegment, ...]]] = []
        for i in range(len(robots_json)):
            self.at.append(str(i))
            parsed.append(self.robot(robots_json[i]))
            if consume:
                robots_json[i] = None
            self.at.pop()
        self.at.pop()
        names = [decl.name for decl, _ in parsed]
        if len(set(names)) != len(names):
            raise self.fail("two robots share a name")
        for pb in barriers:
            unknown = set(pb.barrier.robots) - set(names)
            if unknown:
                raise self.fail(f"barrier names unknown robot(s) {', '.join(sorted(unknown))}")
        barriers, duration = _exact_times(barriers, dict(parsed), duration)
        self._check_size(duration, dt, len(parsed))
        times = sample_times(duration, dt)
        robots = [RobotPlan(decl, segments, evaluate_robot(decl, segments, times)) for decl, segments in parsed]
        diagnostics = tuple(self.diagnostic(d) for d in data.get("diagnostics", []))
        return Plan(
            source=self.get(data, "source", self.text),
            dt=dt,
            duration=duration,
            scene=scene,
            robots=tuple(robots),
            barriers=tuple(barriers),
            diagnostics=diagnostics,
        )

    def _check_size(self, duration: float, dt: float, robots: int) -> None:
        """Refuse, before any sample array is allocated, a plan over the limits ``ccr compile``
        keeps to (docs/decisions.md, "Size limits"): no plan CCR wrote is refused here."""
        if duration > MAX_SHOW_SECONDS:
            raise PlanFileError(
                f"{self.where}: the show lasts {duration:.4g} s, more than a plan holds "
                f"({MAX_SHOW_SECONDS:g} s); recompile the script with `ccr compile` to get a valid plan"
            )
        samples = math.floor(duration / dt) + 2
        if samples > MAX_SAMPLES_PER_ROBOT or samples * max(1, robots) > MAX_SAMPLES:
            raise PlanFileError(
                f"{self.where}: dt = {dt:g} s gives {samples:,} samples per robot, more than a plan holds; "
                "recompile the script with `ccr compile` to get a valid plan"
            )

    def scene(self, value: Any) -> Scene:
        areas = tuple(
            ForbiddenArea(
                self.get(a, "name", self.text),
                self.get(a, "color", self.color),
                self.get(a, "x1", self.num),
                self.get(a, "y1", self.num),
                self.get(a, "x2", self.num),
                self.get(a, "y2", self.num),
                self.opt_src(a, "src"),
            )
            for a in self.get(value, "forbidden_areas", self.items)
        )
        points = tuple(
            ReferencePoint(
                self.get(p, "color", self.color),
                self.get(p, "x", self.num),
                self.get(p, "y", self.num),
                self.opt_src(p, "src"),
            )
            for p in self.get(value, "reference_points", self.items)
        )
        width, depth = self.get(value, "width", self.num), self.get(value, "depth", self.num)
        if width <= 0 or depth <= 0:
            raise self.fail("the scene needs a positive width and depth")
        return Scene(width, depth, bool(self.get(value, "grid", bool)), areas, points, self.opt_src(value, "src"))

    def robot_type(self, value: Any) -> RobotType:
        from ccr.ir.robot_types import validate_robot_type

        fp = self.get(value, "footprint", self.obj)
        drift = value.get("drift") if isinstance(value, dict) else None
        rtype = RobotType(
            name=self.get(value, "name", self.text),
            wheel_diameter=self.get(value, "wheel_diameter", self.num),
            track_width=self.get(value, "track_width", self.num),
            min_turn_radius=self.get(value, "min_turn_radius", self.num),
            max_wheel_speed=self.get(value, "max_wheel_speed", self.num),
            max_wheel_acceleration=self.get(value, "max_wheel_acceleration", self.num),
            max_jerk=self.get(value, "max_jerk", self.num),
            std_speed=self.get(value, "std_speed", self.num),
            std_acceleration=self.get(value, "std_acceleration", self.num),
            std_deceleration=self.get(value, "std_deceleration", self.num),
            footprint=Footprint(
                self.get(fp, "length", self.num), self.get(fp, "width", self.num), self.get(fp, "offset", self.num)
            ),
            simulated_only=bool(value.get("simulated_only", False)),
            drift=None if drift is None else self.num(drift),
        )
        try:
            validate_robot_type(rtype)
        except ValueError as exc:
            raise self.fail(str(exc)) from None
        return rtype

    def robot(self, value: Any) -> tuple[RobotDecl, tuple[PlannedSegment, ...]]:
        name = self.get(value, "name", self.text)
        decl = RobotDecl(
            name,
            self.get(value, "color", self.color),
            self.get(value, "type", self.robot_type),
            self.get(value, "initial_pose", self.pose),
            self.opt_src(value, "src"),
            self.opt_src(value, "initial_src"),
        )
        self.at.append("segments")
        segments: list[PlannedSegment] = []
        for i, sj in enumerate(self.get(value, "segments", self.items)):
            self.at.append(str(i))
            segments.append(self.segment(name, i, sj))
            self.at.pop()
        self.at.pop()
        return decl, tuple(segments)

    def segment(self, robot: str, index: int, value: Any) -> PlannedSegment:
        """One planned segment: read by :meth:`_segment_fast`, or, for anything it does not
        expect, by :meth:`_segment_checked`, which validates every field and names the wrong one."""
        try:
            return self._segment_fast(robot, index, value)
        except Exception:  # whatever is unusual, the checked reader decides (and explains)
            return self._segment_checked(robot, index, value)

    def _segment_fast(self, robot: str, index: int, value: Any) -> PlannedSegment:
        """:meth:`_segment_checked` for a segment exactly as CCR writes it, without its per-field
        bookkeeping (most of loading a long show): it accepts only what the checked reader accepts
        and gives the same values; anything else raises, and the checked reader reads it again."""
        mj = value["motion"]
        if type(value) is not dict or type(mj) is not dict:
            raise _UnusualError
        sp = mj["speed"]
        if type(sp) is not dict:
            raise _UnusualError
        speed = SpeedSettings(_finite(sp["max_speed"]), _finite(sp["acceleration"]), _finite(sp["deceleration"]))
        control = parse_control(value.get("control"))
        path_json = mj["path"]
        path = None if path_json is None else _fast_path(path_json)
        profile = _fast_profile(mj["profile"])
        kind = value["kind"]
        if type(kind) is not str:
            raise _UnusualError
        seg = Segment(
            robot,
            index,
            kind,
            _fast_src(value["src"]),
            _fast_pose(mj["start"]),
            _fast_pose(mj["end"]),
            self.spec(mj["spec"]),
            speed,
            control,
        )
        t_start, t_end = _finite(mj["t_start"]), _finite(mj["t_end"])
        if t_end < t_start or _timing_fault(profile, t_start, t_end) is not None:
            raise _UnusualError
        return PlannedSegment(seg, Motion(seg, path, profile), t_start, t_end)

    def _segment_checked(self, robot: str, index: int, value: Any) -> PlannedSegment:
        if not isinstance(value, dict) or "motion" not in value:
            raise self.fail("segment without its exact motion (written by CCR before plans could be loaded)")
        mj = self.get(value, "motion", self.obj)
        spec = self.get(mj, "spec", self.spec)
        sp = self.get(mj, "speed", self.obj)
        speed = SpeedSettings(
            self.get(sp, "max_speed", self.num),
            self.get(sp, "acceleration", self.num),
            self.get(sp, "deceleration", self.num),
        )
        control_text = value.get("control")
        try:
            control = parse_control(control_text)
        except ValueError as exc:
            raise self.fail(str(exc)) from None
        path = self.get(mj, "path", self.path)
        profile = self.get(mj, "profile", self.profile)
        # The exact, unwrapped poses (the segment's own are folded and rounded for reading).
        start = self.get(mj, "start", self.pose)
        end = self.get(mj, "end", self.pose)
        seg = Segment(
            robot,
            index,
            self.get(value, "kind", self.text),
            self.get(value, "src", self.src),
            start,
            end,
            spec,
            speed,
            control,
        )
        t_start, t_end = self.get(mj, "t_start", self.num), self.get(mj, "t_end", self.num)
        if t_end < t_start:
            raise self.fail("t_end before t_start")
        fault = _timing_fault(profile, t_start, t_end)
        if fault is not None:
            raise self.fail(fault)
        return PlannedSegment(seg, Motion(seg, path, profile), t_start, t_end)

    def spec(self, value: Any) -> SegmentSpec:
        kind = self.get(value, "type", self.text)
        if kind == "straight":
            return StraightSpec(self.get(value, "distance", self.num), self.gear(self.get(value, "gear", self.num)))
        if kind == "arc":
            side = self.get(value, "side", self.text)
            if side not in ("left", "right"):
                raise self.fail(f"arc side must be left or right, not {side!r}")
            return ArcSpec(
                self.get(value, "radius", self.num),
                self.get(value, "angle", self.num),
                cast("Any", side),
                self.gear(self.get(value, "gear", self.num)),
            )
        if kind == "pose":
            mode = self.get(value, "mode", self.text)
            if mode not in ("forward", "backward", "smart"):
                raise self.fail(f"unknown path mode {mode!r}")
            return PoseSpec(self.get(value, "target", self.pose), cast("Any", mode))
        if kind == "wait":
            return WaitSpec(self.get(value, "duration", self.num))
        raise self.fail(f"unknown instruction spec {kind!r}")

    def gear(self, value: float) -> Gear:
        try:
            return _fast_gear(value)
        except _UnusualError:
            raise self.fail(f"a gear is 1 or -1, not {value!r}") from None

    def path(self, value: Any) -> Path | None:
        if value is None:
            return None
        start = self.get(value, "start", self.pose)
        pieces = []
        for raw in self.get(value, "pieces", self.items):
            part = self.items(raw)
            if len(part) != 4:
                raise self.fail("a path piece is [gear, length, k_start, k_end]")
            gear, length = self.num(part[0]), self.bounded(part[1], MAX_LENGTH, "a path piece's length")
            k0, k1 = (self.bounded(x, MAX_PIECE_VALUE, "a path piece's curvature") for x in part[2:])
            if length < 0:
                raise self.fail("a path piece has a negative length")
            pieces.append(PathPiece(self.gear(gear), length, k0, k1))
        return Path(start, tuple(pieces))

    def profile(self, value: Any) -> Profile:
        pieces = []
        for raw in self.get(value, "pieces", self.items):
            part = self.items(raw)
            if len(part) != 3:
                raise self.fail("a profile piece is [duration, acceleration, jerk]")
            d = self.bounded(part[0], MAX_SHOW_SECONDS, "a profile piece's duration")
            a0, j = (self.bounded(x, MAX_PIECE_VALUE, "a profile piece's acceleration or jerk") for x in part[1:])
            if d < 0:
                raise self.fail("a profile piece has a negative duration")
            pieces.append((d, a0, j))
        v0, length = self.get(value, "v0", self.num), self.get(value, "length", self.num)
        if v0 < 0 or length < 0:
            raise self.fail("a profile starts at a negative speed or has a negative length")
        return Profile(tuple(pieces), v0, length)

    def barrier(self, index: int, value: Any) -> PlannedBarrier:
        self.at.append(f"barriers.{index}")
        try:
            robots = tuple(self.text(r) for r in self.get(value, "robots", self.items))
            before = self.get(value, "segments_before", self.obj)
            after = tuple((r, int(self.num(before[r]))) for r in robots if r in before)
            if len(after) != len(robots):
                raise self.fail("segments_before must name every participant")
            arrivals_json = self.get(value, "arrivals", self.obj)
            arrivals = tuple((r, self.num(arrivals_json[r])) for r in robots if r in arrivals_json)
            barrier = Barrier(index, robots, self.get(value, "src", self.src), after)
            return PlannedBarrier(barrier, self.get(value, "t", self.num), arrivals)
        finally:
            self.at.pop()

    def diagnostic(self, value: Any) -> Diagnostic:
        try:
            return Diagnostic(
                severity=cast("Any", self.get(value, "severity", self.text)),
                code=self.get(value, "code", self.text),
                message=self.get(value, "message", self.text),
                robots=tuple(value.get("robots", ())),
                t_start=value.get("t_start"),
                t_end=value.get("t_end"),
                src=tuple(s for s in (self.src(x) for x in value.get("src", ())) if s is not None),
            )
        except ValueError as exc:
            raise self.fail(str(exc)) from None


class _UnusualError(Exception):
    """Raised by the fast segment reader for anything it leaves to the checked one."""


def _finite(value: Any) -> float:
    """:meth:`_Reader.num` for the numbers CCR writes (floats, ints); raises for anything else."""
    if type(value) is float:
        if value - value != 0.0:  # inf or nan
            raise _UnusualError
        return value
    if type(value) is int:
        return float(value)
    raise _UnusualError


def _fast_pose(value: Any) -> Pose:
    if type(value) is not dict:
        raise _UnusualError
    x, y, heading = _finite(value["x"]), _finite(value["y"]), _finite(value["heading"])
    if not (abs(x) <= MAX_POSE_VALUE and abs(y) <= MAX_POSE_VALUE and abs(heading) <= MAX_POSE_VALUE):
        raise _UnusualError
    return Pose(x, y, heading)


def _fast_src(value: Any) -> SrcLoc | None:
    if value is None:
        return None
    file = value["file"]
    if type(value) is not dict or type(file) is not str:
        raise _UnusualError
    return SrcLoc(file, int(_finite(value["line"])))


def _fast_gear(value: float) -> Gear:
    """A gear, 1 or -1 (:meth:`_Reader.gear` too, which explains the error)."""
    if value == 1:
        return 1
    if value == -1:
        return -1
    raise _UnusualError


def _fast_pieces(value: Any, width: int) -> Iterator[list[float]]:
    """The ``pieces`` of a path or profile object as CCR writes them: lists of ``width``
    :func:`_finite` numbers (each reader checks its own bounds)."""
    if type(value) is not dict:
        raise _UnusualError
    raw = value["pieces"]
    if type(raw) is not list:
        raise _UnusualError
    for part in raw:
        if type(part) is not list or len(part) != width:
            raise _UnusualError
        yield [_finite(x) for x in part]


def _fast_path(value: Any) -> Path:
    pieces = []
    for gear, length, k0, k1 in _fast_pieces(value, 4):
        if not 0.0 <= length <= MAX_LENGTH or not (abs(k0) <= MAX_PIECE_VALUE and abs(k1) <= MAX_PIECE_VALUE):
            raise _UnusualError
        pieces.append(PathPiece(_fast_gear(gear), length, k0, k1))
    return Path(_fast_pose(value["start"]), tuple(pieces))


def _fast_profile(value: Any) -> Profile:
    pieces = []
    for d, a0, j in _fast_pieces(value, 3):
        if not 0.0 <= d <= MAX_SHOW_SECONDS or not (abs(a0) <= MAX_PIECE_VALUE and abs(j) <= MAX_PIECE_VALUE):
            raise _UnusualError
        pieces.append((d, a0, j))
    v0, length = _finite(value["v0"]), _finite(value["length"])
    if v0 < 0 or length < 0:
        raise _UnusualError
    return Profile(tuple(pieces), v0, length)


#: The largest curvature (1/m), acceleration (m/s^2) or jerk (m/s^3) a plan's pieces may hold: a
#: million, thousands of times any robot's. Bounded values keep every sample finite (a curvature
#: of 1e308 made the headings infinite; the sum of 1e308 s pieces, the sample count).
MAX_PIECE_VALUE = 1e6

#: The largest pose coordinate (m) or unwrapped heading (degrees) a plan may hold: far beyond
#: any stage or any show's turning, and small enough that every sample stays finite when scaled.
MAX_POSE_VALUE = 1e9

#: How far (s) a segment's profile may end from its ``t_end``: CCR writes both exactly, so they
#: differ by float rounding only (under 1e-14 s in the examples); a microsecond is the times'
#: reading precision.
PROFILE_TIME_TOLERANCE = 1e-6


def _timing_fault(profile: Profile, t_start: float, t_end: float) -> str | None:
    """Why a segment's profile does not fit its times, or None. A profile must last exactly as
    long as its segment, and neither may outlast the longest show: a piece of 1e308 s would make
    the tabulation's sample count overflow (the checked reader names the segment instead)."""
    lasts = profile.duration
    if not lasts <= MAX_SHOW_SECONDS or t_end > MAX_SHOW_SECONDS:
        return f"the segment lasts past the longest show a plan holds ({MAX_SHOW_SECONDS:g} s)"
    if abs(lasts - (t_end - t_start)) > PROFILE_TIME_TOLERANCE:
        return (
            f"the speed profile lasts {lasts:.9g} s but the segment {t_end - t_start:.9g} s "
            f"(t_start {t_start:.9g}, t_end {t_end:.9g})"
        )
    return None


def _exact_times(
    barriers: list[PlannedBarrier], segments: dict[RobotDecl, tuple[PlannedSegment, ...]], duration: float
) -> tuple[list[PlannedBarrier], float]:
    """Barrier arrivals, releases and the show's end in full precision, from the segments' exact
    times (the file's are rounded to microseconds for reading), as the scheduler computes them."""
    by_name = {decl.name: segs for decl, segs in segments.items()}
    ready: dict[tuple[str, int], float] = {}
    exact: list[PlannedBarrier] = []
    for pb in barriers:
        arrivals = []
        for robot, n in pb.barrier.after:
            segs = by_name[robot]
            if n > len(segs):
                raise PlanFileError(
                    f"barrier {pb.barrier.index} comes after segment {n} of {robot}, who has {len(segs)}"
                )
            arrivals.append((robot, ready.get((robot, n), segs[n - 1].t_end if n > 0 else 0.0)))
        release = max((t for _, t in arrivals), default=0.0)
        for robot, n in pb.barrier.after:
            ready[(robot, n)] = release
        exact.append(PlannedBarrier(pb.barrier, release, tuple(arrivals)))
    ends = [ps.t_end for segs in by_name.values() for ps in segs] + [pb.t for pb in exact]
    if not ends:
        return exact, duration
    return exact, max(ends)
