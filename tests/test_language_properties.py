"""Invariants of CCRScript over random scripts (issue 2): the language and the physics."""

from __future__ import annotations

import math
import os
import pathlib
import random
from typing import Any

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ccr.compile import compile_source
from ccr.diagnostics import CCRError
from ccr.frontend import run_source
from ccr.schedule import Plan

HEADER = "from ccr import *\nscene(width=10, depth=5)\n"
ROBOTS = ["A", "B", "C"]
START = {"A": (-3.0, 1.0, 0.0), "B": (0.0, 1.0, 0.0), "C": (3.0, 1.0, 0.0)}

# One instruction of one robot, as source text with {r} for the robot variable.
instruction = st.one_of(
    st.builds(lambda d: f"move({{r}}, {d:.3f})", st.floats(0.0, 1.5)),
    st.builds(lambda d: f"moveBacking({{r}}, {d:.3f})", st.floats(0.0, 1.0)),
    st.builds(
        lambda kind, r, a: f"{kind}({{r}}, {r:.3f}, {a:.1f})",
        st.sampled_from(["circleLeft", "circleRight", "circleLeftBacking", "circleRightBacking"]),
        st.floats(0.3, 1.5),
        st.floats(0.0, 400.0),
    ),
    st.builds(lambda t: f"wait({{r}}, {t:.2f})", st.floats(0.0, 2.0)),
    st.builds(
        lambda dx, dy, h: f"moveTo({{r}}, {{x}} + {dx:.2f}, {{y}} + {dy:.2f}, {h:.0f})",
        st.floats(-1.0, 1.0),
        st.floats(0.5, 2.0),
        st.sampled_from([0.0, 45.0, 90.0, 270.0]),
    ),
)

# The same with an optional control string, for the properties that concern speed shaping.
CONTROLS = ["", ', "="', ', "++--"', ', "!"', ', "+="', ', "=-"', ', "!__!"', ', "=+++"']
shaped_instruction = st.one_of(
    st.builds(lambda d, c: f"move({{r}}, {d:.3f}{c})", st.floats(0.05, 1.5), st.sampled_from(CONTROLS)),
    st.builds(
        lambda kind, r, a, c: f"{kind}({{r}}, {r:.3f}, {a:.1f}{c})",
        st.sampled_from(["circleLeft", "circleRight"]),
        st.floats(0.25, 1.5),
        st.floats(5.0, 400.0),
        st.sampled_from(CONTROLS),
    ),
    st.builds(
        lambda dx, dy, h, c: f"moveTo({{r}}, {{x}} + {dx:.2f}, {{y}} + {dy:.2f}, {h:.0f}{c})",
        st.floats(-1.0, 1.0),
        st.floats(0.5, 2.0),
        st.sampled_from([0.0, 45.0, 90.0, 270.0]),
        st.sampled_from(CONTROLS),
    ),
)
shaped_show = st.lists(
    st.fixed_dictionaries({r: st.lists(shaped_instruction, max_size=4) for r in ROBOTS[:2]}),
    min_size=1,
    max_size=2,
)

# A show: phases separated by synchronize(); per phase, per robot, a list of instructions.
# Each phase ends with a barrier over all three robots ("") or over a pair ("A,B" ...).
show = st.lists(
    st.fixed_dictionaries(
        {
            **{r: st.lists(instruction, max_size=3) for r in ROBOTS},
            "sync": st.sampled_from(["", "A,B", "B,C", "A,C"]),
        }
    ),
    min_size=1,
    max_size=3,
)


def render(phases: list[dict[str, Any]], order_seed: int | None) -> str:
    """Script text; with a seed, each phase's instructions are randomly interleaved."""
    rng = random.Random(order_seed)
    lines = [HEADER]
    robots = [r for r in phases[0] if r in ROBOTS]
    for r in robots:
        x, y, h = START[r]
        lines.append(f'{r.lower()} = robot("{r}", color(100, 100, 100))\ninitialPose({r.lower()}, {x}, {y}, {h})\n')
    for phase in phases:
        queues = {r: [i.format(r=r.lower(), x=START[r][0], y=START[r][1]) for i in phase[r]] for r in robots}
        if order_seed is None:
            order = [r for r in robots for _ in queues[r]]
        else:
            order = [r for r in robots for _ in queues[r]]
            rng.shuffle(order)
        for r in order:
            lines.append(queues[r].pop(0) + "\n")
        members = [m.lower() for m in str(phase.get("sync", "")).split(",") if m]
        lines.append(f"synchronize({', '.join(members)})\n")
    return "".join(lines)


def without_src(doc: object) -> object:
    """The plan document with script locations removed (they move when lines are reordered)."""
    if isinstance(doc, dict):
        return {k: without_src(v) for k, v in doc.items() if k != "src"}
    if isinstance(doc, list):
        return [without_src(v) for v in doc]
    return doc


def compiled(text: str) -> Plan:
    return compile_source(text, "show.py").plan


#: Examples per property; CCR_EXAMPLES=200 for a thorough run before a release.
EXAMPLES = int(os.environ.get("CCR_EXAMPLES", "8"))
SLOW_OK = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SLOW_OK
@given(phases=show, seed=st.integers(0, 2**16))
def test_interleaving_between_barriers_does_not_change_the_plan(phases: list[dict[str, Any]], seed: int) -> None:
    grouped = compiled(render(phases, None))
    shuffled = compiled(render(phases, seed))
    assert without_src(grouped.to_json()) == without_src(shuffled.to_json())


@SLOW_OK
@given(phases=show)
def test_sampled_end_poses_are_exact(phases: list[dict[str, Any]]) -> None:
    plan = compiled(render(phases, None))
    for rp in plan.robots:
        for ps in rp.segments:
            if ps.motion.path is None:
                continue
            end = rp.state_at(np.array([ps.t_start + ps.motion.duration]))
            exact = ps.segment.end_pose
            assert math.hypot(end.x[0] - exact.x, end.y[0] - exact.y) <= 1e-3, ps.segment
            dh = (end.heading[0] - exact.heading + 180.0) % 360.0 - 180.0
            assert abs(dh) <= 0.1, ps.segment


@SLOW_OK
@given(phases=show)
def test_physics_limits_hold_at_every_sample(phases: list[dict[str, Any]]) -> None:
    plan = compiled(render(phases, None))
    for rp in plan.robots:
        rtype = rp.decl.type
        s = rp.samples
        tol = 1e-6
        assert np.all(np.abs(s.wheel_left) <= rtype.max_wheel_speed * (1 + tol) + 1e-9)
        assert np.all(np.abs(s.wheel_right) <= rtype.max_wheel_speed * (1 + tol) + 1e-9)
        step = np.hypot(np.diff(s.x), np.diff(s.y))
        assert np.all(step <= rtype.max_speed * plan.dt * (1 + 1e-6) + 1e-9)
        for wheel in (s.wheel_left, s.wheel_right):
            accel = np.abs(np.diff(wheel)) / plan.dt
            # Finite differences of a jerk-limited profile may exceed the bound by at most jerk*dt.
            slack = rtype.max_jerk * plan.dt * rtype.wheel_deg_per_metre()
            assert np.all(accel <= rtype.max_wheel_acceleration * 1.02 + slack), float(accel.max())


@SLOW_OK
@given(phases=show)
def test_barriers_release_at_the_latest_arrival_and_waiters_hold_still(phases: list[dict[str, Any]]) -> None:
    plan = compiled(render(phases, None))
    for pb in plan.barriers:
        assert pb.t == max(t for _, t in pb.arrivals)
        for name, arrival in pb.arrivals:
            rp = plan.robot(name)
            if pb.t - arrival < 0.05:
                continue
            times = np.linspace(arrival, pb.t, 7)
            state = rp.state_at(times)
            assert np.ptp(state.x) < 1e-9 and np.ptp(state.y) < 1e-9
            assert np.all(np.abs(state.v) <= 1e-9)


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


@settings(max_examples=150, deadline=None)
@given(calls=st.lists(st.tuples(vocabulary, st.lists(garbage, max_size=6)), min_size=1, max_size=4))
def test_garbage_arguments_never_escape_as_a_traceback(calls: list[tuple[str, list[object]]]) -> None:
    body = 'a = robot("A", color(1,2,3))\ninitialPose(a, 0, 1, north)\n'
    body += "".join(f"{name}({', '.join(_literal(v) for v in args)})\n" for name, args in calls)
    try:
        script = run_source(HEADER + body, "show.py")
    except CCRError as exc:
        assert all(d.code == "script-error" for d in exc.diagnostics), exc
        assert all(d.src and d.src[0].file == "show.py" for d in exc.diagnostics), exc
        return
    try:
        compile_source(HEADER + body, "show.py")
    except CCRError as exc:
        assert all(d.code != "internal-error" for d in exc.diagnostics), exc
    assert script is not None


@SLOW_OK
@given(phases=show)
def test_the_same_script_compiles_to_the_same_plan_twice(phases: list[dict[str, Any]]) -> None:
    text = render(phases, None)
    assert compiled(text).dumps() == compiled(text).dumps()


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


@SLOW_OK
@given(phases=shaped_show)
def test_the_verifier_never_rejects_what_the_compiler_plans(phases: list[dict[str, Any]]) -> None:
    """Compiled plans stay within the robot's limits as the limit checker measures them."""
    from ccr.verify.limits import check_limits

    plan = compiled(render(phases, None))
    assert check_limits(plan) == [], [d.format() for d in check_limits(plan)]
