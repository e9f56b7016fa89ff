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


@functools.cache
def plan_of(source: str) -> dict[str, Any]:
    """The plan.json document of a show given as text."""
    return compile_source(source, "show.py").plan.to_json()
