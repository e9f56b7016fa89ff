"""The reference's smooth concatenation with "=": a straight, a quarter circle and a straight."""
from ccr import *

scene(width=10, depth=5)

nille = robot("Nille", color(255, 128, 128))
initialPose(nille, hsw / 2, 0, north)
moveTo(nille, hsw / 2, 3, north, "=")
circleRight(nille, 1, 90, "=")
moveTo(nille, hsw / 2 + 2, 4, east, "=")
