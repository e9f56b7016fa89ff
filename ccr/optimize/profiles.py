"""Speed profiles: time-parameterise each path within the robot's wheel limits.

``profile_chain`` profiles one robot's segments in order (``=`` hand-overs link neighbours).
Each path is split into gear phases (the robot stops at every cusp, :mod:`.limits`) and each
phase is driven either

* time-optimally (no control string, or one whose intervals only hold) along the velocity limit
  curve ``v_lim(s) = min(maxSpeed, W / (1 + |k(s)| b/2))`` (W the wheel rim speed limit, b the
  track width) under the jerk limit, with Ruckig joining its plateaus (:mod:`.optimal`); or
* shaped by its control string (:mod:`.shaped`; what the string means is in :mod:`ccr.ir.control`
  and ``docs/control-strings.md``).

Everything is represented as pieces of constant jerk (:mod:`.jerk`), so accelerations are
continuous and the tabulated samples are exact evaluations of a cubic, not integrations.

Where curvature jumps while the robot moves (at an ``=`` joint between two moves, or inside a
path with a corner in curvature) one wheel's speed changes stepwise by ``v |dk| b/2``: the
speed there is limited so that this step is at most what the motor can follow in one 20 ms
control period, ``max_wheel_acceleration * 0.02`` (linear at the rim).  Where that cap slows
an ``=`` hand-over by more than 10 %, :func:`profile_chain` warns (``limit``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from ccr.defaults import CONTROL_PERIOD
from ccr.diagnostics import Diagnostic, warning
from ccr.ir import ControlPlan, Path, PoseSpec, Profile, RobotType, Segment
from ccr.optimize.jerk import TINY, JerkPiece, duration_of, reachable_within
from ccr.optimize.limits import Phase, gear_phases, joint_speed_limit, wheel_speed_limit
from ccr.optimize.optimal import Bounds, optimal_phase
from ccr.optimize.shaped import Holds, Shape, shaped_phase

__all__ = [
    "SegmentProfile",
    "joint_speed_limit",
    "profile_chain",
    "profile_chain_by_segment",
    "profile_segment",
    "wheel_speed_limit",
]


@dataclass(frozen=True, slots=True)
class SegmentProfile:
    """A segment's profile together with where its control-string intervals lie in time.

    ``intervals`` holds ``(t_begin, t_end, kind)`` per character of the control string, in the
    profile's own time (they partition each shaped gear phase's time); ``ramps`` the start and
    end ramps ``(t_begin, t_end)`` of every shaped phase, in order; ``scale`` is the factor by
    which the string's speeds were lowered to fit the path (1 when they fit).
    """

    profile: Profile
    diagnostics: tuple[Diagnostic, ...] = field(default=())
    intervals: tuple[tuple[float, float, str], ...] = field(default=())
    scale: float = 1.0
    ramps: tuple[tuple[float, float], ...] = field(default=())


@dataclass(slots=True)
class _Segment:
    """What profiling a segment's phases gathers."""

    pieces: list[JerkPiece] = field(default_factory=list)
    intervals: list[tuple[float, float, str]] = field(default_factory=list)
    ramps: list[tuple[float, float]] = field(default_factory=list)
    scale: float = 1.0
    clamped: bool = False

    def add_phase(self, pieces: Sequence[JerkPiece], shape: Shape | None = None) -> None:
        """Append one phase's pieces (and its shape's intervals and ramps, in its own time)."""
        t_offset = duration_of(self.pieces)
        if shape is not None:
            self.intervals.extend((t_offset + a, t_offset + b, k) for a, b, k in shape.intervals)
            self.ramps.extend((t_offset + a, t_offset + b) for a, b in shape.ramps)
        self.pieces.extend(p for p in pieces if p[0] > TINY)


def _profile_phase(
    acc: _Segment,
    segment: Segment,
    sub: ControlPlan,
    phase: Phase,
    v0: float,
    v1: float,
    jerk: float,
    hold: tuple[float, float] = (0.0, 0.0),
) -> None:
    """Profile one gear phase of ``segment`` by its share ``sub`` of the control string.

    ``hold`` (s) holds the start and end speeds where an ``=`` hand-over crosses a curvature
    jump (:func:`optimal_phase`; a shaped phase holds them in its ramps, and its jumps inside,
    as :class:`ccr.optimize.shaped.Holds` says).
    """
    speed = segment.speed
    if sub.shapeless:
        # Requested bounds only: each stretch adds the physical bound of where it drives.
        a_start = math.inf if sub.start == "hard" else speed.acceleration
        d_end = math.inf if sub.end == "hard" else speed.deceleration
        bounds = Bounds(a_start, speed.acceleration, speed.deceleration, d_end, jerk)
        acc.add_phase(optimal_phase(phase, speed.max_speed, v0, v1, bounds, hold)[0])
        return
    a_phys = phase.accel
    a_norm = min(speed.acceleration, a_phys)
    d_norm = min(speed.deceleration, a_phys)
    holds = Holds.of(phase, hold)
    shape, scale, clamped = shaped_phase(sub, phase, speed.max_speed, v0, v1, (a_norm, d_norm, a_phys), jerk, holds)
    acc.clamped = acc.clamped or clamped
    if shape is None:
        acc.scale = 0.0
        a_start = a_phys if sub.start == "hard" else a_norm
        bounds = Bounds(a_start, a_norm, d_norm, d_norm, jerk)
        acc.add_phase(optimal_phase(phase, speed.max_speed, v0, v1, bounds, hold)[0])
        return
    acc.scale = min(acc.scale, scale)
    acc.add_phase(shape.pieces, shape)


def _string_warnings(segment: Segment, path: Path, phases: Sequence[Phase], acc: _Segment) -> list[Diagnostic]:
    """``limit`` warnings for a string whose levels were clamped or scaled down."""
    where = f"control string {segment.control.text!r} of {segment.kind}"
    out: list[Diagnostic] = []
    if acc.clamped:
        out.append(
            warning(
                "limit",
                f"{where} asks for more speed than {segment.robot} can drive where its faster "
                "levels fall on this path; they are clamped to the speed limit there "
                f"({min(p.top for p in phases):.2f} m/s at the path's slowest point)",
                segment.src,
                (segment.robot,),
            )
        )
    if acc.scale < 1.0 - 1e-6:
        out.append(
            warning(
                "limit",
                f"{where} does not fit a {path.length:.2f} m move at the set speed and "
                f"acceleration; its speeds are scaled down to {100.0 * acc.scale:.0f} %",
                segment.src,
                (segment.robot,),
            )
        )
    return out


def profile_segment(
    segment: Segment,
    path: Path,
    rtype: RobotType,
    v_in: float = 0.0,
    v_out: float = 0.0,
    hold: tuple[float, float] = (0.0, 0.0),
) -> SegmentProfile:
    """Profile one move along ``path``, starting at ``v_in`` and ending at (at most) ``v_out``.

    ``v_in`` is used only when the control string starts with ``=``, ``v_out`` only when it
    ends with ``=``; the caller (:func:`profile_chain`) keeps both within the joint's limits.
    ``hold`` is how long (s) ``v_in`` and the end speed are held where the joint's curvature
    jumps (a control period; see :func:`_joint_hold`).
    """
    plan = segment.control
    phases = gear_phases(path, rtype)
    if not phases:
        return SegmentProfile(Profile.still(0.0))
    plans = plan.split([p.length for p in phases])
    start_speed = v_in if plan.start == "carry" else 0.0
    acc = _Segment()
    for n, (phase, sub) in enumerate(zip(phases, plans, strict=True)):
        v0 = start_speed if n == 0 else 0.0
        last = n == len(phases) - 1
        v1 = v_out if (last and sub.end == "handover") else 0.0
        held = (hold[0] if n == 0 else 0.0, hold[1] if last else 0.0)
        _profile_phase(acc, segment, sub, phase, v0, v1, rtype.max_jerk, held)
    profile = Profile.from_jerks(acc.pieces, start_speed, path.length)
    diagnostics = _string_warnings(segment, path, phases, acc)
    return SegmentProfile(profile, tuple(diagnostics), tuple(acc.intervals), acc.scale, tuple(acc.ramps))


def _end_state(path: Path) -> tuple[float, int]:
    """Curvature and gear at the end of a path."""
    for piece in reversed(path.pieces):
        if piece.length > 0.0:
            return piece.k_end, piece.gear
    return 0.0, 1


def _start_state(path: Path) -> tuple[float, int]:
    """Curvature and gear at the start of a path."""
    for piece in path.pieces:
        if piece.length > 0.0:
            return piece.k_start, piece.gear
    return 0.0, 1


def _handover_speed(before: Segment, path_before: Path, after: Segment, path_after: Path, rtype: RobotType) -> float:
    """The highest speed (m/s, > 0) at which ``before`` may hand over to ``after`` with ``=``."""
    k0, g0 = _end_state(path_before)
    k1, g1 = _start_state(path_after)
    if g0 != g1:
        return 0.0
    cap = min(
        wheel_speed_limit(rtype, k0),
        wheel_speed_limit(rtype, k1),
        joint_speed_limit(rtype, k0, k1),
    )
    nxt = gear_phases(path_after, rtype)[0]
    # maxSpeed is a maximum on both sides of the joint, shaped or not.
    cap = min(cap, before.speed.max_speed, after.speed.max_speed, nxt.top)
    # The next move must still be able to stop within its first phase at its own deceleration.
    decel = min(after.speed.deceleration, nxt.accel)
    stop = reachable_within(0.0, 0.5 * nxt.length, decel, rtype.max_jerk)
    return min(cap, stop)


def _joint_hold(path_before: Path, path_after: Path) -> float:
    """How long (s) both sides of an ``=`` joint hold the hand-over speed: one control period
    where the curvature jumps, so the wheel speed's step there (up to one period's acceleration,
    :func:`joint_speed_limit`) is all the motor is asked in that period; else 0."""
    k0, _ = _end_state(path_before)
    k1, _ = _start_state(path_after)
    return CONTROL_PERIOD if abs(k1 - k0) > 1e-9 else 0.0


#: A hand-over this much below its requested speed because of a curvature jump gets a warning.
SLOW_JOINT = 0.9


def _slow_joint(
    before: Segment, path_before: Path, after: Segment, path_after: Path, rtype: RobotType, v_out: float
) -> Diagnostic | None:
    """A ``limit`` warning when a curvature jump at an ``=`` joint slows the hand-over noticeably.

    The requested speed is the level the first move's string ends on (its standard speed for a
    string that only holds); the warning is given only when the joint's cap is what binds.
    """
    k0, _ = _end_state(path_before)
    k1, _ = _start_state(path_after)
    cap = joint_speed_limit(rtype, k0, k1)
    if not math.isfinite(cap) or v_out <= 0.0 or v_out < cap * (1.0 - 1e-9):
        return None
    plan = before.control
    requested = plan.speeds(before.speed.max_speed)[-1]
    requested = min(requested, wheel_speed_limit(rtype, k0), wheel_speed_limit(rtype, k1))
    if v_out >= SLOW_JOINT * requested:
        return None
    step = rtype.max_acceleration * CONTROL_PERIOD
    if isinstance(before.spec, PoseSpec) or isinstance(after.spec, PoseSpec):
        # A fitted move meets its neighbour's curvature unless that needed a long detour.
        advice = (
            "the fitted path could not meet the neighbour's curvature there without a long detour; "
            "add an intermediate pose, or join moves of closer curvature"
        )
    else:
        advice = (
            f"to keep the speed, replace the {before.kind} or the {after.kind} by a moveTo to the same "
            "pose (its path then meets the other's curvature at the joint), or join moves of closer curvature"
        )
    return warning(
        "limit",
        f"the '=' hand-over from {before.kind} to {after.kind} runs at {v_out:.3f} m/s, "
        f"{100.0 * (1.0 - v_out / requested):.0f} % below the requested {requested:.2f} m/s: the "
        f"curvature jumps from {k0:.2f} to {k1:.2f} 1/m at the joint, and a wheel's speed may step "
        f"by only {step:.3f} m/s there (what the motor follows in {1000 * CONTROL_PERIOD:.0f} ms); "
        + advice,
        before.src,
        (before.robot,),
    )


def profile_chain(
    segments: Sequence[Segment],
    paths: Sequence[Path | None],
    rtype: RobotType,
    stops_after: Sequence[bool],
) -> tuple[list[Profile], list[Diagnostic]]:
    """Speed profiles for one robot's segments, in order.

    ``paths[i]`` is ``None`` for a wait; ``stops_after[i]`` is True when a barrier follows
    segment i, so the robot must stand still there.  A trailing ``=`` hands the speed over to
    the next segment when that one starts with ``=``, drives on in the same gear and no barrier
    or wait comes between; otherwise the move stops normally.
    """
    profiles, notes = profile_chain_by_segment(segments, paths, rtype, stops_after)
    return profiles, [d for seg_notes in notes for d in seg_notes]


def profile_chain_by_segment(
    segments: Sequence[Segment],
    paths: Sequence[Path | None],
    rtype: RobotType,
    stops_after: Sequence[bool],
) -> tuple[list[Profile], list[list[Diagnostic]]]:
    """:func:`profile_chain` with the warnings given per segment: every warning of segment i is
    about segment i (it carries that segment's source location), so a cached chain can put the
    warnings back on the segments' current locations."""
    profiles: list[Profile] = []
    notes: list[list[Diagnostic]] = []
    carry = 0.0
    hold_in = 0.0
    for i, seg in enumerate(segments):
        path = paths[i]
        seg_notes: list[Diagnostic] = []
        notes.append(seg_notes)
        if path is None or seg.is_wait or path.length <= 0.0:
            duration = getattr(seg.spec, "duration", 0.0) if seg.is_wait else 0.0
            profiles.append(Profile.still(float(duration)))
            carry = hold_in = 0.0
            continue
        plan = seg.control
        v_out = hold_out = 0.0
        if plan.end == "handover" and i + 1 < len(segments) and not stops_after[i]:
            nxt, nxt_path = segments[i + 1], paths[i + 1]
            if nxt_path is not None and not nxt.is_wait and nxt_path.length > 0.0 and nxt.control.start == "carry":
                v_out = _handover_speed(seg, path, nxt, nxt_path, rtype)
                hold_out = _joint_hold(path, nxt_path) if v_out > 0.0 else 0.0
                slow = _slow_joint(seg, path, nxt, nxt_path, rtype, v_out)
                if slow is not None:
                    seg_notes.append(slow)
        result = profile_segment(seg, path, rtype, v_in=carry, v_out=v_out, hold=(hold_in, hold_out))
        profiles.append(result.profile)
        seg_notes.extend(result.diagnostics)
        carry = result.profile.end_speed if v_out > 0.0 else 0.0
        hold_in = hold_out if carry > 0.0 else 0.0
    return profiles, notes
