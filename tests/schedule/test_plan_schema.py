"""Every example's plan obeys ``ccr/schemas/plan.schema.json`` and the sampling rules of the contract.

The schema cannot say "all sample arrays have the same length" or "t is uniform at dt"; those
parts of ``docs/plan-format.md`` are checked here by hand.
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

jsonschema = pytest.importorskip("jsonschema")

from ccr.compile import compile_file  # noqa: E402
from ccr.schedule import PLAN_VERSION  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SCHEMA_PATH = ROOT / "ccr" / "schemas" / "plan.schema.json"
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))
#: Every script whose plan must validate: the examples and the golden test's show.
SCRIPTS = [*EXAMPLES, ROOT / "tests" / "schedule" / "golden" / "tiny_show.py"]
SAMPLE_KEYS = ("t", "x", "y", "heading", "v", "omega", "curvature", "wheel_left", "wheel_right")


@pytest.fixture(scope="module")
def validator() -> Any:
    schema = json.loads(SCHEMA_PATH.read_text(encoding="utf-8"))
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


# Compiling is the slow part (path fits); each example is compiled once per module and shared.
_PLANS: dict[Path, dict[str, Any]] = {}


def plan_of(path: Path) -> dict[str, Any]:
    if path not in _PLANS:
        plan = compile_file(path).plan
        # Round-trip through the text writer: outside tools read dumps(), not the dict.
        _PLANS[path] = json.loads(plan.dumps())
    return _PLANS[path]


def _errors(validator: Any, doc: dict[str, Any]) -> list[str]:
    return [
        f"{'/'.join(map(str, e.absolute_path))}: {e.message[:200]}"
        for e in sorted(validator.iter_errors(doc), key=lambda e: list(map(str, e.absolute_path)))
    ]


def test_there_are_examples() -> None:
    assert len(EXAMPLES) >= 5, EXAMPLES


@pytest.mark.parametrize("example", SCRIPTS, ids=lambda p: p.stem)
def test_example_plan_validates(example: Path, validator: Any) -> None:
    doc = plan_of(example)
    errors = _errors(validator, doc)
    assert not errors, "\n".join(errors[:20])
    assert doc["version"] == PLAN_VERSION


@pytest.mark.parametrize("example", SCRIPTS, ids=lambda p: p.stem)
def test_example_samples_are_uniform_and_complete(example: Path) -> None:
    doc = plan_of(example)
    dt, duration = doc["dt"], doc["duration"]
    lengths = set()
    for robot in doc["robots"]:
        samples = robot["samples"]
        per_array = {key: len(samples[key]) for key in SAMPLE_KEYS}
        assert len(set(per_array.values())) == 1, f"{robot['name']}: unequal sample arrays {per_array}"
        lengths.add(per_array["t"])
        t = np.asarray(samples["t"])
        assert t[0] == 0.0
        # Times are rounded to 1e-6 in the file; the grid itself is exact multiples of dt.
        np.testing.assert_allclose(np.diff(t), dt, atol=2e-6)
        np.testing.assert_allclose(t, np.arange(t.size) * dt, atol=1e-6)
        assert t[-1] >= duration - dt - 1e-9, (t[-1], duration)
        assert t[-1] < duration + dt + 1e-9, (t[-1], duration)
    assert len(lengths) == 1, f"robots have different sample counts: {lengths}"


@pytest.mark.parametrize("example", SCRIPTS, ids=lambda p: p.stem)
def test_example_segments_are_ordered_and_stand_still_between(example: Path) -> None:
    doc = plan_of(example)
    for robot in doc["robots"]:
        samples = robot["samples"]
        t = np.asarray(samples["t"])
        v = np.asarray(samples["v"])
        previous_end = 0.0
        for seg in robot["segments"]:
            assert seg["t_start"] >= previous_end - 1e-6, seg
            assert seg["t_end"] >= seg["t_start"], seg
            # Strictly inside a gap between segments (waiting at a barrier) the robot holds still.
            gap = (t > previous_end + 1e-6) & (t < seg["t_start"] - 1e-6)
            assert np.all(v[gap] == 0.0), f"{robot['name']} moves while waiting before {seg['kind']}"
            if seg["kind"] == "wait":
                inside = (t > seg["t_start"] + 1e-6) & (t < seg["t_end"] - 1e-6)
                assert np.all(v[inside] == 0.0)
            previous_end = seg["t_end"]
        after = t > previous_end + 1e-6
        assert np.all(v[after] == 0.0), f"{robot['name']} moves after its last segment"


@pytest.mark.parametrize("example", SCRIPTS, ids=lambda p: p.stem)
def test_example_kinematics_agree(example: Path) -> None:
    """omega and the wheel speeds follow from v and curvature as plan-format.md says."""
    doc = plan_of(example)
    for robot in doc["robots"]:
        s = {key: np.asarray(robot["samples"][key]) for key in SAMPLE_KEYS}
        rtype = robot["type"]
        per_m = 360.0 / (math.pi * rtype["wheel_diameter"])
        half = rtype["track_width"] / 2.0
        # Tolerances cover the file's rounding of v and curvature (1e-6) times the largest factors.
        np.testing.assert_allclose(s["omega"], np.degrees(s["v"] * s["curvature"]), atol=2e-3)
        np.testing.assert_allclose(s["wheel_left"], s["v"] * (1 + s["curvature"] * half) * per_m, atol=2e-2)
        np.testing.assert_allclose(s["wheel_right"], s["v"] * (1 - s["curvature"] * half) * per_m, atol=2e-2)


def test_schema_is_not_vacuous(validator: Any) -> None:
    """Mutations that break the contract are rejected (the schema constrains what it says)."""
    good = plan_of(EXAMPLES[0])
    assert not _errors(validator, good)
    mutations: dict[str, Callable[[dict[str, Any]], object]] = {
        "wrong format": lambda d: d.__setitem__("format", "other"),
        "future version": lambda d: d.__setitem__("version", 2),
        "unknown key": lambda d: d.__setitem__("extra", 1),
        "missing robots": lambda d: d.pop("robots"),
        "heading 360": lambda d: d["robots"][0]["samples"]["heading"].__setitem__(0, 360.0),
        "missing wheel_left": lambda d: d["robots"][0]["samples"].pop("wheel_left"),
        "bad kind": lambda d: d["robots"][0]["segments"][0].__setitem__("kind", "teleport"),
        "bad colour": lambda d: d["robots"][0].__setitem__("color", [256, 0, 0]),
        "negative dt": lambda d: d.__setitem__("dt", -0.02),
        "src without line": lambda d: d["robots"][0]["segments"][0].__setitem__("src", {"file": "x.py"}),
    }
    for name, mutate in mutations.items():
        doc = copy.deepcopy(good)
        mutate(doc)
        assert _errors(validator, doc), f"schema accepts a plan with {name}"
