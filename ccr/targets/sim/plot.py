"""Planned against executed paths, one colour per robot (matplotlib, PNG)."""

from __future__ import annotations

from pathlib import Path
from typing import Any


def plot_paths(plan: dict[str, Any], executed: dict[str, Any], out: Path, zoom: str | None = None) -> None:
    """Draw every robot's planned path (thin) and executed path (thick) into ``out``.

    Below the stage, each robot's distance from its planned path over time (cm), where
    centimetre errors that the stage view cannot show are visible.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, err) = plt.subplots(2, 1, figsize=(12, 9), dpi=110, gridspec_kw={"height_ratios": [3, 1]})
    by_name = {r["name"]: r for r in executed["robots"]}
    for robot in plan["robots"]:
        if zoom and robot["name"] != zoom:
            continue
        color = tuple(c / 255.0 for c in robot["color"])
        edge = tuple(0.6 * c for c in color)
        ps = robot["samples"]
        es = by_name[robot["name"]]["samples"]
        ax.plot(ps["x"], ps["y"], color="black", lw=0.6, label=f"{robot['name']} planned")
        ax.plot(es["x"], es["y"], color=edge, lw=2.0, alpha=0.6, label=f"{robot['name']} executed")
        err.plot(es["t"], [100.0 * e for e in es["path_error"]], color=edge, lw=1.0, label=robot["name"])
        for seg in by_name[robot["name"]]["segments"]:
            if seg["stops"] and seg.get("executed_end_pose"):
                ax.plot(seg["end_pose"]["x"], seg["end_pose"]["y"], "k+", ms=8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{executed['source']}: planned (black) and executed paths, seed {executed['seed']}, "
                 f"sensors {executed['sensors']}")
    ax.legend(fontsize=7, loc="best")
    ax.grid(True, lw=0.3)
    err.set_xlabel("time (s)")
    err.set_ylabel("distance from path (cm)")
    err.grid(True, lw=0.3)
    err.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
