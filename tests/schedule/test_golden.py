"""The golden plan: ``golden/tiny_show.py`` must compile to ``golden/tiny_show.plan.json``.

The golden file pins the whole emitted format (keys, units, rounding, sampling) and the numbers a
tiny deterministic show produces: straight lines and arcs only, which have exact paths, so the
numbers change only when the format, the speed profiles or scheduling change.

When this test fails after an intended change, regenerate and review:

    CCR_UPDATE_GOLDEN=1 python -m pytest tests/schedule/test_golden.py
    git diff tests/schedule/golden/

Review the diff before committing it: keys added or removed are a format change (update
``docs/plan-format.md`` and the schema, and decide on the version per its Versioning section);
changed segment times or poses are a behaviour change that the commit message should explain.
The golden file is pretty-printed with one sample array per line so that such diffs stay readable.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import pytest

from ccr.compile import compile_file

ROOT = Path(__file__).resolve().parents[2]
GOLDEN_DIR = Path(__file__).resolve().parent / "golden"
SCRIPT = GOLDEN_DIR / "tiny_show.py"
GOLDEN = GOLDEN_DIR / "tiny_show.plan.json"

#: Absolute tolerance of a float comparison.  Fields the file rounds coarser than 1e-6 may flip
#: one unit of their last digit between platforms, so they get one rounding step of slack.
ABS_TOL = 1e-6
COARSE_TOL = {"heading": 1.0001e-4, "omega": 1.0001e-4, "wheel_left": 1.0001e-3, "wheel_right": 1.0001e-3}


def compiled_plan() -> dict[str, Any]:
    """The golden script's plan as outside tools read it (through the text writer)."""
    doc: dict[str, Any] = json.loads(compile_file(SCRIPT).plan.dumps())
    return doc


def pretty(doc: Any, indent: int = 0) -> str:
    """JSON with nested objects indented but lists of numbers on one line (reviewable diffs)."""
    pad = "  " * indent
    inner = "  " * (indent + 1)
    if isinstance(doc, dict):
        if not doc:
            return "{}"
        items = [f"{inner}{json.dumps(key)}: {pretty(value, indent + 1)}" for key, value in doc.items()]
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if isinstance(doc, list) and any(isinstance(v, (dict, list)) for v in doc):
        return "[\n" + ",\n".join(inner + pretty(v, indent + 1) for v in doc) + "\n" + pad + "]"
    return json.dumps(doc, allow_nan=False, separators=(", ", ": "))


def differences(expected: Any, actual: Any, path: str = "", key: str = "") -> list[str]:
    """Every place where ``actual`` differs from ``expected`` beyond the float tolerance."""
    if isinstance(expected, dict) and isinstance(actual, dict):
        out = [f"{path}/{k}: missing" for k in expected if k not in actual]
        out += [f"{path}/{k}: unexpected key" for k in actual if k not in expected]
        for k in expected:
            if k in actual:
                out += differences(expected[k], actual[k], f"{path}/{k}", k)
        return out
    if isinstance(expected, list) and isinstance(actual, list):
        if len(expected) != len(actual):
            return [f"{path}: length {len(actual)}, expected {len(expected)}"]
        out = []
        for i, (e, a) in enumerate(zip(expected, actual, strict=True)):
            out += differences(e, a, f"{path}[{i}]", key)
        return out
    numbers = (int, float)
    if (
        isinstance(expected, numbers)
        and isinstance(actual, numbers)
        and not isinstance(expected, bool)
        and not isinstance(actual, bool)
    ):
        tol = COARSE_TOL.get(key, ABS_TOL)
        diff = abs(float(expected) - float(actual))
        if key == "heading":
            diff = min(diff, 360.0 - diff)  # 359.99999 and 0.0 are the same heading
        if not math.isfinite(diff) or diff > tol:
            return [f"{path}: {actual!r}, expected {expected!r}"]
        return []
    if type(expected) is not type(actual) or expected != actual:
        return [f"{path}: {actual!r}, expected {expected!r}"]
    return []


def test_golden_plan(monkeypatch: pytest.MonkeyPatch) -> None:
    # The plan names its script relative to the working directory: pin it to the repository.
    monkeypatch.chdir(ROOT)
    actual = compiled_plan()
    if os.environ.get("CCR_UPDATE_GOLDEN") == "1":
        GOLDEN.write_text(pretty(actual) + "\n", encoding="utf-8")
    assert GOLDEN.exists(), f"no golden file; create it with CCR_UPDATE_GOLDEN=1 ({GOLDEN})"
    expected = json.loads(GOLDEN.read_text(encoding="utf-8"))
    diffs = differences(expected, actual)
    shown = "\n".join(diffs[:25]) + (f"\n... and {len(diffs) - 25} more" if len(diffs) > 25 else "")
    assert not diffs, (
        f"plan of {SCRIPT.name} differs from {GOLDEN.name} in {len(diffs)} place(s):\n{shown}\n"
        "If the change is intended: CCR_UPDATE_GOLDEN=1 python -m pytest tests/schedule/test_golden.py, "
        "then review git diff tests/schedule/golden/"
    )


def test_golden_file_is_what_pretty_writes() -> None:
    """The stored file parses and re-prints identically, so regenerating it is a clean diff."""
    text = GOLDEN.read_text(encoding="utf-8")
    assert pretty(json.loads(text)) + "\n" == text


def test_comparison_tolerates_rounding_but_not_changes() -> None:
    base = {"dt": 0.02, "samples": {"heading": [0.0, 90.0], "x": [1.0]}, "name": "a"}
    assert not differences(
        base, {"dt": 0.0200000004, "samples": {"heading": [359.99995, 90.0001], "x": [1.0]}, "name": "a"}
    )
    assert differences(base, {"dt": 0.02, "samples": {"heading": [0.0, 90.0], "x": [1.00001]}, "name": "a"})
    assert differences(base, {"dt": 0.02, "samples": {"heading": [0.0], "x": [1.0]}, "name": "a"})
    assert differences(base, {"dt": 0.02, "samples": {"heading": [0.0, 90.0], "x": [1.0]}, "name": "b"})
    assert differences(base, {"dt": 0.02, "samples": {"heading": [0.0, 90.0], "x": [1.0]}})
