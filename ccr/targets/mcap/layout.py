"""The Foxglove layout written beside an MCAP file: the scene in 3D, wheel and speed plots, the log.

Foxglove imports it with *Layouts -> Import from file*. Panels refer to topics by name, so the
layout fits every file this exporter writes for the same robots.
"""

from __future__ import annotations

import json
from typing import Any

from ccr.targets.mcap.messages import STAGE_FRAME
from ccr.targets.mcap.show import Show

SCENE_PANEL = "3D!ccr-scene"
WHEELS_PANEL = "Plot!ccr-wheels"
SPEED_PANEL = "Plot!ccr-speed"
LOG_PANEL = "RosOut!ccr-log"


def foxglove_layout(show: Show) -> dict[str, Any]:
    """The layout document (Foxglove's exported-layout JSON) for ``show``'s topics."""
    wheels: list[dict[str, Any]] = []
    speed: list[dict[str, Any]] = []
    runs = {t.robot for t in show.executed}
    for look in show.robots:
        colour = "#{:02x}{:02x}{:02x}".format(*look.color)
        sources = [("plan", "commanded")] + ([("executed", "measured")] if look.name in runs else [])
        for prefix, what in sources:
            topic = f"/{prefix}/{look.slug}/state"
            wheels += [
                _series(f"{topic}.wheel_left", f"{look.name} left, {what}", colour),
                _series(f"{topic}.wheel_right", f"{look.name} right, {what}", colour),
            ]
            speed += [
                _series(f"{topic}.v", f"{look.name} v (m/s), {what}", colour),
                _series(f"{topic}.omega", f"{look.name} ω (deg/s), {what}", colour, enabled=False),
            ]
    scene_topics = ["/scene/stage", "/scene/robots"] + (["/executed/scene/robots"] if show.executed else [])
    return {
        "configById": {
            SCENE_PANEL: {
                "followTf": STAGE_FRAME,
                "followMode": "follow-none",
                "cameraState": {
                    "perspective": True,
                    "distance": max(show.width, show.depth) * 1.3,
                    "phi": 50.0,
                    "thetaOffset": 0.0,
                    "target": [0.0, show.depth / 2, 0.0],
                    "targetOffset": [0.0, 0.0, 0.0],
                    "targetOrientation": [0.0, 0.0, 0.0, 1.0],
                    "fovy": 45.0,
                    "near": 0.05,
                    "far": 500.0,
                },
                "scene": {"transforms": {"showLabel": False}},
                "transforms": {},
                "topics": {topic: {"visible": True} for topic in scene_topics},
                "layers": {},
                "publish": {"type": "point"},
            },
            WHEELS_PANEL: _plot("wheel speeds (deg/s of wheel rotation)", wheels),
            SPEED_PANEL: _plot("speed (m/s) and angular rate (deg/s)", speed),
            LOG_PANEL: {"searchTerms": [], "minLogLevel": 1, "topicToRender": "/log"},
        },
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1.0},
        "layout": {
            "direction": "row",
            "first": SCENE_PANEL,
            "second": {
                "direction": "column",
                "first": WHEELS_PANEL,
                "second": {"direction": "column", "first": SPEED_PANEL, "second": LOG_PANEL, "splitPercentage": 50},
                "splitPercentage": 40,
            },
            "splitPercentage": 55,
        },
    }


def layout_text(show: Show) -> str:
    """The layout file's text."""
    return json.dumps(foxglove_layout(show), indent=2, ensure_ascii=False) + "\n"


def _series(path: str, label: str, colour: str, enabled: bool = True) -> dict[str, Any]:
    return {"value": path, "enabled": enabled, "timestampMethod": "receiveTime", "label": label, "color": colour}


def _plot(title: str, paths: list[dict[str, Any]]) -> dict[str, Any]:
    return {
        "title": title,
        "paths": paths,
        "showXAxisLabels": True,
        "showYAxisLabels": True,
        "showLegend": True,
        "legendDisplay": "floating",
        "isSynced": True,
        "xAxisVal": "timestamp",
        "sidebarDimension": 240,
    }
