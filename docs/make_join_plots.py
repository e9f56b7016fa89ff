"""Draw the speed through the ``=`` chains of ``docs/paths.md`` before and after matched joins.

    python docs/make_join_plots.py        # writes docs/img/join-speed.png

Each chain is compiled twice through the whole pipeline: as CCR compiles it (every ``moveTo``
next to an ``=`` join meets its neighbour's curvature) and with the joins left free, as before
issue 8 (the fit starts and ends wherever its optimum does, so the curvature jumps at the join
and the profile slows down there).  Both plans' 50 Hz samples are drawn over time.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import ccr.optimize.optimize  # noqa: F401 -- the module, for the patch below
from ccr.compile import compile_source
from ccr.optimize.paths import Joins
from tests.optimize.test_joins import CHAINS, HEADER, join_speeds

OUT = Path(__file__).resolve().parent / "img"
_OPTIMIZE = sys.modules["ccr.optimize.optimize"]


@contextmanager
def free_joins() -> Iterator[None]:
    """Compile as before issue 8: no moveTo is told its neighbours' curvature."""
    saved = _OPTIMIZE.join_curvatures
    vars(_OPTIMIZE)["join_curvatures"] = lambda *_: Joins()
    try:
        yield
    finally:
        vars(_OPTIMIZE)["join_curvatures"] = saved


def main() -> None:
    """Draw both chains, before and after, and print the join speeds."""
    shown = {"reference-max": "reference chain at maxSpeed(max)", "turning": "turning chain at the standard speed"}
    fig, axes = plt.subplots(len(shown), 1, figsize=(9, 6.4), dpi=110)
    for ax, (name, title) in zip(axes, shown.items(), strict=True):
        with free_joins():
            before = compile_source(HEADER + CHAINS[name], f"{name}.py").plan
        after = compile_source(HEADER + CHAINS[name], f"{name}.py").plan
        runs = ((before, "before: free fits, curvature jumps", ":"), (after, "after: matched joins", "-"))
        for plan, label, style in runs:
            smp = plan.robots[0].samples
            ax.plot(smp.t, np.abs(smp.v), ls=style, lw=1.6, label=label)
            for joint, speed, asked in join_speeds(plan):
                when = label.split(":")[0]
                print(f"{name} {when}: {joint} {speed:.3f} m/s of {asked:.3f} ({100 * speed / asked:.0f} %)")
        for planned in after.robots[0].segments[:-1]:
            ax.axvline(planned.t_end, color="#999999", lw=0.8, ls="--")
        rtype = after.robots[0].decl.type
        set_speed = after.robots[0].segments[0].segment.speed.max_speed
        ax.axhline(set_speed, color="#555555", lw=0.8, ls="-.", label="set speed")
        ax.set_ylim(0.0, rtype.max_speed * 1.1)
        ax.set_xlim(0.0, max(before.duration, after.duration))
        ax.set_title(f"{title}: path speed |v| ('=' joins dashed)", fontsize=10)
        ax.set_ylabel("speed (m/s)")
        ax.legend(loc="lower center", fontsize=7, ncols=3)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    OUT.mkdir(exist_ok=True)
    fig.savefig(OUT / "join-speed.png")
    plt.close(fig)
    print(f"wrote {OUT / 'join-speed.png'}")


if __name__ == "__main__":
    main()
