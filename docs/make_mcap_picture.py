"""Draw the picture of ``docs/mcap.md``: an exported MCAP file, panel by panel as the layout shows it.

    python docs/make_mcap_picture.py        # writes docs/img/mcap-panels.png

Everything drawn is read back from the MCAP file with the ``mcap`` reader, topic by topic, as
Foxglove would read it: the 3D panel's content from ``/scene/stage``, ``/scene/robots`` and ``/tf``
(seen from above, at one instant), the two plots from ``/plan/NAME/state``, and the log panel from
``/log``. It is a map of what each panel shows, not a screenshot of Foxglove.
"""

from __future__ import annotations

import io
import json
import math
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.patches import Polygon

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from mcap.reader import make_reader

from ccr.compile import plan_of
from ccr.targets.mcap import mcap_bytes, show_of
from ccr.targets.mcap.messages import heading_of
from ccr.verify import verify

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "docs" / "img" / "mcap-panels.png"
EXAMPLE = ROOT / "examples" / "forbidden_areas.py"
INSTANT = 9.0  # s: the moment the 3D panel shows


def read(data: bytes) -> dict[str, list[tuple[float, dict[str, Any]]]]:
    """Messages per topic: (seconds on the log clock, decoded JSON)."""
    topics: dict[str, list[tuple[float, dict[str, Any]]]] = defaultdict(list)
    for _, channel, message in make_reader(io.BytesIO(data)).iter_messages():
        topics[channel.topic].append((message.log_time / 1e9, json.loads(message.data)))
    return topics


def rgba(c: dict[str, float]) -> tuple[float, float, float, float]:
    return (c["r"], c["g"], c["b"], c["a"])


def draw_scene(ax: Any, topics: dict[str, list[tuple[float, dict[str, Any]]]]) -> None:
    """The 3D panel from above: static scene, then each robot's box placed by /tf at INSTANT."""
    ax.set_facecolor("#1b1d22")
    (_, stage), *_ = topics["/scene/stage"]
    for entity in stage["entities"]:
        for cube in entity["cubes"]:
            p, s = cube["pose"]["position"], cube["size"]
            ax.add_patch(
                Polygon(
                    [(p["x"] - s["x"] / 2, p["y"] - s["y"] / 2), (p["x"] + s["x"] / 2, p["y"] - s["y"] / 2),
                     (p["x"] + s["x"] / 2, p["y"] + s["y"] / 2), (p["x"] - s["x"] / 2, p["y"] + s["y"] / 2)],
                    color=rgba(cube["color"]),
                )
            )
        for line in entity["lines"]:
            xs = [q["x"] for q in line["points"]]
            ys = [q["y"] for q in line["points"]]
            if line["type"] == 1:  # a loop
                xs.append(xs[0])
                ys.append(ys[0])
            if line["type"] == 2:  # a list of separate segments
                for i in range(0, len(xs), 2):
                    ax.plot(xs[i : i + 2], ys[i : i + 2], color=rgba(line["color"]), lw=0.5)
            else:
                ax.plot(xs, ys, color=rgba(line["color"]), lw=1.5 if entity["id"].startswith("path") else 1)
        for sphere in entity["spheres"]:
            p = sphere["pose"]["position"]
            ax.plot(p["x"], p["y"], "o", color=rgba(sphere["color"]), ms=6)
        for text in entity["texts"]:
            p = text["pose"]["position"]
            ax.text(p["x"], p["y"], text["text"], color=rgba(text["color"]), ha="center", fontsize=7)
    (_, robots), *_ = topics["/scene/robots"]
    tf = next(doc for t, doc in topics["/tf"] if t >= INSTANT)
    where = {tr["child_frame_id"]: tr for tr in tf["transforms"]}
    for entity in robots["entities"]:
        tr = where[entity["frame_id"]]
        x0, y0 = tr["translation"]["x"], tr["translation"]["y"]
        h = math.radians(heading_of(tr["rotation"]))
        fx, fy = math.sin(h), math.cos(h)  # the compass heading's forward vector
        (cube,) = entity["cubes"]
        off, length, width = cube["pose"]["position"]["x"], cube["size"]["x"], cube["size"]["y"]
        corners = []
        for a, b in ((1, 1), (1, -1), (-1, -1), (-1, 1)):
            along, side = off + a * length / 2, b * width / 2
            corners.append((x0 + along * fx + side * fy, y0 + along * fy - side * fx))
        ax.add_patch(Polygon(corners, color=rgba(cube["color"])))
        ax.annotate("", (x0 + 0.35 * fx, y0 + 0.35 * fy), (x0, y0), arrowprops={"arrowstyle": "->", "color": "w"})
        ax.text(x0, y0 + 0.35, entity["texts"][0]["text"], color="w", ha="center", fontsize=8)
    ax.set_aspect("equal")
    ax.set_title(f"3D panel: /scene/stage, /scene/robots, /tf (from above, t = {INSTANT:.0f} s)", fontsize=9)
    ax.tick_params(labelsize=7)


def draw_plot(ax: Any, topics: dict[str, list[tuple[float, dict[str, Any]]]], fields: list[str], title: str) -> None:
    for topic, messages in sorted(topics.items()):
        if not topic.startswith("/plan/") or not topic.endswith("/state"):
            continue
        robot = topic.split("/")[2]
        t = [m[0] for m in messages]
        for field in fields:
            ax.plot(t, [m[1][field] for m in messages], lw=1, label=f"{robot} {field}")
    ax.axvline(INSTANT, color="grey", lw=0.5)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=6, loc="upper right")
    ax.tick_params(labelsize=7)


def draw_log(ax: Any, topics: dict[str, list[tuple[float, dict[str, Any]]]]) -> None:
    ax.axis("off")
    levels = {1: "DEBUG", 2: "INFO", 3: "WARN", 4: "ERROR"}
    lines = [
        f"{t:6.2f}  {levels[m['level']]:5}  {m['file']}:{m['line']}  {m['message'][:64]}" for t, m in topics["/log"][:9]
    ]
    ax.text(0, 1, "\n".join(lines), va="top", family="monospace", fontsize=6.5, transform=ax.transAxes)
    ax.set_title("Log panel: /log (foxglove.Log: time, level, script line, message)", fontsize=9)


def main() -> None:
    plan = plan_of(EXAMPLE)
    # As `ccr export mcap --verify` does: the verifier's findings go to the log too.
    show = show_of(plan, [*plan.diagnostics, *verify(plan).diagnostics])
    topics = read(mcap_bytes(show))
    fig = plt.figure(figsize=(14, 5.4), layout="constrained")
    grid = fig.add_gridspec(3, 2, width_ratios=[1.25, 1])
    draw_scene(fig.add_subplot(grid[:, 0]), topics)
    wheels = "Plot: /plan/NAME/state.wheel_left, .wheel_right (deg/s)"
    draw_plot(fig.add_subplot(grid[0, 1]), topics, ["wheel_left", "wheel_right"], wheels)
    draw_plot(fig.add_subplot(grid[1, 1]), topics, ["v"], "Plot: /plan/NAME/state.v (m/s)")
    draw_log(fig.add_subplot(grid[2, 1]), topics)
    fig.suptitle(f"ccr export mcap {EXAMPLE.relative_to(ROOT)}: what each panel of the layout shows", fontsize=11)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT, dpi=110)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
