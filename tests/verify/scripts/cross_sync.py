from ccr import *

scene(width=12, depth=12)
a = robot("A", color(255, 0, 0))
b = robot("B", color(0, 0, 255))
initialPose(a, -5, 6, east)
initialPose(b, 0, 0.1, north)
move(a, 4)
move(b, 4)
synchronize(a, b)
move(a, 6)
move(b, 7)
