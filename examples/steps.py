"""The reference's user-defined instruction `steps`: hesitate, then flee to the back."""
from ccr import *

scene(width=10, depth=5)


def steps(rob, n):
    """Step back and forth 30 cm, n times: the robot appears undetermined."""
    for _ in range(n):
        move(rob, 0.3)
        moveBacking(rob, 0.3)


nille = robot("Nille", color(255, 128, 128))
initialPose(nille, -2, 3, east)

moveTo(nille, 0, 1, south)
steps(nille, 7)
moveToBacking(nille, 0, sd - 1, south, "+++++!")
