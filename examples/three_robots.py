"""The Late Guest: a night in a furniture shop, for three robots and a human performer.

A floor lamp, an armchair and a stool are EV3 robots in costume; the Guest is a dancer. The
shop is dark; the lamp wakes and gathers the furniture, a stranger comes in, the furniture
hesitates, imitates, and finally offers the guest a seat. When the guest leaves, the shop goes
back to sleep.  Stage: 10 x 5 m, x to the right as the audience sees it, y into the stage.

Compile and verify:  ccr compile examples/three_robots.py --verify
"""
from ccr import *

scene(width=10, depth=5)

# The trapdoor downstage centre is opened in the next scene: nobody may stand on it tonight.
forbiddenArea("trapdoor", color(110, 80, 50), -0.7, 0.2, 0.7, 1.0)
# Tape marks for rehearsal: where the lamp stands in the middle of the shop, where the chair waits.
referencePoint(color(255, 230, 150), 0, 3)
referencePoint(color(150, 90, 50), -1.8, 2.7)

# Costumes change the outline (and the chair's car-like gestalt): calibrated types per robot.
lampType = robotType(ev3, name="lamp", footprint={"length": 0.36, "width": 0.36, "offset": 0.0})
chairType = robotType(ev3, name="armchair", min_turn_radius=0.4,
                      footprint={"length": 0.50, "width": 0.45, "offset": 0.05})
stoolType = robotType(ev3, name="stool", footprint={"length": 0.34, "width": 0.34, "offset": 0.02})

lamp = robot("Lamp", lampType, color(255, 220, 140))
chair = robot("Chair", chairType, color(150, 90, 50))
stool = robot("Stool", stoolType, color(90, 140, 200))
guest = robot("Guest", human, color(240, 240, 240))

initialPose(lamp, -3.5, 4, east)       # asleep in the upstage-left corner
initialPose(chair, 3.5, 4, west)       # upstage right, against the back wall
initialPose(stool, 3.5, 1.4, west)     # downstage right, by the shop window
initialPose(guest, -4.6, 1.0, east)    # in the wings, downstage left, still outside


def hesitate(rob, n, step=0.25):
    """A user-defined instruction: a nervous jerk forwards and back, n times; it cannot decide."""
    for _ in range(n):
        move(rob, step, "!")
        moveBacking(rob, step)


def imitate(rob, radius, clockwise, control="+_-"):
    """Copy the guest's pirouette: one full circle, returning exactly to where it started."""
    if clockwise:
        circleRight(rob, radius, 360, control)
    else:
        circleLeft(rob, radius, 360, control)


# --- 1. Nightfall: the lamp wakes up ------------------------------------------------------------
# It stirs twice, unsure, then glides to the middle of the shop and looks at the audience.
hesitate(lamp, 2)
moveTo(lamp, 0, 3, south, "+__-")
synchronize()

# --- 2. The furniture gathers around the light ---------------------------------------------------
# The chair comes along the back wall, the stool along the window; the lamp waits for them.
moveTo(chair, 1.5, 3.8, west)
moveTo(stool, 1.8, 1.4, west, "++__--")
wait(lamp, 1.5)
synchronize()

# --- 3. The late guest ---------------------------------------------------------------------------
# The door opens: the guest walks in, slowly, and stops at a respectful distance. The stool is the
# first to notice and cannot decide whether to approach; the lamp turns once, searching with its
# light; the chair pretends to be just a chair.
maxSpeed(guest, 0.6)
moveTo(guest, -1.8, 1.8, east)
hesitate(stool, 3, 0.2)
circleRight(lamp, 0.5, 360, "+__-")
wait(chair, 3)
synchronize()

# --- 4. The pirouette ----------------------------------------------------------------------------
# The guest turns a pirouette; the chair and the stool copy it, each on its own circle, while the
# lamp stands still and watches.
maxSpeed(guest, std)
imitate(guest, 0.6, clockwise=False, control="__")
imitate(chair, 0.4, clockwise=False)
imitate(stool, 0.4, clockwise=True)
wait(lamp, 2)
synchronize()

# --- 5. The offered seat -------------------------------------------------------------------------
# The chair drives along the back wall, well behind the lamp, and only then turns down to place
# itself upstage of the guest, facing the audience; the stool, shy, backs away to the window.
moveTo(chair, -1.4, 3.8, west)
moveTo(chair, -1.8, 2.7, south, "_-")
moveToBacking(stool, 3.5, 1.4, west, "+_-")
synchronize(chair, guest)
# Only when the chair is in place does the guest turn and step back to sit down, facing the
# audience (smart: forwards and backwards as a person would).
moveTo(guest, -1.8, 2.1, south, smart)
wait(guest, 3)
synchronize()

# --- 6. The lamp comes to look -------------------------------------------------------------------
# The lamp approaches the seated guest, flickers (two nervous jerks) and stays close.
moveTo(lamp, -0.9, 2.6, west, "+_-")
hesitate(lamp, 2, 0.15)
wait(guest, 2)
synchronize()

# --- 7. The guest leaves; the furniture keeps the seat warm --------------------------------------
# The guest gets up and hurries into the wings. Only then does the stool dare to come close: the
# three pieces of furniture end in a tableau around the empty chair, which rocks once. Blackout.
maxSpeed(guest, max)
moveTo(guest, -4.6, 1.0, west, "!")
synchronize()
moveTo(stool, -0.9, 1.8, west, "+__-")
wait(chair, 4)
hesitate(chair, 1, 0.1)
synchronize()
wait(lamp, 2)
