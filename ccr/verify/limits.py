"""What the robots cannot do: speeds, accelerations and curvature beyond their type's limits.

Speeds and wheel speeds are read from the plan's samples; accelerations are finite differences
of consecutive samples (for the piecewise-linear speeds of the profiles these equal the exact
acceleration away from the profile's corners, and never exceed it; a step in speed shows up as
a large finite difference, which is right: no motor can follow one).  A curvature jump while
moving steps the wheel speeds; it is allowed up to what the motor follows in one control period,
the model the profiles are built to (see ``_curvature_joints``).
Curvature is checked exactly on each segment's path pieces.  Each run of excess within one
segment is one ``limit`` error at that segment's source line.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ccr.defaults import CONTROL_PERIOD
from ccr.diagnostics import Diagnostic, error
from ccr.ir.motion import end_speeds
from ccr.schedule import Plan, RobotPlan
from ccr.verify.footprint import FloatArray

__all__ = ["DEFAULT_TOLERANCE", "check_limits"]


#: Relative slack over each limit before it counts: samples are rounded and profiles are
#: tabulated, so a plan that is exactly at a limit must not be flagged.
DEFAULT_TOLERANCE = 0.01


@dataclass(frozen=True, slots=True)
class _Quantity:
    label: str
    unit: str
    limit: float
    values: FloatArray  # per sample or per interval
    times0: FloatArray
    times1: FloatArray
    digits: int


def _runs(mask: npt.NDArray[np.bool_], labels: npt.NDArray[np.int64]) -> list[tuple[int, int]]:
    """(first, last) index runs of ``mask`` that stay within one label."""
    out: list[tuple[int, int]] = []
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return out
    brk = np.flatnonzero((np.diff(idx) != 1) | (np.diff(labels[idx]) != 0))
    starts = np.concatenate([[0], brk + 1])
    ends = np.concatenate([brk, [idx.size - 1]])
    for s, e in zip(starts, ends, strict=True):
        out.append((int(idx[s]), int(idx[e])))
    return out


@dataclass(frozen=True, slots=True)
class _Joint:
    """A curvature jump while moving: the wheel speeds step by ``step`` (deg/s) at ``t``."""

    t: float
    step: float
    seg_index: int


def _curvature_joints(rp: RobotPlan) -> list[_Joint]:
    """Where the path's curvature jumps while the robot moves.

    Exact instructions chained with ``=`` (a straight into a circle) and Dubins fallback paths
    have such jumps.  The wheel speeds then step by ``v |dk| b/2``; the profiles cap ``v`` so that
    the step is one the motor follows within one control period (``max_wheel_acceleration``
    times the period, see docs/control-strings.md).  The checker uses the same model: the step is
    allowed on top of the ordinary acceleration in the sample interval that contains it, and a
    step larger than the motor can follow is an error of its own.
    """
    rt = rp.decl.type
    per_m = rt.wheel_deg_per_metre() * rt.track_width / 2.0
    joints: list[_Joint] = []
    prev_k: float | None = None
    prev_end_speed = 0.0
    # Every end speed at once: one Profile.end_speed call per segment was most of this check.
    ends = end_speeds([ps.motion.profile for ps in rp.segments])
    for j, ps in enumerate(rp.segments):
        path = ps.motion.path
        prof = ps.motion.profile
        pieces = [p for p in path.pieces if p.length > 0.0] if path is not None else []
        if not pieces:
            prev_k, prev_end_speed = None, 0.0
            continue
        if prev_k is not None and prev_end_speed > 0.0:
            dk = abs(pieces[0].k_start - prev_k)
            if dk > 1e-9:
                joints.append(_Joint(ps.t_start, prev_end_speed * dk * per_m, j))
        s_at = 0.0
        table = None  # the profile's tabulation, computed once for all of its joints (it is not kept)
        for a, b in itertools.pairwise(pieces):
            s_at += a.length
            dk = abs(b.k_start - a.k_end)
            if dk <= 1e-9 or a.gear != b.gear:
                continue
            table = table or prof.tabulation()
            t_tab, s_tab, v_tab, _ = table
            t_local = float(np.interp(s_at, s_tab, t_tab))
            v = float(np.interp(t_local, t_tab, v_tab))
            if v > 0.0:
                joints.append(_Joint(ps.t_start + t_local, v * dk * per_m, j))
        prev_k = pieces[-1].k_end
        prev_end_speed = ends[j]
    return joints


def _quantities(rp: RobotPlan, joints: list[_Joint]) -> list[_Quantity]:
    rt = rp.decl.type
    s = rp.samples
    t = s.t
    dt = np.diff(t)
    safe_dt = np.where(dt > 0.0, dt, np.inf)
    wheel = np.maximum(np.abs(s.wheel_left), np.abs(s.wheel_right))
    wheel_change = np.maximum(np.abs(np.diff(s.wheel_left)), np.abs(np.diff(s.wheel_right)))
    for jt in joints:
        k = int(np.searchsorted(t, jt.t, side="right")) - 1
        if 0 <= k < wheel_change.size:
            wheel_change[k] = max(0.0, wheel_change[k] - jt.step)
    wheel_acc = wheel_change / safe_dt
    acc = np.abs(np.diff(s.v)) / safe_dt
    return [
        _Quantity("speed", "m/s", rt.max_speed, np.abs(s.v), t, t, 2),
        _Quantity("wheel speed", "deg/s", rt.max_wheel_speed, wheel, t, t, 0),
        _Quantity("acceleration", "m/s^2", rt.max_acceleration, acc, t[:-1], t[1:], 2),
        _Quantity(
            "wheel acceleration", "deg/s^2", rt.max_wheel_acceleration, wheel_acc, t[:-1], t[1:], 0
        ),
    ]


def _segment_labels(rp: RobotPlan, times: FloatArray) -> npt.NDArray[np.int64]:
    starts = np.array([ps.t_start for ps in rp.segments], dtype=np.float64)
    out: npt.NDArray[np.int64] = np.searchsorted(starts, times, side="right") - 1
    return out


def check_limits(plan: Plan, tolerance: float = DEFAULT_TOLERANCE) -> list[Diagnostic]:
    """``limit`` errors where the plan asks more than a robot's type can do.

    ``tolerance`` is relative: a value counts only above ``limit * (1 + tolerance)``.  Checked:
    linear speed, wheel speed, linear and wheel acceleration (from the samples) and path
    curvature (exactly, per segment).  One error per run of excess within one segment, at that
    segment's source location, with the peak value.
    """
    diags: list[Diagnostic] = []
    for rp in plan.robots:
        rt = rp.decl.type
        joints = _curvature_joints(rp)
        followable = rt.max_wheel_acceleration * CONTROL_PERIOD * (1.0 + tolerance) + 1e-9
        for jt in joints:
            if jt.step > followable:
                msg = (
                    f"{rp.name}: the curvature jumps at {jt.t:.2f} s while driving, stepping the "
                    f"wheel speeds by {jt.step:.0f} deg/s, more than the motor follows in one "
                    f"{CONTROL_PERIOD * 1000:.0f} ms period ({_what(rp, jt.seg_index)})"
                )
                src = rp.segments[jt.seg_index].segment.src
                diags.append(error("limit", msg, src, (rp.name,), jt.t, jt.t))
        for q in _quantities(rp, joints):
            bound = q.limit * (1.0 + tolerance) + 1e-9
            over = q.values > bound
            if not over.any():
                continue
            labels = _segment_labels(rp, q.times0)
            for i0, i1 in _runs(over, labels):
                peak = float(q.values[i0 : i1 + 1].max())
                seg_index = int(labels[i0])
                diags.append(
                    _diag(rp, seg_index, q, peak, float(q.times0[i0]), float(q.times1[i1]), rt.name)
                )
        kmax = rt.max_curvature * (1.0 + tolerance) + 1e-9
        for j, ps in enumerate(rp.segments):
            path = ps.motion.path
            if path is None:
                continue
            worst = max((max(abs(p.k_start), abs(p.k_end)) for p in path.pieces if p.length > 0),
                        default=0.0)
            if worst > kmax:
                radius = 1.0 / worst
                q = _Quantity("curvature", "1/m", rt.max_curvature, np.zeros(0), np.zeros(0),
                              np.zeros(0), 2)
                d = _diag(rp, j, q, worst, ps.t_start, ps.t_end, rt.name)
                msg = (
                    f"{rp.name}: turning radius {radius * 100:.1f} cm is tighter than the "
                    f"{rt.name} minimum of {rt.min_turn_radius * 100:.1f} cm "
                    f"from {ps.t_start:.2f} s to {ps.t_end:.2f} s ({_what(rp, j)})"
                )
                diags.append(error("limit", msg, d.src, d.robots, d.t_start, d.t_end))
    diags.sort(key=lambda d: (d.t_start or 0.0, d.robots))
    return diags


def _what(rp: RobotPlan, seg_index: int) -> str:
    if 0 <= seg_index < len(rp.segments):
        seg = rp.segments[seg_index].segment
        return f"{seg.kind} at {seg.src}" if seg.src else seg.kind
    return "outside any instruction"


def _diag(
    rp: RobotPlan, seg_index: int, q: _Quantity, peak: float, t0: float, t1: float, type_name: str
) -> Diagnostic:
    src = rp.segments[seg_index].segment.src if 0 <= seg_index < len(rp.segments) else None

    def fmt(v: float) -> str:
        return f"{v:.{q.digits}f} {q.unit}"

    msg = (
        f"{rp.name}: {q.label} {fmt(peak)} exceeds the {type_name} limit of {fmt(q.limit)} "
        f"from {t0:.2f} s to {t1:.2f} s ({_what(rp, seg_index)})"
    )
    return error("limit", msg, src, (rp.name,), t0, t1)
