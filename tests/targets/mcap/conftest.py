"""Shared pieces for the MCAP tests: a compiled show with every kind of scene furniture."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from ccr.compile import CompileResult, compile_source

SHOW = """\
from ccr import *
scene(width=6, depth=4)
grid()
referencePoint(color(255, 0, 0), 1, 2)
forbiddenArea("rug", color(192, 192, 255), 0.5, 0.5, 2, 1)
nille = robot("Nille", color(255, 128, 128))
frederik = robot("Frederik", color(128, 128, 255))
initialPose(nille, 0, 0.75, east)
initialPose(frederik, -2, 3, south)
moveTo(nille, 2, 2, north)
move(frederik, 1)
synchronize()
circleLeft(nille, 0.5, 90)
moveBacking(frederik, 0.5)
"""


def find_shared_schemas() -> Path | None:
    """The shared Foxglove JSON schemas (``shared/foxglove-jsonschema`` beside some parent)."""
    for parent in Path(__file__).resolve().parents:
        candidate = parent / "shared" / "foxglove-jsonschema"
        if candidate.is_dir():
            return candidate
    return None


@pytest.fixture(scope="session")
def compiled() -> CompileResult:
    """The show above, compiled once for all MCAP tests."""
    return compile_source(SHOW, "show.py")


@pytest.fixture(scope="session")
def plan_doc(compiled: CompileResult) -> dict[str, Any]:
    """plan.json's document, exactly as the file holds it."""
    loaded: dict[str, Any] = json.loads(compiled.plan.dumps())
    return loaded
