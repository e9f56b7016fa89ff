"""The golden plan's show: exact lines and arcs only (no fitted moveTo), one barrier, a human."""
# A show script: its line numbers are part of the golden plan (src fields).
from ccr import *

scene(width=4, depth=3)
forbiddenArea("trap", color(255, 0, 0), 1, 2, 1.5, 2.5)
referencePoint(color(0, 0, 255), 0, 1.5)

lamp = robot("Lamp", color(255, 220, 140))
dancer = robot("Dancer", human, color(255, 255, 255))
initialPose(lamp, -1, 0.5, north)
initialPose(dancer, 1, 0.5, north)

move(lamp, 0.5)  # ⏱ 0.00–2.91 s
circleRight(lamp, 0.5, 90)  # ⏱ 2.91–6.96 s
move(dancer, 0.3, "!")  # ⏱ 0.00–1.00 s
synchronize()  # ⏱ released 6.96 s; Dancer waits 5.96 s
wait(lamp, 0.5)  # ⏱ 6.96–7.46 s
moveBacking(lamp, 0.2)  # ⏱ 7.46–9.17 s
circleLeftBacking(dancer, 0.5, 45)  # ⏱ 6.96–8.32 s
