"""Speed profiles: physical limits, exact ends, control-string shapes, hand-overs, determinism.

Numerical tolerances (stated once, used throughout):
* limits (wheel speed, wheel acceleration, jerk): relative 1e-6 plus 1e-9 absolute, for floating
  point rounding only: the profiles are exact cubics sampled, not integrated;
* speeds compared at interval boundaries: 2e-4 m/s, since those are interpolated between samples
  5 ms apart (with a = 0 at the boundary and jerk <= 4 m/s^3, the error is below 1e-4 m/s).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ccr.compile import compile_source
from ccr.defaults import CONTROL_PERIOD, PROFILE_STEP
from ccr.diagnostics import Diagnostic
from ccr.ir import (
    SPEED_STEP,
    FloatArray,
    Gear,
    Path,
    PathPiece,
    Pose,
    Profile,
    RobotType,
    Segment,
    SpeedSettings,
    StraightSpec,
    WaitSpec,
    parse_control,
)
from ccr.ir.motion import evaluate_pieces
from ccr.ir.robot_types import EV3, HUMAN
from ccr.optimize.paths import sigma_max
from ccr.optimize.profiles import (
    joint_speed_limit,
    profile_chain,
    profile_segment,
    wheel_speed_limit,
)

GEARS: tuple[Gear, Gear] = (1, -1)
REL = 1e-6
ABS = 1e-9
V_TOL = 2e-4

#: More examples for a deeper run: ``CCR_PROFILE_EXAMPLES=500 pytest tests/optimize/test_profiles.py``.
PROPS = settings(
    max_examples=int(os.environ.get("CCR_PROFILE_EXAMPLES", "40")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)


def _segment(control: str | None, speed: SpeedSettings, index: int = 0, kind: str = "move") -> Segment:
    return Segment("nille", index, kind, None, Pose(0, 0, 0), Pose(0, 1, 0), StraightSpec(1.0, 1), speed, parse_control(control))


def _wait(index: int, duration: float) -> Segment:
    sp = SpeedSettings(EV3.std_speed, EV3.std_acceleration, EV3.std_deceleration)
    return Segment("nille", index, "wait", None, Pose(0, 0, 0), Pose(0, 0, 0), WaitSpec(duration), sp)


def _line(length: float, gear: Gear = 1) -> Path:
    return Path(Pose(0, 0, 0), (PathPiece(gear, length, 0.0, 0.0),))


def _arc(radius: float, degrees: float, side: float = 1.0) -> Path:
    k = side / radius
    return Path(Pose(0, 0, 0), (PathPiece(1, radius * math.radians(degrees), k, k),))


@st.composite
def speeds(draw: st.DrawFn, rtype: RobotType = EV3) -> SpeedSettings:
    v = draw(st.floats(0.05, 1.0)) * rtype.max_speed
    a = draw(st.floats(0.1, 1.0)) * rtype.max_acceleration
    d = draw(st.floats(0.1, 1.0)) * rtype.max_acceleration
    return SpeedSettings(v, a, d)


@st.composite
def paths(draw: st.DrawFn, rtype: RobotType = EV3, cusps: bool = True, jumps: bool = False) -> Path:
    """Lines, arcs and clothoids within the type's curvature and curvature-rate bounds."""
    k_max = rtype.max_curvature
    s_max = sigma_max(rtype)
    n_phases = draw(st.integers(1, 3)) if cusps else 1
    gear: Gear = draw(st.sampled_from(GEARS))
    pieces: list[PathPiece] = []
    for _ in range(n_phases):
        k = draw(st.floats(-k_max, k_max)) if draw(st.booleans()) else 0.0
        for _ in range(draw(st.integers(1, 4))):
            kind = draw(st.sampled_from(["hold", "clothoid", "clothoid", "jump"] if jumps else ["hold", "clothoid"]))
            if kind == "jump":
                k = draw(st.floats(-k_max, k_max))
                kind = "hold"
            if kind == "hold":
                pieces.append(PathPiece(gear, draw(st.floats(0.02, 2.0)), k, k))
            else:
                k1 = draw(st.floats(-k_max, k_max))
                length = max(abs(k1 - k) / s_max, draw(st.floats(0.02, 1.5)))
                pieces.append(PathPiece(gear, length, k, k1))
                k = k1
        gear = -1 if gear == 1 else 1
    return Path(Pose(0, 0, 0), tuple(pieces))


controls = st.one_of(st.none(), st.text(alphabet="+-_!=", min_size=1, max_size=14))


def _check_limits(path: Path, prof: Profile, rtype: RobotType, skip_jumps: bool = True) -> None:
    """Every sample within the wheel speed, wheel acceleration and path jerk limits."""
    assert prof.t[0] == 0.0 and prof.s[0] == 0.0
    assert prof.s[-1] == path.length
    assert np.all(np.diff(prof.s) >= 0.0)
    assert np.all(prof.v >= 0.0)
    dt = np.diff(prof.t)
    assert np.all(dt <= PROFILE_STEP + 1e-12) and np.all(dt > 0.0)
    half_b = rtype.track_width / 2.0
    smp = path.sample(prof.s)
    k = np.abs(smp.curvature)
    wheel = prof.v * (1.0 + k * half_b)
    assert wheel.max() <= rtype.max_speed * (1 + REL) + ABS
    # Curvature rate at each sample (piece lookup), for the v^2 sigma term of the wheel acceleration.
    sigma = np.zeros_like(prof.s)
    edges = np.cumsum([0.0] + [p.length for p in path.pieces])
    near_jump = np.zeros(prof.s.shape, dtype=bool)
    for i, piece in enumerate(path.pieces):
        if piece.length > 0:
            inside = (prof.s >= edges[i]) & (prof.s <= edges[i + 1])
            sigma[inside] = np.maximum(sigma[inside], abs(piece.k_end - piece.k_start) / piece.length)
        if i > 0 and abs(path.pieces[i - 1].k_end - piece.k_start) > 1e-9:
            near_jump |= np.abs(prof.s - edges[i]) < 0.01
    wheel_acc = np.abs(prof.a) * (1.0 + k * half_b) + prof.v**2 * sigma * half_b
    ok = wheel_acc <= rtype.max_acceleration * (1 + REL) + ABS
    if skip_jumps:
        ok |= near_jump
    assert ok.all(), f"wheel acceleration {wheel_acc[~ok].max()} > {rtype.max_acceleration}"
    jerk = np.abs(np.diff(prof.a)) / dt
    assert jerk.max() <= rtype.max_jerk * (1 + REL) + ABS


@PROPS
@given(paths(), speeds(), controls)
def test_every_sample_within_limits(path: Path, speed: SpeedSettings, control: str | None) -> None:
    res = profile_segment(_segment(control, speed), path, EV3)
    _check_limits(path, res.profile, EV3)
    assert res.profile.end_speed == 0.0


@PROPS
@given(paths(HUMAN), speeds(HUMAN), controls)
def test_limits_hold_for_the_human_type(path: Path, speed: SpeedSettings, control: str | None) -> None:
    _check_limits(path, profile_segment(_segment(control, speed), path, HUMAN).profile, HUMAN)


@PROPS
@given(paths(jumps=True, cusps=False), speeds())
def test_curvature_jumps_while_moving_are_followable(path: Path, speed: SpeedSettings) -> None:
    prof = profile_segment(_segment(None, speed), path, EV3).profile
    edges = np.cumsum([p.length for p in path.pieces])
    for i in range(1, len(path.pieces)):
        before, after = path.pieces[i - 1], path.pieces[i]
        cap = joint_speed_limit(EV3, before.k_end, after.k_start)
        if math.isfinite(cap):
            v_at = float(np.interp(edges[i - 1], prof.s, prof.v))
            assert v_at <= cap + V_TOL


def _jump_load(rtype: RobotType, k0: float, k1: float, v_at: float, accels: FloatArray) -> float:
    """What a curvature jump from k0 to k1 at speed ``v_at`` asks of a wheel within one control
    period, over what the motor gives in one: the wheel speed's step ``v |dk| b/2`` plus the
    profile's own change of it, at most ``T (1 + |k| b/2) max|a|`` for the ``accels`` of the
    periods before and after."""
    half_b = rtype.track_width / 2.0
    step = v_at * abs(k1 - k0) * half_b
    factor = 1.0 + max(abs(k0), abs(k1)) * half_b
    own = CONTROL_PERIOD * factor * float(np.max(np.abs(accels), initial=0.0))
    return (step + own) / (rtype.max_acceleration * CONTROL_PERIOD)


def _exact_time(prof: Profile, s_at: float) -> float:
    """The time the profile passes ``s_at`` (bisection on its exact positions)."""
    lo, hi = 0.0, prof.duration
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        s_mid = float(evaluate_pieces(prof.pieces, prof.v0, np.array([mid]))[0][0])
        lo, hi = (mid, hi) if s_mid < s_at else (lo, mid)
    return 0.5 * (lo + hi)


def _period_accels(prof: Profile, t_at: float) -> FloatArray:
    """The profile's exact acceleration every 0.1 ms from one control period before ``t_at`` to
    one after (within the profile)."""
    t = np.linspace(max(0.0, t_at - CONTROL_PERIOD), min(prof.duration, t_at + CONTROL_PERIOD), 401)
    return evaluate_pieces(prof.pieces, prof.v0, t)[2]


@PROPS
@given(st.sampled_from([EV3, HUMAN]), st.data())
def test_a_curvature_jump_asks_a_wheel_at_most_one_period_of_acceleration(rtype: RobotType, data: st.DataObject) -> None:
    """Where curvature jumps inside a phase, the wheel speed's step and the profile's own change
    of speed in the control periods around it together need at most one period's acceleration:
    the profile holds its speed for a period on both sides (before, it could pass a jump at its
    cap while accelerating, which asked up to twice the motor's acceleration)."""
    path = data.draw(paths(rtype, jumps=True, cusps=False))
    speed = data.draw(speeds(rtype))
    prof = profile_segment(_segment(None, speed), path, rtype).profile
    _assert_every_jump_held(path, prof, rtype)


def _assert_every_jump_held(path: Path, prof: Profile, rtype: RobotType) -> None:
    """At every curvature jump of ``path``, the wheels' step and the period around it ask at most
    the wheel-acceleration limit."""
    edges = np.cumsum([p.length for p in path.pieces])
    for i in range(1, len(path.pieces)):
        k0, k1 = path.pieces[i - 1].k_end, path.pieces[i].k_start
        if abs(k1 - k0) <= 1e-9:
            continue
        t_at = _exact_time(prof, float(edges[i - 1]))
        v_at = float(_exact_speed(prof, np.array([t_at]))[0])
        assert _jump_load(rtype, k0, k1, v_at, _period_accels(prof, t_at)) <= 1.0 + REL


#: Shaped strings for the jump properties: each changes speed between its ends, some dip.
_JUMP_SHAPES = st.text(alphabet="+-_!", min_size=1, max_size=10).filter(lambda c: any(ch in "+-" for ch in c))


@PROPS
@given(st.sampled_from([EV3, HUMAN]), st.data())
def test_a_curvature_jump_in_a_shaped_move_asks_a_wheel_at_most_one_period(rtype: RobotType, data: st.DataObject) -> None:
    """The same for moves shaped by a control string: the ramps and the string's intervals hold
    the speed a control period on both sides of every jump (before, a rise, a ramp or a dip could
    pass a jump at its cap while accelerating: up to 1.56x on the old planner)."""
    path = data.draw(paths(rtype, jumps=True, cusps=False))
    speed = data.draw(speeds(rtype))
    control = data.draw(_JUMP_SHAPES)
    res = profile_segment(_segment(control, speed), path, rtype)
    prof = res.profile
    _check_limits(path, prof, rtype)
    _assert_every_jump_held(path, prof, rtype)


@pytest.mark.parametrize(
    ("control", "pieces", "fraction"),
    [
        # Cases the old planner passed at 1.47x and 1.56x (a dip and a ramp across the jump).
        ("!!!!!-!+-", [(1.039, -1.58), (1.175, -0.58)], 1.0),
        ("++!!_!!!", [(0.414, -0.07), (0.324, 0.0), (1.474, 1.17)], 1.0),
        # A rise across the jump, and a dip that fills its interval (held by slowing the string).
        ("_+-!++", [(0.91, 0.0), (0.227, -2.49), (1.202, 1.48)], 1.0),
        ("_-_!!!__", [(0.687, -1.04), (0.674, 0.0)], 1.0),
    ],
)
@pytest.mark.parametrize("accel", [0.3, 0.6, 1.0])
def test_shaped_moves_hold_at_the_jumps_that_overloaded_a_wheel(
    control: str, pieces: list[tuple[float, float]], fraction: float, accel: float
) -> None:
    """Fixed cases of the property above; the string keeps its equal intervals and its levels."""
    path = Path(Pose(0, 0, 0), tuple(PathPiece(1, length, k, k) for length, k in pieces))
    speed = SpeedSettings(fraction * EV3.max_speed, accel * EV3.max_acceleration, accel * EV3.max_acceleration)
    res = profile_segment(_segment(control, speed), path, EV3)
    prof = res.profile
    _check_limits(path, prof, EV3)
    spans = np.array([t1 - t0 for t0, t1, _ in res.intervals])
    assert np.allclose(spans, prof.duration / len(control), atol=1e-9)
    for i in range(1, len(pieces)):
        t_at = _exact_time(prof, sum(length for length, _ in pieces[:i]))
        v_at = float(_exact_speed(prof, np.array([t_at]))[0])
        assert _jump_load(EV3, pieces[i - 1][1], pieces[i][1], v_at, _period_accels(prof, t_at)) <= 1.0 + REL


@pytest.mark.parametrize("rtype", [EV3, HUMAN], ids=["ev3", "human"])
@pytest.mark.parametrize("control", [None, "+-", "!+_-!"], ids=["unshaped", "shaped", "hard"])
@pytest.mark.parametrize("lead", [0.0005, 0.0022, 0.01, 0.03])
@pytest.mark.parametrize("at_end", [False, True], ids=["after-start", "before-stop"])
def test_a_jump_near_a_standstill_is_held_too(rtype: RobotType, control: str | None, lead: float, at_end: bool) -> None:
    """A jump within one hold's travel of a standstill (a phase's start or end at rest) is held
    at a lower speed, whose shorter stretch clears the standstill (before, the hold was dropped
    and the jump kept only its cap: up to 1.81x on the old planner)."""
    k = rtype.max_curvature
    pieces = [PathPiece(1, lead, 0.0, 0.0), PathPiece(1, 1.0, k, k)]
    if at_end:
        pieces.reverse()
    path = Path(Pose(0, 0, 0), tuple(pieces))
    speed = SpeedSettings(rtype.max_speed, rtype.max_acceleration, rtype.max_acceleration)
    prof = profile_segment(_segment(control, speed), path, rtype).profile
    _check_limits(path, prof, rtype)
    t_at = _exact_time(prof, pieces[0].length)
    v_at = float(_exact_speed(prof, np.array([t_at]))[0])
    assert v_at > 0.0
    assert _jump_load(rtype, pieces[0].k_end, pieces[1].k_start, v_at, _period_accels(prof, t_at)) <= 1.0 + REL


@pytest.mark.parametrize("rtype", [EV3, HUMAN], ids=["ev3", "human"])
@pytest.mark.parametrize("controls", [("=+=", "=-="), ("+_=", "=_-"), ("=!+=", "=+-!")], ids=["rise-fall", "hold", "dips"])
def test_a_shaped_equals_joint_across_a_jump_asks_a_wheel_at_most_one_period(
    rtype: RobotType, controls: tuple[str, str]
) -> None:
    """An ``=`` hand-over between shaped moves across a jump: the end ramp before and the start
    ramp after hold the hand-over speed for a control period (before, shaped moves did not)."""
    pieces = [(1.5, 0.0), (1.5, 1.5)]
    paths_ = [Path(Pose(0, 0, 0), (PathPiece(1, length, k, k),)) for length, k in pieces]
    speed = SpeedSettings(rtype.max_speed, rtype.max_acceleration, rtype.max_acceleration)
    segs = [_segment(c, speed, i) for i, c in enumerate(controls)]
    profs, _ = profile_chain(segs, paths_, rtype, [False] * len(segs))
    before, after = profs
    assert before.end_speed > 0.0
    accels = np.concatenate([_period_accels(before, before.duration), _period_accels(after, 0.0)])
    assert _jump_load(rtype, pieces[0][1], pieces[1][1], before.end_speed, accels) <= 1.0 + REL


@pytest.mark.parametrize("rtype", [EV3, HUMAN], ids=["ev3", "human"])
@pytest.mark.parametrize(
    "pieces",
    [
        [(1.0, 0.0), (1.0, 1.0), (1.0, 0.0)],
        [(0.5, 2.0), (0.5, -2.0), (2.0, 0.0)],
        [(2.0, 0.0), (0.8, 4.0)],
    ],
    ids=["line-arc-line", "s-bend", "into-the-tightest"],
)
def test_an_equals_joint_across_a_jump_asks_a_wheel_at_most_one_period(
    rtype: RobotType, pieces: list[tuple[float, float]]
) -> None:
    """The same at ``=`` hand-overs between exact moves: both sides hold the hand-over speed for
    a control period (the step is at its cap when the joint limits the speed)."""
    paths_ = [Path(Pose(0, 0, 0), (PathPiece(1, length, k, k),)) for length, k in pieces]
    speed = SpeedSettings(rtype.max_speed, rtype.max_acceleration, rtype.max_acceleration)
    segs = [_segment("==", speed, i) for i in range(len(paths_))]
    profs, _ = profile_chain(segs, paths_, rtype, [False] * len(segs))
    for i in range(len(paths_) - 1):
        k0, k1 = pieces[i][1], pieces[i + 1][1]
        before, after = profs[i], profs[i + 1]
        assert before.end_speed > 0.0
        accels = np.concatenate([_period_accels(before, before.duration), _period_accels(after, 0.0)])
        assert _jump_load(rtype, k0, k1, before.end_speed, accels) <= 1.0 + REL


@PROPS
@given(paths(), speeds(), controls)
def test_stops_at_every_cusp(path: Path, speed: SpeedSettings, control: str | None) -> None:
    prof = profile_segment(_segment(control, speed), path, EV3).profile
    for s0, _s1, _g in path.phases()[1:]:
        i = int(np.argmin(np.abs(prof.s - s0)))
        # Within one 5 ms sample of the standstill a jerk-limited start has reached J t^2/2 at most.
        assert prof.v[i] <= EV3.max_jerk * PROFILE_STEP**2


@PROPS
@given(paths(), speeds(), controls)
def test_deterministic(path: Path, speed: SpeedSettings, control: str | None) -> None:
    a = profile_segment(_segment(control, speed), path, EV3).profile
    b = profile_segment(_segment(control, speed), path, EV3).profile
    for x, y in ((a.t, b.t), (a.s, b.s), (a.v, b.v), (a.a, b.a)):
        assert np.array_equal(x, y)


shaped = st.text(alphabet="+-_x!", min_size=1, max_size=12).filter(lambda c: any(ch in "+-" for ch in c[1:-1] or c))


def _exact_speed(prof: Profile, t: FloatArray) -> FloatArray:
    """The profile's exact speed at times ``t`` (from its pieces, not interpolated samples)."""
    return evaluate_pieces(prof.pieces, prof.v0, t)[1]


@PROPS
@given(st.floats(0.3, 8.0), shaped, st.floats(0.3, 1.0))
def test_speed_follows_the_string(length: float, control: str, fraction: float) -> None:
    """The n intervals partition the whole move; between the ramps each follows its character."""
    speed = SpeedSettings(fraction * EV3.std_speed, EV3.std_acceleration, EV3.std_deceleration)
    res = profile_segment(_segment(control, speed), _line(length), EV3)
    prof = res.profile
    plan = parse_control(control)
    assert len(res.intervals) == len(plan.intervals)
    # The intervals are of equal time and cover the whole move, ramps included.
    starts = np.array([t0 for t0, _, _ in res.intervals])
    ends = np.array([t1 for _, t1, _ in res.intervals])
    assert starts[0] == 0.0 and ends[-1] == pytest.approx(prof.duration, abs=1e-9)
    assert np.allclose(starts[1:], ends[:-1], atol=1e-9)
    assert np.allclose(ends - starts, prof.duration / len(plan.intervals), atol=1e-9)
    (_, ramp_end), (stop_begin, _) = res.ramps
    wanted = plan.speeds(speed.max_speed)
    # On a line every level is within the wheel limit: none is clamped.
    assert res.diagnostics == () or res.scale < 1.0
    levels = [u * res.scale for u in wanted]
    # The ramps reach the first level and leave the last one.
    v_ramps = _exact_speed(prof, np.array([ramp_end, stop_begin]))
    assert v_ramps[0] == pytest.approx(levels[0], abs=1e-9)
    assert v_ramps[1] == pytest.approx(levels[-1], abs=1e-9)
    n = len(plan.intervals)
    body = [i for i, (t0, t1, _) in enumerate(res.intervals) if min(t1, stop_begin) > max(t0, ramp_end) + 1e-9]
    for i in body:
        t0, t1, kind = res.intervals[i]
        # Where a ramp covers whole intervals, their change of level is made in the first (last)
        # interval the ramp leaves uncovered.
        first = 0 if i == body[0] else i
        last = n if i == body[-1] else i + 1
        vs = _exact_speed(prof, np.linspace(max(t0, ramp_end), min(t1, stop_begin), 101))
        assert vs[0] == pytest.approx(levels[first], abs=1e-9)
        # Every interval boundary between the ramps is at its level, on any length.
        assert vs[-1] == pytest.approx(levels[last], abs=1e-9)
        if (first, last) == (i, i + 1):
            assert kind != "rise" or levels[last] >= levels[first]
            assert kind != "fall" or levels[last] <= levels[first]
        if kind == "jump" and levels[first] == levels[last]:
            assert vs.min() <= 1e-9  # down to a standstill and back
        elif levels[last] > levels[first]:
            assert np.all(np.diff(vs) >= -1e-12)
        elif levels[last] < levels[first]:
            assert np.all(np.diff(vs) <= 1e-12)
        else:
            assert np.ptp(vs) <= 1e-9


@pytest.mark.parametrize(("control", "short"), [("+_-", 0.5), ("!+-!", 0.5), ("++__++____----", 1.5)])
def test_the_same_string_looks_the_same_on_any_length(control: str, short: float) -> None:
    """Each character's level is reached at the same fraction of the move on a short move and
    on a 6 m one."""
    speed = SpeedSettings(EV3.std_speed, EV3.std_acceleration, EV3.std_deceleration)
    plan = parse_control(control)
    n = len(plan.intervals)
    seen = []
    for length in (short, 6.0):
        res = profile_segment(_segment(control, speed), _line(length), EV3)
        assert res.scale == 1.0
        prof = res.profile
        (_, ramp_end), (stop_begin, _) = res.ramps
        # The start ramp ends inside the first interval and the end ramp begins inside the last.
        assert 0.0 < ramp_end < prof.duration / n < stop_begin
        at = _exact_speed(prof, np.arange(1, n) * prof.duration / n)
        seen.append(at)
        assert at == pytest.approx(plan.speeds(speed.max_speed)[1:-1], abs=1e-9)
    assert seen[0] == pytest.approx(seen[1], abs=1e-9)


@PROPS
@given(paths(), speeds(), controls)
def test_never_faster_than_max_speed(path: Path, speed: SpeedSettings, control: str | None) -> None:
    """maxSpeed is a maximum: no string drives above it, on any path."""
    prof = profile_segment(_segment(control, speed), path, EV3).profile
    assert prof.v.max() <= speed.max_speed * (1 + REL) + ABS
    assert np.all(_exact_speed(prof, np.linspace(0.0, prof.duration, 2001)) <= speed.max_speed * (1 + REL) + ABS)


@PROPS
@given(st.lists(st.tuples(paths(cusps=False), controls, st.floats(0.05, 1.0)), min_size=2, max_size=4))
def test_chains_never_faster_than_max_speed(items: list[tuple[Path, str | None, float]]) -> None:
    """Nor does a hand-over carry a speed into a move above that move's maxSpeed."""
    paths_ = [p for p, _, _ in items]
    segs = [
        _segment(c, SpeedSettings(f * EV3.max_speed, EV3.std_acceleration, EV3.std_deceleration), i)
        for i, (_, c, f) in enumerate(items)
    ]
    profs, _ = profile_chain(segs, paths_, EV3, [False] * len(segs))
    for seg, prof in zip(segs, profs, strict=True):
        assert prof.v.max() <= seg.speed.max_speed * (1 + REL) + ABS


def test_a_hand_over_is_within_both_moves_max_speed() -> None:
    """A slow move handing over to a fast one ends at its own maxSpeed, not the next one's."""
    slow = SpeedSettings(0.5 * EV3.max_speed, EV3.std_acceleration, EV3.std_deceleration)
    fast = SpeedSettings(EV3.max_speed, EV3.std_acceleration, EV3.std_deceleration)
    segs = [_segment("=", slow, 0), _segment("=", fast, 1)]
    profs, _ = profile_chain(segs, [_line(1.0), _line(1.0)], EV3, [False, False])
    assert profs[0].end_speed == pytest.approx(slow.max_speed, rel=1e-9)
    assert profs[0].v.max() <= slow.max_speed * (1 + REL)


def test_the_highest_level_drives_at_max_speed() -> None:
    """maxSpeed(0.1) then "++++": the string climbs to 0.1 m/s (it used to reach 0.244 m/s)."""
    speed = SpeedSettings(0.1, EV3.std_acceleration, EV3.std_deceleration)
    res = profile_segment(_segment("++++", speed), _line(3.0), EV3)
    assert res.profile.v.max() <= 0.1 * (1 + REL)
    assert _exact_speed(res.profile, np.array([res.ramps[-1][0]]))[0] == pytest.approx(0.1, rel=1e-9)
    assert res.diagnostics == ()
    start = _exact_speed(res.profile, np.array([res.ramps[0][1]]))[0]
    assert start == pytest.approx(0.1 / SPEED_STEP**4, rel=1e-9)


def test_asking_more_than_the_robot_can_do_still_warns() -> None:
    """maxSpeed(2) then "++++" through the whole pipeline: a limit warning at the setting's line,
    and the string peaks at what the robot can do."""
    source = (
        'from ccr import *\nscene(width=14, depth=5)\nnille = robot("Nille", color(255, 128, 128))\n'
        'initialPose(nille, -6, 1, east)\nmaxSpeed(2)\nmove(nille, 3, "++++")\n'
    )
    plan = compile_source(source, "show.py").plan
    assert [(d.code, d.src[0].line) for d in plan.diagnostics] == [("limit", 5)]
    assert np.abs(plan.robots[0].samples.v).max() == pytest.approx(EV3.max_speed, rel=1e-3)
    assert np.abs(plan.robots[0].samples.v).max() <= EV3.max_speed * (1 + REL)


@PROPS
@given(
    st.floats(1.0, 8.0),
    st.text(alphabet="+-_", min_size=1, max_size=8).filter(lambda b: "+" in b or "-" in b),
    st.floats(0.5, 1.0),
)
def test_trailing_bang_brakes_at_the_maximum(length: float, body: str, fraction: float) -> None:
    speed = SpeedSettings(fraction * EV3.max_speed, EV3.std_acceleration, EV3.std_deceleration)
    res = profile_segment(_segment(body + "_!", speed), _line(length), EV3)
    prof = res.profile
    t_end = res.ramps[-1][0]
    ramp = prof.t >= t_end
    v_end = float(_exact_speed(prof, np.array([t_end]))[0])
    d_max = EV3.max_acceleration
    if v_end >= d_max**2 / EV3.max_jerk + 0.01:
        # Long enough for the deceleration to reach its bound: a plateau at -max.
        assert prof.a[ramp].min() == pytest.approx(-d_max, rel=1e-9)
    assert prof.a[ramp].min() >= -d_max * (1 + REL)
    # "As late as possible": the braking takes the shortest time a jerk-limited stop can.
    shortest = (
        v_end / d_max + d_max / EV3.max_jerk
        if v_end >= d_max**2 / EV3.max_jerk
        else 2 * math.sqrt(v_end / EV3.max_jerk)
    )
    assert prof.duration - t_end == pytest.approx(shortest, abs=1e-9)


def test_unshaped_straight_is_one_time_optimal_ruckig_move() -> None:
    speed = SpeedSettings(EV3.max_speed, EV3.max_acceleration, EV3.max_acceleration)
    prof = profile_segment(_segment(None, speed), _line(3.0), EV3).profile
    v, a, j = EV3.max_speed, EV3.max_acceleration, EV3.max_jerk
    ramp = v / a + a / j
    assert prof.duration == pytest.approx(ramp + 3.0 / v, rel=1e-9)


def test_bang_string_jumps_eight_times() -> None:
    sp = SpeedSettings(EV3.std_speed, EV3.std_acceleration, EV3.std_deceleration)
    res = profile_segment(_segment("!!!!!!!!!!", sp), _line(4.0), EV3)
    prof = res.profile
    slow = prof.v < 0.01
    stops = np.sum(slow[1:] & ~slow[:-1])
    assert stops == 9  # eight dips and the final stop
    assert prof.a.max() == pytest.approx(EV3.max_acceleration)


def test_too_fast_strings_warn_and_clamp() -> None:
    """On a circle whose wheel limit is below maxSpeed the higher levels are clamped: a warning."""
    sp = SpeedSettings(EV3.max_speed, EV3.std_acceleration, EV3.std_deceleration)
    path = _arc(0.5, 360.0)
    res = profile_segment(_segment("+++++!", sp), path, EV3)
    assert [d.code for d in res.diagnostics] == ["limit"]
    assert res.profile.v.max() <= wheel_speed_limit(EV3, 2.0) * (1 + REL)
    # The same string within the limit says nothing.
    slow = SpeedSettings(wheel_speed_limit(EV3, 2.0), EV3.std_acceleration, EV3.std_deceleration)
    assert profile_segment(_segment("+++++!", slow), path, EV3).diagnostics == ()


def test_short_moves_scale_the_string_down() -> None:
    sp = SpeedSettings(EV3.std_speed, EV3.std_acceleration, EV3.std_deceleration)
    res = profile_segment(_segment("++--", sp), _line(0.1), EV3)
    assert res.scale < 1.0
    assert any("scaled down" in d.message for d in res.diagnostics)
    _check_limits(_line(0.1), res.profile, EV3)


def _chain_case(
    controls_: Sequence[str | None], paths_: Sequence[Path | None], stops: list[bool] | None = None
) -> tuple[list[Profile], list[Diagnostic]]:
    sp = SpeedSettings(EV3.std_speed, EV3.std_acceleration, EV3.std_deceleration)
    segs = [
        _wait(i, 1.0) if p is None else _segment(c, sp, i)
        for i, (c, p) in enumerate(zip(controls_, paths_, strict=True))
    ]
    return profile_chain(segs, paths_, EV3, stops or [False] * len(segs))


def test_reference_equals_chain() -> None:
    """moveTo "=" / circleRight(1, 90) "=" / moveTo "=": no stop at either joint."""
    straight, arc, after = _line(3.0), _arc(1.0, 90.0), _line(2.0)
    profs, notes = _chain_case(["==", "==", "=="], [straight, arc, after])
    assert notes == []
    assert profs[0].end_speed > 0.0 and profs[1].end_speed > 0.0 and profs[2].end_speed == 0.0
    assert profs[1].v[0] == profs[0].end_speed and profs[2].v[0] == profs[1].end_speed
    # The wheel speed step at each curvature jump stays within one control period's acceleration.
    step = profs[0].end_speed * 1.0 * EV3.track_width / 2.0
    assert step <= EV3.max_acceleration * CONTROL_PERIOD * (1 + REL)


def test_tight_joint_slows_the_hand_over() -> None:
    tight = _arc(EV3.min_turn_radius, 90.0)
    profs, _ = _chain_case(["==", "=="], [_line(2.0), tight])
    cap = joint_speed_limit(EV3, 0.0, 1.0 / EV3.min_turn_radius)
    assert 0.0 < profs[0].end_speed <= cap * (1 + REL)


def test_handover_needs_both_ends_and_no_barrier_or_wait() -> None:
    a, b = _line(2.0), _line(2.0)
    assert _chain_case(["==", "__"], [a, b])[0][0].end_speed == 0.0
    assert _chain_case(["==", "=="], [a, b], [True, False])[0][0].end_speed == 0.0
    profs, _ = _chain_case(["==", None, "=="], [a, None, b])
    assert profs[0].end_speed == 0.0 and profs[1].duration == pytest.approx(1.0, abs=PROFILE_STEP)
    # A gear change at the joint is a cusp: stop.
    assert _chain_case(["==", "=="], [a, _line(2.0, -1)])[0][0].end_speed == 0.0


@PROPS
@given(st.lists(st.tuples(paths(cusps=False), controls), min_size=2, max_size=4))
def test_equals_joints_are_above_zero_and_continuous(items: list[tuple[Path, str | None]]) -> None:
    paths_ = [p for p, _ in items]
    ctrls = [c for _, c in items]
    profs, _ = _chain_case(ctrls, paths_)
    for i in range(len(items) - 1):
        linked = (
            parse_control(ctrls[i]).end == "handover"
            and parse_control(ctrls[i + 1]).start == "carry"
            and paths_[i].pieces[-1].gear == paths_[i + 1].pieces[0].gear
        )
        if linked:
            assert profs[i].end_speed > 0.0
            assert profs[i + 1].v[0] == profs[i].end_speed
            cap = joint_speed_limit(EV3, paths_[i].pieces[-1].k_end, paths_[i + 1].pieces[0].k_start)
            assert profs[i].end_speed <= cap * (1 + REL)
        else:
            assert profs[i].end_speed == 0.0
    for path, prof in zip(paths_, profs, strict=True):
        _check_limits(path, prof, EV3)


def test_a_slow_joint_warns_and_suggests_a_move_to() -> None:
    """A jump into the tightest circle caps the hand-over far below the requested speed."""
    tight = _arc(EV3.min_turn_radius, 90.0)
    _, notes = _chain_case(["==", "=="], [_line(2.0), tight])
    assert [d.code for d in notes] == ["limit"]
    assert "moveTo" in notes[0].message and "curvature jumps" in notes[0].message
    # A jump the motor can follow at the requested speed says nothing (see the reference chain).
    assert _chain_case(["==", "=="], [_line(2.0), _arc(1.0, 90.0)])[1] == []


def _sharp_path() -> Path:
    """A straight into the sharpest clothoid and circle the EV3 allows."""
    k = EV3.max_curvature
    return Path(
        Pose(0, 0, 0),
        (PathPiece(1, 1.0, 0.0, 0.0), PathPiece(1, k / sigma_max(EV3), 0.0, k), PathPiece(1, 0.5, k, k)),
    )


def test_each_stretch_accelerates_at_its_own_bound() -> None:
    """The straight start uses the straight's acceleration, not the sharp clothoid's."""
    speed = SpeedSettings(EV3.max_speed, EV3.max_acceleration, EV3.max_acceleration)
    path = _sharp_path()
    prof = profile_segment(_segment(None, speed), path, EV3).profile
    _check_limits(path, prof, EV3)
    on_straight = prof.s < 0.5
    assert prof.a[on_straight].max() == pytest.approx(EV3.max_acceleration, rel=1e-6)


def test_shaped_levels_are_clamped_where_they_are_driven() -> None:
    """A level held on a tight circle is clamped there (a warning), while the string climbs to
    maxSpeed once the robot is on the straight that follows."""
    k = 6.0
    path = Path(
        Pose(0, 0, 0),
        (PathPiece(1, 1.0, k, k), PathPiece(1, k / sigma_max(EV3), k, 0.0), PathPiece(1, 4.0, 0.0, 0.0)),
    )
    sp = SpeedSettings(EV3.max_speed, EV3.std_acceleration, EV3.std_deceleration)
    res = profile_segment(_segment("_-++!", sp), path, EV3)
    _check_limits(path, res.profile, EV3)
    # The first level asks for more than the circle allows.
    assert parse_control("_-++!").speeds(sp.max_speed)[0] > wheel_speed_limit(EV3, k)
    assert res.profile.v.max() == pytest.approx(EV3.max_speed, rel=1e-3)
    assert [d.code for d in res.diagnostics] == ["limit"]
    # The intervals keep their kinds between the ramps: the hold holds, the rises never fall.
    (_, ramp_end), (stop_begin, _) = res.ramps
    for t0, t1, kind in res.intervals:
        w0, w1 = max(t0, ramp_end), min(t1, stop_begin)
        assert w1 > w0
        vs = _exact_speed(res.profile, np.linspace(w0, w1, 101))
        if kind == "rise":
            assert np.all(np.diff(vs) >= -1e-12)
        elif kind == "fall":
            assert np.all(np.diff(vs) <= 1e-12)
        else:
            assert np.ptp(vs) <= 1e-9

