"""Golden file: the golden plan's script, annotated. Regenerate after an intended change with

    CCR_UPDATE_GOLDEN=1 python -m pytest tests/targets/annotate/test_golden.py
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from ccr.compile import compile_file
from ccr.targets.annotate import annotate_source, strip_annotations
from tests.schedule.test_golden import ROOT

SCRIPT = ROOT / "tests" / "schedule" / "golden" / "tiny_show.py"
GOLDEN = Path(__file__).resolve().parent / "golden" / "tiny_show.annotated.py"


def test_golden_annotation(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)
    source = SCRIPT.read_text(encoding="utf-8")
    actual = annotate_source(source, compile_file(SCRIPT).plan, str(SCRIPT))
    if os.environ.get("CCR_UPDATE_GOLDEN") == "1":
        GOLDEN.write_text(actual, encoding="utf-8")
    assert GOLDEN.exists(), f"no golden file; create it with CCR_UPDATE_GOLDEN=1 ({GOLDEN})"
    assert actual == GOLDEN.read_text(encoding="utf-8")
    assert strip_annotations(actual) == source
