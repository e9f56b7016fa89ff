"""Draw the speed-over-time plots of ``docs/control-strings.md`` from real compiled plans.

    python docs/make_control_plots.py        # writes docs/img/control-*.png

Each plot compiles a small script with the reference's example control strings through the
whole pipeline (``ccr.compile.compile_source``) and draws the plan's 50 Hz samples: the path
speed and both wheels' rim speeds, with the string's intervals shaded and its ramps hatched.
Two plots show one decision each: the same string on a short and a long move (the intervals
span the whole move), and the ``maxSpeed`` scale (the string's highest level drives at it).
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ccr.compile import compile_source
from ccr.optimize.profiles import SegmentProfile, profile_segment
from ccr.schedule import PlannedSegment, RobotPlan

OUT = Path(__file__).resolve().parent / "img"

HEADER = """from ccr import *
scene(width=10, depth=5)
nille = robot("Nille", color(255, 128, 128))
"""

EXAMPLES: dict[str, tuple[str, str]] = {
    "control-plus": (
        '"++__++____----" on a 6 m moveTo at the standard speed: the highest level is maxSpeed',
        """initialPose(nille, -3, 1, east)
moveTo(nille, 3, 1, east, "++__++____----")
""",
    ),
    "control-plus-std": (
        '"++__++____---!" at maxSpeed(max): the peak is the robot\'s top speed; hard stop',
        """initialPose(nille, -3, 1, east)
maxSpeed(max)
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
        'maxSpeed(max), moveToBacking(nille, 0, sd-1, south, "+++++!"): flee and brake hard',
        """initialPose(nille, 0, 1, south)
maxSpeed(max)
moveToBacking(nille, 0, sd-1, south, "+++++!")
""",
    ),
}

#: The same string on a short and a long move, each drawn over its own duration.
LENGTHS = """initialPose(nille, -4, 1, east)
move(nille, 0.5, "+_-")
move(nille, 6, "+_-")
"""

#: The same string under two maxSpeed settings.
SCALE = """initialPose(nille, -4, 1, east)
maxSpeed(0.1)
move(nille, 3, "++++")
maxSpeed(std)
move(nille, 3, "++++")
"""

_SHADE = {"rise": "#c8e6c9", "fall": "#ffcdd2", "hold": "#eeeeee", "jump": "#fff3c4"}


def _shape_of(planned: PlannedSegment, robot: RobotPlan) -> SegmentProfile | None:
    """The segment's intervals and ramps, from profiling it again as the plan did (None when the
    plan's profile differs, e.g. a hand-over speed, which moves them)."""
    seg = planned.segment
    if not seg.control.text or planned.motion.path is None:
        return None
    res = profile_segment(seg, planned.motion.path, robot.decl.type)
    if abs(res.profile.duration - planned.motion.profile.duration) >= 1e-6:
        return None
    return res


def _shade(ax: Axes, res: SegmentProfile, t0: float, scale: float = 1.0) -> None:
    """Shade the string's intervals and hatch its ramps, starting at ``t0``, times ``scale``."""
    for a, b, kind in res.intervals:
        ax.axvspan((t0 + a) * scale, (t0 + b) * scale, color=_SHADE[kind], lw=0)
    for a, b in res.ramps:
        ax.axvspan((t0 + a) * scale, (t0 + b) * scale, fill=False, hatch="///", edgecolor="#bbbbbb", lw=0)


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
        res = _shape_of(planned, robot)
        if res is not None:
            _shade(ax, res, planned.t_start)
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
    _save(fig, name)
    return [d.format() for d in result.diagnostics]


def _save(fig: Figure, name: str) -> None:
    """Write the figure to ``docs/img/<name>.png`` and close it."""
    fig.tight_layout()
    OUT.mkdir(exist_ok=True)
    fig.savefig(OUT / f"{name}.png")
    plt.close(fig)


def plot_lengths() -> list[str]:
    """``"+_-"`` on a 0.5 m and a 6 m move, each over its own duration: the same picture."""
    result = compile_source(HEADER + LENGTHS, "control-lengths.py")
    robot = result.plan.robots[0]
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4), dpi=110, sharey=True)
    for ax, planned in zip(axes, robot.segments, strict=True):
        res = _shape_of(planned, robot)
        assert res is not None
        duration = planned.t_end - planned.t_start
        _shade(ax, res, 0.0, 1.0 / duration)
        t = np.linspace(planned.t_start, planned.t_end, 400)
        v = np.abs(robot.state_at(t).v)
        ax.plot((t - planned.t_start) / duration, v, color="black", lw=1.6)
        ax.axhline(planned.segment.speed.max_speed, color="#555555", lw=0.8, ls="--")
        length = planned.motion.path.length if planned.motion.path is not None else 0.0
        ax.set_title(f'move {length:g} m, "+_-" ({duration:.1f} s)', fontsize=10)
        ax.set_xlabel("fraction of the move's time")
        ax.set_xlim(0.0, 1.0)
    axes[0].set_ylabel("speed (m/s)")
    axes[0].set_ylim(0.0, robot.decl.type.std_speed * 1.15)
    _save(fig, "control-lengths")
    return [d.format() for d in result.diagnostics]


def plot_scale() -> list[str]:
    """``"++++"`` under maxSpeed(0.1) and maxSpeed(std): the highest level reaches maxSpeed."""
    result = compile_source(HEADER + SCALE, "control-scale.py")
    robot = result.plan.robots[0]
    smp = robot.samples
    fig, ax = plt.subplots(figsize=(9, 3.4), dpi=110)
    for planned in robot.segments:
        res = _shape_of(planned, robot)
        if res is not None:
            _shade(ax, res, planned.t_start)
        top = planned.segment.speed.max_speed
        ax.hlines(top, planned.t_start, planned.t_end, color="#555555", lw=0.9, ls="--")
        ax.text(planned.t_start, top, f" maxSpeed {top:g} m/s", fontsize=7, va="bottom")
    ax.plot(smp.t, np.abs(smp.v), color="black", lw=1.6, label="path speed |v|")
    ax.set_title('"++++" on 3 m at maxSpeed(0.1), then at maxSpeed(std): never above maxSpeed', fontsize=10)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("speed (m/s)")
    ax.set_xlim(0.0, result.plan.duration)
    ax.set_ylim(0.0, robot.decl.type.std_speed * 1.2)
    _save(fig, "control-scale")
    return [d.format() for d in result.diagnostics]


def main() -> None:
    """Draw every example and print what the compiler said about each."""
    for name, (title, body) in EXAMPLES.items():
        notes = plot(name, title, body)
        print(f"docs/img/{name}.png", *notes, sep="\n  ")
    print("docs/img/control-lengths.png", *plot_lengths(), sep="\n  ")
    print("docs/img/control-scale.png", *plot_scale(), sep="\n  ")


if __name__ == "__main__":
    main()
