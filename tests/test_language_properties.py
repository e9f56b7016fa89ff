"""Invariants of CCRScript over random scripts covering the whole language (tests/scripts_gen.py).

- a script either compiles or fails with a located error (never an internal error);
- compiled plans obey the physics: wheel speeds and accelerations within the robot type, exact end
  poses, samples uniform at ``dt`` over the whole show, barriers released at the latest arrival;
- interleaving robots' instructions between barriers does not change the plan;
- compiling twice gives the same plan.

Example counts scale with the Hypothesis profile (tests/conftest.py): ``--hypothesis-profile=thorough``
runs ten times as many.
"""

from __future__ import annotations

import math
import pathlib

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ccr.compile import compile_script, compile_source
from ccr.defaults import CONTROL_PERIOD
from ccr.diagnostics import CCRError
from ccr.frontend import run_source
from ccr.optimize.paths import END_TOL_POS
from ccr.schedule import Plan
from ccr.verify.limits import check_limits
from tests.scripts_gen import HEADER, Show, examples, render, shows

#: Codes a script may fail with: the frontend's refusals and what the robot cannot drive.
SCRIPT_FAULTS = {"script-error", "limit"}


def without_src(doc: object) -> object:
    """The plan document with script locations removed (they move when lines are reordered).

    Diagnostics are listed by line, so reordering lines reorders them: compared as a set.
    """
    if isinstance(doc, dict):
        out = {k: without_src(v) for k, v in doc.items() if k != "src"}
        diagnostics = out.get("diagnostics")
        if isinstance(diagnostics, list):
            out["diagnostics"] = sorted(diagnostics, key=repr)
        return out
    if isinstance(doc, list):
        return [without_src(v) for v in doc]
    return doc


def compiled(text: str) -> Plan:
    return compile_source(text, "show.py").plan


def assert_located(exc: CCRError, text: str) -> None:
    """Every error of ``exc`` is a script fault at a line of ``text`` (in show.py), never CCR's own."""
    n_lines = text.count("\n")
    errors = [d for d in exc.diagnostics if d.severity == "error"]
    assert errors, exc
    for d in errors:
        assert d.code in SCRIPT_FAULTS, d.format()
        assert d.src, d.format()
        assert all(loc.file == "show.py" and 1 <= loc.line <= n_lines for loc in d.src), d.format()


def compile_or_locate(text: str) -> Plan | None:
    """The plan of ``text``, or ``None`` after checking that its failure is located."""
    try:
        return compiled(text)
    except CCRError as exc:
        assert_located(exc, text)
        return None


def assert_physical(plan: Plan) -> None:
    """The plan's samples are uniform and within each robot's limits; end poses and barriers exact."""
    n = math.floor(plan.duration / plan.dt + 1e-9) + 1
    for rp in plan.robots:
        rtype, s = rp.decl.type, rp.samples
        assert all(len(getattr(s, k)) == len(s.t) for k in ("x", "y", "heading", "v", "wheel_left", "wheel_right"))
        assert len(s.t) >= n and s.t[0] == 0.0, (len(s.t), n)
        np.testing.assert_allclose(np.diff(s.t), plan.dt, rtol=0, atol=1e-9)
        assert s.t[-1] >= plan.duration - 1e-9
        limit = rtype.max_wheel_speed * (1 + 1e-6) + 1e-9
        assert np.all(np.abs(s.wheel_left) <= limit) and np.all(np.abs(s.wheel_right) <= limit)
        step = np.hypot(np.diff(s.x), np.diff(s.y))
        assert np.all(step <= rtype.max_speed * plan.dt * (1 + 1e-6) + 1e-9)
        # Finite differences of a jerk-limited profile may exceed the bound by at most jerk*dt.
        slack = rtype.max_jerk * plan.dt * rtype.wheel_deg_per_metre()
        # A curvature jump (a human's Dubins word, a ``=`` joint) steps the wheels by at most one
        # control period of acceleration (optimize.limits.joint_speed_limit), and the profile
        # holds its speed for a period on both sides of it (optimize.optimal, "Holds"), so a
        # sample step across a jump (dt is the control period) is within the motor's bound too.
        # An ``=`` joint of a shaped move holds no speed, but its ramps start (end) there at zero
        # acceleration, which jerk*dt covers. The 2 % is the existing margin of every step.
        assert plan.dt == CONTROL_PERIOD
        bound = rtype.max_wheel_acceleration * 1.02 + slack
        for wheel in (s.wheel_left, s.wheel_right):
            accel = np.abs(np.diff(wheel)) / plan.dt
            assert np.all(accel <= bound), float(accel.max())
        for ps in rp.segments:
            if ps.motion.path is None:
                continue
            end = rp.state_at(np.array([ps.t_start + ps.motion.duration, ps.t_end]))
            exact = ps.segment.end_pose
            assert np.all(np.hypot(end.x - exact.x, end.y - exact.y) <= 1e-3), ps.segment
            dh = (end.heading - exact.heading + 180.0) % 360.0 - 180.0
            assert np.all(np.abs(dh) <= 0.1), ps.segment
    for pb in plan.barriers:
        assert pb.t == max(t for _, t in pb.arrivals)
        for name, arrival in pb.arrivals:
            if pb.t - arrival < 0.05:
                continue
            # Standing still from the arrival to just before the release. At the release the
            # next move starts at its exact pose, which the path before reached within the fit's
            # end tolerance (END_TOL_POS), so the release instant itself is checked against that.
            times = np.linspace(arrival, pb.t, 7)
            state = plan.robot(name).state_at(times[:-1])
            assert np.ptp(state.x) < 1e-9 and np.ptp(state.y) < 1e-9
            assert np.all(np.abs(state.v) <= 1e-9)
            release = plan.robot(name).state_at(times[-1:])
            assert np.hypot(release.x[0] - state.x[0], release.y[0] - state.y[0]) <= END_TOL_POS
    assert check_limits(plan) == [], [d.format() for d in check_limits(plan)]


def compiling(n: int) -> settings:
    """Settings of a property that compiles scripts: ``n`` examples at the default profile."""
    return settings(max_examples=examples(n), deadline=None, suppress_health_check=[HealthCheck.too_slow])


@compiling(50)
@given(show=shows())
def test_a_show_compiles_to_a_physical_plan_or_fails_at_its_line(show: Show) -> None:
    plan = compile_or_locate(render(show))
    if plan is not None:
        assert [rp.name for rp in plan.robots] == [r.name for r in show.robots]
        assert_physical(plan)


@compiling(20)
@given(show=shows(), seed=st.integers(0, 2**16))
def test_interleaving_does_not_change_the_plan_and_compiling_is_deterministic(show: Show, seed: int) -> None:
    text = render(show)
    plan = compile_or_locate(text)
    shuffled = compile_or_locate(render(show, seed))
    if plan is None:
        assert shuffled is None  # the same fault, wherever its line went
        return
    assert shuffled is not None
    assert without_src(shuffled.to_json()) == without_src(plan.to_json())
    assert compiled(text).dumps() == plan.dumps()


def test_circles_and_there_and_back_return_to_start() -> None:
    plan = compiled(
        HEADER
        + 'a = robot("A", color(1,2,3))\ninitialPose(a, 0, 2, north)\n'
        "circleRight(a, 1, 720)\nmove(a, 1)\nmoveBacking(a, 1)\ncircleLeftBacking(a, 0.5, 360)\n"
    )
    rp = plan.robot("A")
    end = rp.state_at(np.array([plan.duration]))
    assert math.hypot(end.x[0] - 0.0, end.y[0] - 2.0) < 1e-3
    assert abs((end.heading[0] + 180) % 360 - 180) < 0.1


garbage = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-10**6, 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=5),
    st.lists(st.integers(), max_size=2),
    st.sampled_from(["a", "north", "hsw", "color(1,2,3)", "pose(0,1,north)", "smart", "max", "std"]),
)
vocabulary = st.sampled_from(
    [
        "moveTo", "moveToBacking", "move", "moveBacking", "circleLeft", "circleRight",
        "circleLeftBacking", "circleRightBacking", "wait", "synchronize", "maxSpeed",
        "acceleration", "deceleration", "initialPose", "robot", "color", "pose", "forbiddenArea",
        "referencePoint", "grid", "scene",
    ]
)


def _literal(value: object) -> str:
    if isinstance(value, str) and value in {"a", "north", "hsw", "color(1,2,3)", "pose(0,1,north)", "smart", "max", "std"}:
        return value
    if isinstance(value, float) and not math.isfinite(value):
        return f"float('{value}')"
    return repr(value)


@settings(max_examples=examples(150), deadline=None)
@given(calls=st.lists(st.tuples(vocabulary, st.lists(garbage, max_size=6)), min_size=1, max_size=4))
def test_garbage_arguments_never_escape_as_a_traceback(calls: list[tuple[str, list[object]]]) -> None:
    """Wrong values anywhere are refused at their line, by the frontend or the compiler."""
    body = 'a = robot("A", color(1,2,3))\ninitialPose(a, 0, 1, north)\n'
    body += "".join(f"{name}({', '.join(_literal(v) for v in args)})\n" for name, args in calls)
    text = HEADER + body
    try:
        script = run_source(text, "show.py")
    except CCRError as exc:
        assert all(d.code == "script-error" for d in exc.diagnostics), exc
        assert_located(exc, text)
        return
    try:
        plan = compile_script(script).plan
    except CCRError as exc:
        assert_located(exc, text)
        return
    assert "A" in [rp.name for rp in plan.robots]
    assert_physical(plan)


def test_a_cached_recompile_gives_the_same_plan(tmp_path: pathlib.Path) -> None:
    from ccr.compile import compile_file

    script = tmp_path / "show.py"
    script.write_text(
        HEADER
        + 'a = robot("A", color(1,2,3))\ninitialPose(a, -2, 1, north)\n'
        "moveTo(a, 1, 3, east)\nmoveTo(a, -1, 1, west, smart)\nmoveToBacking(a, 2, 2, north)\n"
    )
    cache = tmp_path / "cache"
    cold = compile_file(script, cache_dir=cache).plan.dumps()
    warm = compile_file(script, cache_dir=cache).plan.dumps()
    assert cold == warm
    assert any(cache.rglob("*.json")), "the cache stored nothing"
