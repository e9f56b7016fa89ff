"""The page's compact plan: the samples it carries are plan.json's, and big shows are decimated."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ccr.compile import compile_file
from ccr.schedule import load_plan
from ccr.targets.web import payload
from ccr.targets.web.payload import CHANNELS, page_plan

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def plan_doc() -> tuple[Any, dict[str, Any]]:
    plan = compile_file(ROOT / "examples" / "three_robots.py").plan
    return plan, json.loads(plan.dumps())


def _unpack(page: payload.PagePlan) -> np.ndarray:
    meta = page.meta
    return np.frombuffer(page.samples, dtype="<f4").reshape(len(meta["robots"]), len(CHANNELS), meta["sample_count"])


def test_samples_are_plan_json_samples(plan_doc: tuple[Any, dict[str, Any]], tmp_path: Path) -> None:
    plan, doc = plan_doc
    (tmp_path / "plan.json").write_text(plan.dumps())
    for page in (page_plan(plan), page_plan(load_plan(tmp_path / "plan.json"))):
        block = _unpack(page)
        assert page.meta["sample_step"] == doc["dt"]
        for r, robot in enumerate(doc["robots"]):
            for c, name in enumerate(CHANNELS):
                want = np.asarray(robot["samples"][name])
                got = block[r, c].astype(np.float64)
                if name == "heading":  # the same angle, compared the short way round
                    got = want + (got - want + 180.0) % 360.0 - 180.0
                # float32 of the file's values: half a micrometre on a 10 m stage.
                np.testing.assert_allclose(got, want, rtol=0, atol=1e-4 if name == "heading" else 1e-6)


def test_meta_carries_what_the_page_draws(plan_doc: tuple[Any, dict[str, Any]]) -> None:
    plan, doc = plan_doc
    meta = page_plan(plan).meta
    assert [r["name"] for r in meta["robots"]] == ["Lamp", "Chair", "Stool", "Guest"]
    assert [r["human"] for r in meta["robots"]] == [False, False, False, True]
    assert meta["scene"] == doc["scene"]
    assert [b["t"] for b in meta["barriers"]] == [b["t"] for b in doc["barriers"]]
    segs = [(s["kind"], s["t_start"]) for s in meta["robots"][0]["segments"]]
    assert segs == [(s["kind"], s["t_start"]) for s in doc["robots"][0]["segments"]]
    (script,) = meta["files"]
    assert script["lines"] == (ROOT / "examples" / "three_robots.py").read_text().splitlines()
    json.dumps(meta, allow_nan=False)


def test_large_shows_are_decimated_keeping_the_last_sample(
    plan_doc: tuple[Any, dict[str, Any]], monkeypatch: pytest.MonkeyPatch
) -> None:
    plan, doc = plan_doc
    n = len(doc["robots"][0]["samples"]["t"])
    monkeypatch.setattr(payload, "MAX_SAMPLE_VALUES", 16 * n // 3 + 1)  # 4 robots x 4 channels: a third fits
    page = page_plan(plan)
    block = _unpack(page)
    assert page.meta["sample_step"] == pytest.approx(3 * doc["dt"])
    assert page.meta["sample_count"] == len(range(0, n, 3)) + (1 if (n - 1) % 3 else 0)
    for r, robot in enumerate(doc["robots"]):
        x = np.asarray(robot["samples"]["x"])
        np.testing.assert_allclose(block[r, 0, :-1], x[::3][: page.meta["sample_count"] - 1], atol=1e-6)
        assert block[r, 0, -1] == pytest.approx(x[-1], abs=1e-6)
