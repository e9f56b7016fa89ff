"""load_plan's fast segment reader against the checked one, and what loading leaves behind."""

from __future__ import annotations

import copy
import gc
import json
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ccr.compile import compile_source
from ccr.schedule import Plan, PlanFileError, load_plan, plan_from_json
from ccr.schedule import load as load_module

SHOW = """from ccr import *
scene(width=6, depth=4)
a = robot('A', color(200, 10, 10))
b = robot('B', color(10, 10, 200))
initialPose(a, -1.5, 1, north)
initialPose(b, 1.5, 1, north)
move(a, 0.4)
circleRight(b, 0.3, 90)
wait(a, 0.5)
moveTo(b, 1.8, 2.4, 0)
synchronize()
moveBacking(a, 0.2)
circleLeft(b, 0.3, 90, "+_-")
"""


@pytest.fixture(scope="module")
def document() -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(compile_source(SHOW, "show.py").plan.dumps())
    return doc


def _checked(doc: object) -> Plan | str:
    """The plan (or the error) of the checked reader alone, every segment read field by field."""
    fast = load_module._Reader.segment
    load_module._Reader.segment = load_module._Reader._segment_checked  # type: ignore[method-assign]
    try:
        return plan_from_json(doc)
    except PlanFileError as exc:
        return str(exc)
    finally:
        load_module._Reader.segment = fast  # type: ignore[method-assign]


def _outcome(doc: object) -> Plan | str:
    try:
        return plan_from_json(doc)
    except PlanFileError as exc:
        return str(exc)


def _same(a: Plan | str, b: Plan | str) -> bool:
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    return a.dumps() == b.dumps() and all(
        ra.segments == rb.segments and ra.decl == rb.decl for ra, rb in zip(a.robots, b.robots, strict=True)
    )


def test_the_fast_reader_reads_what_the_checked_one_reads(document: dict[str, Any]) -> None:
    fast, checked = _outcome(document), _checked(document)
    assert not isinstance(fast, str)
    assert _same(fast, checked)


#: Values a segment's field may be replaced by: what CCR writes (floats, ints) and what it never
#: does (bools, text, non-finite numbers, negatives, nothing, wrong shapes).
odd_values: st.SearchStrategy[Any] = st.one_of(
    st.sampled_from([True, False, None, "1", -1, 0, 1, 2, -0.5, 1e308, [], {}, [1.0, 0.0, 0.0]]),
    st.floats(allow_nan=False, allow_infinity=False),
    st.integers(-3, 3),
)


def _paths(value: Any, at: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every place (key or index path) inside a segment's JSON."""
    out = [at] if at else []
    if isinstance(value, dict):
        for k, v in value.items():
            out += _paths(v, (*at, k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            out += _paths(v, (*at, i))
    return out


# Hypothesis once reported this property as flaky ("the second run stopped drawing earlier"): that
# was its shrinker meeting real failures, a profile piece of 1e308 s that overflowed the sample
# count and a non-object "motion" that crashed the checked reader. Both readers now refuse them.
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data(), replacement=odd_values, delete=st.booleans())
def test_an_unusual_segment_reads_or_fails_as_the_checked_reader_says(
    document: dict[str, Any], data: st.DataObject, replacement: Any, delete: bool
) -> None:
    # Copies only: the module's document and the strategy's constants ([], {}) are shared by every
    # example, and a reader that changed one would change what later examples draw.
    doc = copy.deepcopy(document)
    replacement = copy.deepcopy(replacement)
    robot = doc["robots"][data.draw(st.integers(0, len(doc["robots"]) - 1))]
    segment = robot["segments"][data.draw(st.integers(0, len(robot["segments"]) - 1))]
    places = _paths(segment)
    where = places[data.draw(st.integers(0, len(places) - 1))]
    parent = segment
    for key in where[:-1]:
        parent = parent[key]
    if delete and isinstance(parent, dict):
        del parent[where[-1]]
    else:
        parent[where[-1]] = replacement
    assert _same(_outcome(copy.deepcopy(doc)), _checked(doc))


def test_load_plan_reads_what_plan_from_json_reads_and_leaves_the_collector_as_it_was(
    document: dict[str, Any], tmp_path: Path
) -> None:
    path = tmp_path / "plan.json"
    text = json.dumps(document)
    path.write_text(text, encoding="utf-8")
    kept = copy.deepcopy(document)
    assert gc.isenabled()
    assert _same(load_plan(path), plan_from_json(document))
    assert document == kept  # plan_from_json leaves the caller's document alone
    assert gc.isenabled()
    gc.disable()
    try:
        load_plan(path)
        assert not gc.isenabled()
    finally:
        gc.enable()


def _segment(doc: dict[str, Any]) -> dict[str, Any]:
    segment: dict[str, Any] = doc["robots"][0]["segments"][0]
    return segment


@pytest.mark.parametrize(
    ("change", "says"),
    [
        # Each would have crashed or allocated without bound: an overflowing sample count, a
        # non-object motion handed to dict(), infinite headings, a billion samples.
        pytest.param(lambda d: _segment(d)["motion"]["profile"]["pieces"][1].__setitem__(0, 1e308),
                     "a profile piece's duration of 1e+308", id="endless-piece"),
        pytest.param(lambda d: _segment(d)["motion"]["profile"]["pieces"][1].__setitem__(0, 5.0),
                     "the speed profile lasts", id="profile-longer-than-segment"),
        pytest.param(lambda d: _segment(d).__setitem__("motion", 1.5), "expected an object, not float", id="motion"),
        pytest.param(lambda d: _segment(d)["motion"]["path"]["pieces"][0].__setitem__(3, 1e308),
                     "a path piece's curvature", id="curvature"),
        pytest.param(lambda d: _segment(d)["motion"]["end"].__setitem__("y", 1e308),
                     "a pose coordinate or heading", id="pose"),
        pytest.param(lambda d: d.__setitem__("dt", 1e-9), "samples per robot", id="dt"),
    ],
)
def test_a_plan_no_ccr_writes_is_refused_with_its_place(document: dict[str, Any], change: Any, says: str) -> None:
    doc = copy.deepcopy(document)
    change(doc)
    for read in (_outcome, _checked):
        outcome = read(copy.deepcopy(doc))
        assert isinstance(outcome, str) and says in outcome, outcome
        assert "recompile" in outcome
