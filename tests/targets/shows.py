"""Small shows for the target tests, compiled once per session."""

from __future__ import annotations

import functools
from typing import Any

from ccr.compile import compile_source

#: Forwards, a curve, backing, a barrier with a human, and a hard stop: every kind of hold.
SHORT = '''
from ccr import *
scene(width=4, depth=3)
bot = robot("Bot", ev3, color(200, 100, 50))
initialPose(bot, -1, 1, east)
move(bot, 0.35, "!")
circleLeft(bot, 0.3, 90)
moveBacking(bot, 0.25)
'''

#: Two robots and a human meeting at barriers.
DUET = '''
from ccr import *
scene(width=6, depth=4)
a = robot("A", ev3, color(200, 100, 50))
b = robot("B", ev3, color(50, 100, 200))
h = robot("H", human, color(240, 240, 240))
initialPose(a, -2, 1, east)
initialPose(b, 2, 3, west)
initialPose(h, 0, 0.5, north)
moveTo(a, -0.5, 1.5, east)
move(b, 0.6, "+=")
circleRight(b, 0.4, 180, "=_-")
synchronize()
moveToBacking(a, -1.5, 1.2, east)
moveTo(h, 0, 1.2, north)
synchronize(a, b)
circleLeft(a, 0.35, 360)
moveBacking(b, 0.3, "!")
'''


def side_by_side(
    legs: list[tuple[float | None, float | None]], width: float = 4, start_x: float = -1
) -> str:
    """Two robots, A and B, side by side facing east (at y 1 and 2), driving ``legs`` of
    ``(A's move, B's move)`` in metres (None: that one does not move) with a ``synchronize()``
    between two legs.  The script's lines do not depend on the numbers: its first barrier is on
    line 10 when both robots drive the first leg (as the tests that name the line expect)."""
    lines = [
        "",
        "from ccr import *",
        f"scene(width={width:g}, depth=3)",
        'a = robot("A", ev3, color(200, 100, 50))',
        'b = robot("B", ev3, color(50, 100, 200))',
        f"initialPose(a, {start_x:g}, 1, east)",
        f"initialPose(b, {start_x:g}, 2, east)",
    ]
    for k, (a_move, b_move) in enumerate(legs):
        if k:
            lines.append("synchronize()")
        lines += [f"move({name}, {move:g})" for name, move in (("a", a_move), ("b", b_move)) if move is not None]
    return "\n".join(lines) + "\n"


@functools.cache
def plan_of(source: str) -> dict[str, Any]:
    """The plan.json document of a show given as text."""
    return compile_source(source, "show.py").plan.to_json()
