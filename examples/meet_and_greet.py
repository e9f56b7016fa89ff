"""The reference's `meetAndGreat`: two robots meet beside a point and mirror each other."""
from ccr import *

scene(width=10, depth=5)


def meetAndGreat(r1, r2, x, y):  # the reference's spelling
    """r1 arrives from the left, r2 from the right; when both are there they bow and retreat."""
    moveTo(r1, x - 1, y, east)
    moveTo(r2, x + 1, y, west)
    synchronize(r1, r2)
    moveTo(r1, x - 0.25, y, east)
    moveTo(r2, x + 0.25, y, west)
    wait(r1, 1)
    wait(r2, 1)
    moveToBacking(r1, x - 1, y, east)
    moveToBacking(r2, x + 1, y, west)
    wait(r1, 0.5)
    wait(r2, 0.5)


nille = robot("Nille", color(255, 128, 128))
frederik = robot("Frederik", color(128, 128, 255))
initialPose(nille, -hsw + 1, 1, north)
initialPose(frederik, hsw - 1, 1, north)

meetAndGreat(nille, frederik, 0, sd / 2)
