"""Golden files: the first message of every topic and the layout of the golden plan's show.

They pin the emitted format (topics, schema names, message fields, units, frames, colours) for
review. When a test fails after an intended change, regenerate and review:

    CCR_UPDATE_GOLDEN=1 python -m pytest tests/targets/mcap/test_golden.py
    git diff tests/targets/mcap/golden/
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pytest

from ccr.compile import compile_file
from ccr.targets.mcap import foxglove_layout, show_messages, show_of
from tests.schedule.test_golden import ROOT, differences, pretty

SCRIPT = ROOT / "tests" / "schedule" / "golden" / "tiny_show.py"
GOLDEN_DIR = Path(__file__).resolve().parent / "golden"


def first_messages() -> dict[str, Any]:
    """Topic -> {schema, first log time (ns), first message} for the golden show.

    Long point lists (the planned paths) are summarised by their length and ends: the golden
    plan pins the samples they come from.
    """
    out: dict[str, Any] = {}
    for m in show_messages(show_of(compile_file(SCRIPT).plan)):
        out.setdefault(m.topic, {"schema": m.schema, "log_time": m.ns, "message": _summarised(m.data)})
    return out


def _summarised(doc: Any) -> Any:
    if isinstance(doc, dict):
        return {k: _summarised(v) for k, v in doc.items()}
    if isinstance(doc, list):
        if len(doc) > 8:
            return {"length": len(doc), "first": _summarised(doc[0]), "last": _summarised(doc[-1])}
        return [_summarised(v) for v in doc]
    return doc


@pytest.mark.parametrize(
    ("name", "make"),
    [
        ("tiny_show.first-messages.json", first_messages),
        ("tiny_show.layout.json", lambda: foxglove_layout(show_of(compile_file(SCRIPT).plan))),
    ],
)
def test_golden(monkeypatch: pytest.MonkeyPatch, name: str, make: Any) -> None:
    monkeypatch.chdir(ROOT)  # the plan names its script relative to the working directory
    golden = GOLDEN_DIR / name
    actual = json.loads(json.dumps(make()))
    if os.environ.get("CCR_UPDATE_GOLDEN") == "1":
        golden.write_text(pretty(actual) + "\n", encoding="utf-8")
    assert golden.exists(), f"no golden file; create it with CCR_UPDATE_GOLDEN=1 ({golden})"
    diffs = differences(json.loads(golden.read_text(encoding="utf-8")), actual)
    assert not diffs, f"{name} differs in {len(diffs)} place(s):\n" + "\n".join(diffs[:25])
