"""The reference's two-robot opening: place Nille and Frederik, then send them across the stage."""
from ccr import *

scene(width=10, depth=5)

nille = robot("Nille", color(255, 128, 128))
frederik = robot("Frederik", color(128, 128, 255))

initialPose(nille, hsw / 2 + 1, sd / 4, west)
initialPose(frederik, hsw / 2, sd / 4 + 1, south)

moveTo(nille, -hsw / 2, sd / 2, south)
moveToBacking(frederik, pose(hsw / 2 - 1, sd / 2 + 1, south))
move(nille, 1)
move(frederik, 0.5)
circleRight(nille, 1, 90)
circleLeftBacking(frederik, 1, 90)
synchronize()
moveTo(nille, -hsw / 2, sd / 2, south, "++__++____---!")
wait(frederik, 2)
