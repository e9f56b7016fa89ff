"""Draw the speed-over-time plots of ``docs/control-strings.md`` from real compiled plans.

    python docs/make_control_plots.py        # writes docs/img/control-*.png

Each plot compiles a small script with the reference's example control strings through the
whole pipeline (``ccr.compile.compile_source``) and draws the plan's 50 Hz samples: the path
speed and both wheels' rim speeds, with the string's intervals shaded.
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ccr.compile import compile_source
from ccr.optimize.profiles import profile_segment

OUT = Path(__file__).resolve().parent / "img"

HEADER = """from ccr import *
scene(width=10, depth=5)
nille = robot("Nille", color(255, 128, 128))
"""

EXAMPLES: dict[str, tuple[str, str]] = {
    "control-plus": (
        '"++__++____----" on a 6 m moveTo, maxSpeed(0.15)',
        """initialPose(nille, -3, 1, east)
maxSpeed(0.15)
moveTo(nille, 3, 1, east, "++__++____----")
""",
    ),
    "control-plus-std": (
        '"++__++____---!" at the standard speed: levels above the top speed are clamped',
        """initialPose(nille, -3, 1, east)
moveTo(nille, 3, 1, east, "++__++____---!")
""",
    ),
    "control-bang": (
        '"!!!!!!!!!!" on a 3 m move: hard start, eight jumps, hard stop',
        """initialPose(nille, 0, 1, east)
move(nille, 3, "!!!!!!!!!!")
""",
    ),
    "control-chain": (
        'The reference\'s "=" chain: moveTo / circleRight(1, 90) / moveTo',
        """initialPose(nille, hsw/2, 0, north)
moveTo(nille, hsw/2, 3, north, "=")
circleRight(nille, 1, 90, "=")
moveTo(nille, hsw/2+2, 4, east, "=")
""",
    ),
    "control-flee": (
        'moveToBacking(nille, 0, sd-1, south, "+++++!"): flee and brake hard',
        """initialPose(nille, 0, 1, south)
moveToBacking(nille, 0, sd-1, south, "+++++!")
""",
    ),
}

_SHADE = {"rise": "#c8e6c9", "fall": "#ffcdd2", "hold": "#eeeeee", "jump": "#fff3c4"}


def plot(name: str, title: str, body: str) -> list[str]:
    """Compile one example, draw it to ``docs/img/<name>.png``; returns its diagnostics."""
    result = compile_source(HEADER + body, f"{name}.py")
    robot = result.plan.robots[0]
    smp = robot.samples
    rtype = robot.decl.type
    rim = rtype.wheel_circumference / 360.0  # m per degree of wheel rotation
    fig, ax = plt.subplots(figsize=(9, 3.6), dpi=110)
    for planned in robot.segments:
        seg = planned.segment
        ax.axvline(planned.t_start, color="#999999", lw=0.8, ls=":")
        if seg.control.text and planned.motion.path is not None:
            # Interval bounds come from the profile itself (v_in/v_out do not move them here).
            res = profile_segment(seg, planned.motion.path, rtype)
            if abs(res.profile.duration - planned.motion.profile.duration) < 1e-6:
                for t0, t1, kind in res.intervals:
                    ax.axvspan(planned.t_start + t0, planned.t_start + t1, color=_SHADE[kind], lw=0)
        ax.text(planned.t_start, 0.0, f" {seg.kind} {seg.control.text or ''}", fontsize=7, va="bottom")
    ax.plot(smp.t, np.abs(smp.v), color="black", lw=1.6, label="path speed |v|")
    ax.plot(smp.t, np.abs(smp.wheel_left) * rim, color="#1e88e5", lw=0.9, label="left wheel")
    ax.plot(smp.t, np.abs(smp.wheel_right) * rim, color="#e53935", lw=0.9, label="right wheel")
    ax.axhline(rtype.max_speed, color="#555555", lw=0.8, ls="--", label="wheel limit")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("speed (m/s)")
    ax.set_title(title, fontsize=10)
    ax.set_ylim(0.0, rtype.max_speed * 1.12)
    ax.set_xlim(0.0, result.plan.duration)
    ax.legend(loc="upper right", fontsize=7, ncols=4)
    fig.tight_layout()
    OUT.mkdir(exist_ok=True)
    fig.savefig(OUT / f"{name}.png")
    plt.close(fig)
    return [d.format() for d in result.diagnostics]


def main() -> None:
    """Draw every example and print what the compiler said about each."""
    for name, (title, body) in EXAMPLES.items():
        notes = plot(name, title, body)
        print(f"docs/img/{name}.png", *notes, sep="\n  ")


if __name__ == "__main__":
    main()
