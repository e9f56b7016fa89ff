"""The page's form of a plan: a small JSON document plus the samples as one float32 array.

plan.json spells every sample as decimal text (about 10 bytes a number, nine channels); the page
needs four channels (x, y, heading, v) and parses nothing: the samples travel as little-endian
float32, robot-major (robot r, channel c, sample i at ``(r * 4 + c) * n + i``), which the page
wraps in a ``Float32Array`` without copying. float32 keeps positions to half a micrometre on a
10 m stage and headings to 3e-5 degrees, far below anything drawn. Everything else (scene,
robots, segments, barriers, diagnostics, the script's text) is the JSON document.

The samples are sent at the plan's own step (so the page shows plan.json's poses, not an
approximation of them) unless a show is so large that they would pass ``MAX_SAMPLE_VALUES``;
then every k-th sample is sent (and the last one), and the page interpolates between them.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ccr.diagnostics import Diagnostic
from ccr.ir import FloatArray
from ccr.schedule import Plan, Samples

#: The channels sent per robot, in this order.
CHANNELS = ("x", "y", "heading", "v")
#: Above this many float32 values (64 MB) the samples are decimated to fit.
MAX_SAMPLE_VALUES = 16_000_000
#: Robot heights in the audience view (metres): the plan has no heights, the page needs some.
ROBOT_HEIGHT = 0.35
HUMAN_HEIGHT = 1.75


@dataclass(frozen=True)
class PagePlan:
    """What the page loads for one version of the show."""

    meta: dict[str, Any]
    samples: bytes

    def meta_json(self) -> bytes:
        """The JSON document, UTF-8."""
        return json.dumps(self.meta, allow_nan=False, separators=(",", ":")).encode("utf-8")


def page_plan(plan: Plan, diagnostics: Sequence[Diagnostic] = (), verifying: bool = False) -> PagePlan:
    """The page form of a plan (compiled or loaded); ``diagnostics`` are shown beside the plan's own.

    ``verifying``: verification is still running; its findings follow (``ViewState.publish_findings``).
    """
    empty = np.zeros(0)
    bare = Samples(empty, empty, empty, empty, empty, empty, empty, empty, empty)
    # plan.to_json() without the samples: the samples go straight from numpy to float32.
    doc = dataclasses.replace(
        plan, robots=tuple(dataclasses.replace(rp, samples=bare) for rp in plan.robots)
    ).to_json()
    channels = [[getattr(rp.samples, c) for c in CHANNELS] for rp in plan.robots]
    found = [d.to_json() for d in (*plan.diagnostics, *diagnostics)]
    return _build(doc, channels, found, verifying)


def _build(
    doc: Mapping[str, Any], channels: list[list[FloatArray]], diagnostics: list[Any], verifying: bool
) -> PagePlan:
    dt = float(doc["dt"])
    n = len(channels[0][0]) if channels else 0
    stride = max(1, math.ceil(len(channels) * len(CHANNELS) * n / MAX_SAMPLE_VALUES))
    index = np.arange(0, n, stride)
    if n and index[-1] != n - 1:
        index = np.append(index, n - 1)
    block = np.empty((len(channels), len(CHANNELS), index.size), dtype="<f4")
    heading = CHANNELS.index("heading")
    for r, robot in enumerate(channels):
        for c, values in enumerate(robot):
            picked = np.asarray(values, dtype=np.float64)[index]
            block[r, c] = np.mod(picked, 360.0) if c == heading else picked
    meta = {
        "format": "ccr-view",
        "source": doc.get("source", ""),
        "dt": dt,
        "duration": float(doc["duration"]),
        "sample_step": dt * stride,
        "sample_count": int(index.size),
        "last_sample_t": (n - 1) * dt if n else 0.0,
        "channels": list(CHANNELS),
        "scene": doc["scene"],
        "robots": [_robot(robot) for robot in doc["robots"]],
        "barriers": [
            {"t": b["t"], "robots": b["robots"], "src": b.get("src")} for b in doc.get("barriers", [])
        ],
        "diagnostics": diagnostics,
        "verifying": verifying,
        "files": _files(_file_names(doc, diagnostics)),
    }
    return PagePlan(meta, block.tobytes())


def _robot(robot: Mapping[str, Any]) -> dict[str, Any]:
    rtype = robot.get("type", {})
    human = bool(rtype.get("simulated_only", False))
    return {
        "name": robot["name"],
        "color": robot["color"],
        "type": rtype.get("name", ""),
        "human": human,
        "height": HUMAN_HEIGHT if human else ROBOT_HEIGHT,
        "footprint": rtype.get("footprint", {"length": 0.3, "width": 0.3, "offset": 0.0}),
        "segments": [
            {
                "kind": s["kind"],
                "src": s.get("src"),
                "t_start": s["t_start"],
                "t_end": s["t_end"],
                "direction": s.get("direction"),
                "control": s.get("control"),
            }
            for s in robot.get("segments", [])
        ],
    }


def _file_names(doc: Mapping[str, Any], diagnostics: Iterable[Mapping[str, Any]]) -> list[str]:
    names: list[str] = []
    srcs = [s.get("src") for r in doc["robots"] for s in r.get("segments", [])]
    srcs += [b.get("src") for b in doc.get("barriers", [])]
    srcs += [loc for d in diagnostics for loc in d.get("src", [])]
    source = doc.get("source")
    if source:
        names.append(str(source))
    for src in srcs:
        if src and src.get("file") and src["file"] not in names:
            names.append(src["file"])
    return names


def _files(names: Iterable[str]) -> list[dict[str, Any]]:
    """The text of every script file the plan points into (for the annotated script)."""
    out = []
    for name in names:
        path = Path(name)
        if not path.is_file():
            continue
        try:
            text = path.read_text(encoding="utf-8", errors="replace")
        except OSError:
            continue
        out.append({"name": name, "path": os.path.abspath(path), "lines": text.splitlines()})
    return out
