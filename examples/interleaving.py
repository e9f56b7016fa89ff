"""The reference's interleaving example: two robots moving in parallel (section 3.3.3).

Grouping each robot's instructions together (see interleaving_grouped.py) gives the same plan.
"""
from ccr import *

scene(width=10, depth=5)

nille = robot("Nille", color(255, 128, 128))
frederik = robot("Frederik", color(128, 128, 255))

initialPose(nille, hsw / 2, 0, north)
initialPose(frederik, -hsw / 2, 0, north)
moveTo(nille, hsw / 2, 3, north)
moveTo(frederik, -hsw / 2, 3, north)
moveTo(nille, hsw / 2 + 2, 3, east)
moveTo(frederik, -hsw / 2 + 2, 3, east)
