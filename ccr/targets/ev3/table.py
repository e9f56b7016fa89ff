"""Per-robot tables for the EV3 player (format ``ccr-ev3-table``, version 1; docs/ev3-tables.md).

A table is one robot's part of a plan, in the form the player needs on the brick: the robot type
with its calibration and wiring, the planned samples for feed-forward and tracking, the segments
with their planned end poses and whether the robot stops there, and the barrier points.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

from ccr.fileio import write_atomic

TABLE_FORMAT = "ccr-ev3-table"
TABLE_VERSION = 1
PLAYER_FILE = "ccr_player.py"
PLAYER_SOURCE = Path(__file__).with_name("player.py")

#: Wiring defaults: the EV3 driving base's large motors on B (left) and C (right), no gyro.
DEFAULT_HARDWARE: dict[str, Any] = {
    "left_port": "B",
    "right_port": "C",
    "left_polarity": "normal",
    "right_polarity": "normal",
    "gyro_port": None,
}
CALIBRATION_KEYS = ("wheel_diameter_left", "wheel_diameter_right", "track_width")
#: Below this planned speed (m/s) at a segment's end, the robot counts as stopping there.
STOP_SPEED = 0.03


class TableError(ValueError):
    """A robot settings file that cannot be used; the message names the file and the field."""


def robot_settings(path: str | os.PathLike[str] | None) -> dict[str, dict[str, Any]]:
    """Per-robot (or per-type) wiring, calibration and controller gains from a JSON file.

    The file maps a robot name or a robot type name to an object with any of ``left_port``,
    ``right_port``, ``left_polarity``, ``right_polarity``, ``gyro_port``, ``wheel_diameter_left``,
    ``wheel_diameter_right``, ``track_width`` and ``controller`` (gains, see docs/ev3-player.md).
    """
    if path is None:
        return {}
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise TableError(f"{path}: cannot read the robot settings ({exc})") from None
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise TableError(f"{path}: expected an object mapping robot or type names to settings objects")
    from ccr.targets.ev3.player import DEFAULT_GAINS

    known = set(DEFAULT_HARDWARE) | set(CALIBRATION_KEYS) | {"controller"}
    for name, entry in data.items():
        unknown = sorted(set(entry) - known)
        if unknown:
            raise TableError(
                f"{path}: {name}: unknown setting(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}"
            )
        for key in CALIBRATION_KEYS:
            if key in entry and not (isinstance(entry[key], (int, float)) and entry[key] > 0):
                raise TableError(f"{path}: {name}: {key} must be a positive number in metres")
        gains = entry.get("controller", {})
        bad = sorted(set(gains) - set(DEFAULT_GAINS)) if isinstance(gains, dict) else ["(not an object)"]
        if bad:
            raise TableError(f"{path}: {name}: unknown controller gain(s) {', '.join(bad)}")
    return data


def robot_table(
    plan: dict[str, Any], robot: dict[str, Any], settings: dict[str, dict[str, Any]] | None = None
) -> dict[str, Any]:
    """The table document of ``robot`` (an entry of ``plan["robots"]``) in ``plan`` (a plan.json document)."""
    settings = settings or {}
    rtype = robot["type"]
    merged: dict[str, Any] = {}
    for key in (rtype["name"], robot["name"]):  # the robot's own entry wins over its type's
        merged.update(settings.get(key, {}))
    hardware = {k: merged.get(k, v) for k, v in DEFAULT_HARDWARE.items()}
    calibration = {
        "wheel_diameter_left": float(merged.get("wheel_diameter_left", rtype["wheel_diameter"])),
        "wheel_diameter_right": float(merged.get("wheel_diameter_right", rtype["wheel_diameter"])),
        "track_width": float(merged.get("track_width", rtype["track_width"])),
        "calibrated": any(k in merged for k in CALIBRATION_KEYS),
    }
    smp = robot["samples"]
    dt = float(plan["dt"])
    half = calibration["track_width"] / 2.0
    # Open-loop wheel speeds with the calibrated wheels (omega is clockwise: the left wheel leads).
    wheel_left = [
        round((v + math.radians(w) * half) * 360.0 / (math.pi * calibration["wheel_diameter_left"]), 3)
        for v, w in zip(smp["v"], smp["omega"], strict=True)
    ]
    wheel_right = [
        round((v - math.radians(w) * half) * 360.0 / (math.pi * calibration["wheel_diameter_right"]), 3)
        for v, w in zip(smp["v"], smp["omega"], strict=True)
    ]
    segments = []
    own = robot["segments"]
    for i, seg in enumerate(own):
        nxt = own[i + 1] if i + 1 < len(own) else None
        segments.append(
            {
                "index": i,
                "kind": seg["kind"],
                "src": seg["src"],
                "t_start": seg["t_start"],
                "t_end": seg["t_end"],
                "start_pose": seg["start_pose"],
                "end_pose": seg["end_pose"],
                "direction": seg["direction"],
                "stops": seg["kind"] != "wait" and _stops(seg, nxt, smp["v"], dt),
            }
        )
    barriers = [
        {
            "index": b_index,
            "robots": bar["robots"],
            "src": bar["src"],
            "t_arrive": bar["arrivals"][robot["name"]],
            "t_release": bar["t"],
        }
        for b_index, bar in enumerate(plan["barriers"])
        if robot["name"] in bar["robots"]
    ]
    return {
        "format": TABLE_FORMAT,
        "version": TABLE_VERSION,
        "source": plan["source"],
        "robot": robot["name"],
        "color": robot["color"],
        "dt": dt,
        "duration": plan["duration"],
        "type": rtype,
        "calibration": calibration,
        "hardware": hardware,
        "controller": dict(merged.get("controller", {})),
        "initial_pose": robot["initial_pose"],
        "samples": {
            "t": smp["t"],
            "x": smp["x"],
            "y": smp["y"],
            "heading": smp["heading"],
            "v": smp["v"],
            "omega": smp["omega"],
            "wheel_left": wheel_left,
            "wheel_right": wheel_right,
        },
        "segments": segments,
        "barriers": barriers,
    }


def _stops(seg: dict[str, Any], nxt: dict[str, Any] | None, v: list[float], dt: float) -> bool:
    """Whether the robot stands still at the end of ``seg``: the planned speed there is ~0."""
    if nxt is None or nxt["kind"] == "wait" or nxt["t_start"] > seg["t_end"] + 1e-9:
        return True
    i = round(seg["t_end"] / dt)
    near = v[max(0, i - 1) : i + 2]
    # A change of direction (forward into backing) passes through zero speed too.
    return min(abs(s) for s in near) < STOP_SPEED or (min(near) < 0 < max(near))


def deployable_robots(plan: dict[str, Any]) -> list[dict[str, Any]]:
    """The robots of ``plan`` that get a table: every one whose type is not simulated only."""
    return [r for r in plan["robots"] if not r["type"].get("simulated_only", False)]


def export_tables(
    plan: dict[str, Any], out_dir: str | os.PathLike[str], settings: dict[str, dict[str, Any]] | None = None
) -> list[Path]:
    """Write ``out_dir/ROBOT.json`` per deployable robot and ``out_dir/ccr_player.py``; the files written."""
    out = Path(out_dir)
    written = []
    for robot in deployable_robots(plan):
        path = out / f"{_file_name(robot['name'])}.json"
        write_atomic(path, json.dumps(robot_table(plan, robot, settings), allow_nan=False, separators=(",", ":")))
        path.chmod(0o644)
        written.append(path)
    player = out / PLAYER_FILE
    write_atomic(player, PLAYER_SOURCE.read_text(encoding="utf-8"))
    player.chmod(0o755)
    written.append(player)
    return written


def _file_name(robot: str) -> str:
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in robot)
    return safe or "robot"
