"""Every robot type that compiles produces a plan ``plan.schema.json`` accepts (a property).

Hypothesis draws a calibration file (the technician's JSON, the route the NaN crash came by) with
every field either in its documented range, at a boundary, just outside it, or of a wrong kind
(NaN, infinity, a huge number, a bool, text, null).  The invariant: the compile either stops with
a located error that is the user's (``script-error`` or ``limit``, never ``internal-error``), or
its plan passes the schema.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ccr.compile import compile_file
from ccr.diagnostics import CCRError
from ccr.ir.robot_types import FOOTPRINT_RANGES, NUMBER_RANGES

jsonschema = pytest.importorskip("jsonschema")

SCHEMA = json.loads((Path(__file__).resolve().parents[2] / "ccr" / "schemas" / "plan.schema.json").read_text("utf-8"))
VALIDATOR = jsonschema.Draft202012Validator(SCHEMA)

SHOW = """\
from ccr import *
scene(width=10, depth=5)
t = loadRobotType("type.json")
r = robot("R", t, color(1, 2, 3))
initialPose(r, 0, 1, north)
move(r, 0.5)
circleRight(r, 1.5, 30)
wait(r, 0.2)
"""

WRONG_KINDS: list[Any] = [True, "fast", None, [], {}, 10**400, 1e308]


def _number_in(bounds: tuple[float, float, str]) -> st.SearchStrategy[Any]:
    """Mostly inside the range (so that many types compile), sometimes at or past an edge or wrong."""
    low, high, _ = bounds
    inside = st.floats(min_value=low, max_value=high, allow_nan=False, allow_infinity=False)
    edges = st.sampled_from([low, high, low * 0.999 if low > 0 else low - 1, high * 1.001 + 1e-9, -high, 0])
    wrong = st.sampled_from(WRONG_KINDS)
    return st.integers(0, 11).flatmap(lambda k: wrong if k == 0 else edges if k == 1 else inside)


@st.composite
def calibration(draw: st.DrawFn) -> dict[str, Any]:
    """Some fields of a robot type file, each possibly wrong."""
    chosen = draw(st.sets(st.sampled_from(sorted(NUMBER_RANGES)), max_size=3))
    data: dict[str, Any] = {name: draw(_number_in(NUMBER_RANGES[name])) for name in sorted(chosen)}
    if draw(st.booleans()):
        data["footprint"] = {key: draw(_number_in(bounds)) for key, bounds in FOOTPRINT_RANGES.items()}
    if draw(st.integers(0, 3)) == 0:
        data["drift"] = draw(st.one_of(st.none(), st.floats(-0.5, 1.5, allow_nan=False), st.sampled_from(WRONG_KINDS)))
    if draw(st.integers(0, 3)) == 0:
        data["simulated_only"] = draw(st.one_of(st.booleans(), st.sampled_from(["yes", 1, None])))
    if draw(st.integers(0, 3)) == 0:
        data["name"] = draw(st.one_of(st.text(max_size=12), st.sampled_from([5, None, "a\nb"])))
    return data


def _write_json(path: Path, data: dict[str, Any]) -> None:
    # allow_nan: the file may say NaN / Infinity as a careless tool would; 10**400 is written as digits.
    path.write_text(json.dumps(data, allow_nan=True), encoding="utf-8")


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(calibration())
def test_a_robot_type_that_compiles_makes_a_schema_valid_plan(data: dict[str, Any]) -> None:
    with tempfile.TemporaryDirectory() as folder:
        _write_json(Path(folder) / "type.json", data)
        (Path(folder) / "show.py").write_text(SHOW, encoding="utf-8")
        try:
            plan = compile_file(Path(folder) / "show.py").plan
        except CCRError as exc:
            codes = {d.code for d in exc.diagnostics}
            assert "internal-error" not in codes, exc
            assert codes <= {"script-error", "limit", "path"}, exc
            assert all(d.src for d in exc.diagnostics), exc
            return
    errors = [f"{'/'.join(map(str, e.absolute_path))}: {e.message[:160]}" for e in VALIDATOR.iter_errors(
        json.loads(plan.dumps())
    )]
    assert not errors, (data, errors)


@pytest.mark.parametrize(
    "data",
    [
        {"name": 5},
        {"drift": -1},
        {"simulated_only": "yes"},
        {"max_wheel_speed": True},
        {"footprint": {"length": float("nan"), "width": 0.2}},
    ],
    ids=["name-5", "drift-minus-1", "simulated-only-yes", "max-wheel-speed-true", "footprint-nan"],
)
def test_the_reported_schema_breakers_are_refused(data: dict[str, Any], tmp_path: Path) -> None:
    _write_json(tmp_path / "type.json", data)
    (tmp_path / "show.py").write_text(SHOW, encoding="utf-8")
    with pytest.raises(CCRError) as info:
        compile_file(tmp_path / "show.py")
    (diag,) = info.value.diagnostics
    assert diag.code == "script-error" and diag.src and diag.src[0].line == 3, diag.format()


def _edge_cases() -> list[Any]:
    """Each range's two ends, one field at a time, plus the fastest and the hardest-accelerating types."""
    cases: list[Any] = []
    for name, (low, high, _) in NUMBER_RANGES.items():
        cases += [pytest.param({name: low}, id=f"{name}-low"), pytest.param({name: high}, id=f"{name}-high")]
    for key, (low, high, _) in FOOTPRINT_RANGES.items():
        for end, value in (("low", low), ("high", high)):
            footprint = {"length": 0.3, "width": 0.2, "offset": 0.0, key: value}
            cases.append(pytest.param({"footprint": footprint}, id=f"footprint-{key}-{end}"))
    cases.append(pytest.param({"max_wheel_speed": 20000, "wheel_diameter": 2, "std_speed": 100}, id="fastest"))
    cases.append(
        pytest.param(
            {"max_wheel_acceleration": 200000, "wheel_diameter": 2, "max_jerk": 1000, "std_acceleration": 100},
            id="hardest",
        )
    )
    return cases


@pytest.mark.slow  # 26 compiles with verification: minutes on a loaded machine
@pytest.mark.parametrize("data", _edge_cases())
def test_range_edges_compile_and_verify_or_are_refused(data: dict[str, Any], tmp_path: Path) -> None:
    """The ends of every documented range reach the fits, Ruckig and python-fcl (at the widest
    clearance) and come back: a schema-valid plan and a verdict, or a located refusal."""
    from ccr.verify import verify

    _write_json(tmp_path / "type.json", data)
    (tmp_path / "show.py").write_text(
        SHOW + "moveTo(r, 1, 3, east)\nq = robot('Q')\ninitialPose(q, 2, 1, north)\nmove(q, 1)\n", encoding="utf-8"
    )
    try:
        plan = compile_file(tmp_path / "show.py").plan
    except CCRError as exc:
        assert {d.code for d in exc.diagnostics} <= {"script-error", "limit", "path"}, exc
        assert all(d.src for d in exc.diagnostics), exc
        return
    assert not list(VALIDATOR.iter_errors(json.loads(plan.dumps())))
    report = verify(plan, clearance=10.0)
    assert report.diagnostics  # at ten metres of clearance the two robots always collide
