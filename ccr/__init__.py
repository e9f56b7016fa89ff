"""CCR: compiler, verifier and simulator for CCRScript.

A show script starts with ``from ccr import *``; that brings in exactly the vocabulary of the
language reference (see ``__all__``).  Library users call :func:`ccr.compile.compile_file`.
"""

from ccr.frontend.units import COMPASS as _COMPASS
from ccr.frontend.units import MAX as max
from ccr.frontend.units import STD as std
from ccr.frontend.vocabulary import (
    acceleration,
    backward,
    circleLeft,
    circleLeftBacking,
    circleRight,
    circleRightBacking,
    color,
    deceleration,
    ev3,
    forbiddenArea,
    forward,
    grid,
    hsw,
    human,
    initialPose,
    loadRobotType,
    m,
    maxSpeed,
    move,
    moveBacking,
    moveTo,
    moveToBacking,
    pose,
    referencePoint,
    robot,
    robotType,
    scene,
    sd,
    smart,
    sw,
    synchronize,
    wait,
)

north = _COMPASS["north"]
nne = _COMPASS["nne"]
northEast = _COMPASS["northEast"]
ene = _COMPASS["ene"]
east = _COMPASS["east"]
ese = _COMPASS["ese"]
southEast = _COMPASS["southEast"]
sse = _COMPASS["sse"]
south = _COMPASS["south"]
ssw = _COMPASS["ssw"]
southWest = _COMPASS["southWest"]
wsw = _COMPASS["wsw"]
west = _COMPASS["west"]
wnw = _COMPASS["wnw"]
northWest = _COMPASS["northWest"]
nnw = _COMPASS["nnw"]

__all__ = [
    "acceleration",
    "backward",
    "circleLeft",
    "circleLeftBacking",
    "circleRight",
    "circleRightBacking",
    "color",
    "deceleration",
    "east",
    "ene",
    "ese",
    "ev3",
    "forbiddenArea",
    "forward",
    "grid",
    "hsw",
    "human",
    "initialPose",
    "loadRobotType",
    "m",
    "max",
    "maxSpeed",
    "move",
    "moveBacking",
    "moveTo",
    "moveToBacking",
    "nne",
    "nnw",
    "north",
    "northEast",
    "northWest",
    "pose",
    "referencePoint",
    "robot",
    "robotType",
    "scene",
    "sd",
    "smart",
    "south",
    "southEast",
    "southWest",
    "sse",
    "ssw",
    "std",
    "sw",
    "synchronize",
    "wait",
    "west",
    "wnw",
    "wsw",
]
