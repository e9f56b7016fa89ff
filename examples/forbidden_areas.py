"""The reference's scene furniture: a grid, reference points and two forbidden areas.

Nille's route crosses the purple area on purpose: `ccr compile --verify` warns about it.
"""
from ccr import *

scene(width=10, depth=5)

grid()
referencePoint(color(255, 0, 0), hsw / 2, sd / 2)
referencePoint(color(0, 255, 0), -hsw / 2, sd / 2)
forbiddenArea("green stuff", color(192, 255, 192), -hsw + 0.5, sd - 1.75, -hsw + 3, sd - 2)
forbiddenArea("purple stuff", color(192, 192, 255), 0.5, 0.5, hsw - 2, 1)

nille = robot("Nille", color(255, 128, 128))
initialPose(nille, 0, 0.75, east)
moveTo(nille, hsw - 1, 2, north)
moveTo(nille, -hsw + 2, sd - 1, west)
