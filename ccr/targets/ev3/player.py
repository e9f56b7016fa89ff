#!/usr/bin/env python3
"""CCR's on-robot player: plays one robot's table (``ccr-ev3-table`` version 1) on an EV3.

Shipped as one file (``ccr_player.py``) next to the tables that ``ccr ev3 export`` writes.  Runs on
ev3dev-stretch: Python 3.5, the standard library and python-ev3dev2 only (no f-strings, no
variable annotations; types are in comments).  The same ``Controller`` class runs inside CCR's
simulator, so the simulator measures this code and not a copy.

    python3 ccr_player.py TABLE [--sysfs ROOT] [--log FILE] [--fixes PORT]
    python3 ccr_player.py --listen HOST:PORT --key KEYFILE [--sysfs ROOT] [--log FILE] [--cache DIR]

The first form plays the table alone (barriers release at their planned times); the second waits
for a conductor (``ccr run``) and plays what it sends, over the stage protocol of
docs/stage-protocol.md (the ``Channel`` class below; the conductor imports this module for it).

Each 20 ms period (timed with ``time.monotonic()``) the player reads both encoders (and the gyro
where fitted), updates its pose estimate, advances a reference clock and sends wheel speeds
through the motors' own speed regulation (``speed_sp`` + ``run-forever``).  The control law, the
reference clock and the pose filter are described in docs/ev3-player.md.  The motors are stopped
whenever the player ends: at the end of the show, on an error, on Ctrl-C and on SIGTERM.
"""

import argparse
import binascii
import hashlib
import hmac
import json
import math
import os
import select
import signal
import socket
import struct
import sys
import threading
import time
from typing import Any, Callable, Dict, List, Optional, Tuple  # noqa: F401 -- used in type comments

TABLE_FORMAT = "ccr-ev3-table"
TABLE_VERSION = 1

#: Controller defaults; a table's ``controller`` object may override any of them.
DEFAULT_GAINS = {
    # Tracking law (Kanayama form): v = v_r cos(e_th) + k_x e_x,
    # omega = omega_r + v_r k_y e_y + max(|v_r|, v_floor) k_theta sin(e_th).
    "k_x": 4.0,  # 1/s
    "k_y": 120.0,  # 1/m^2
    "k_theta": 14.0,  # 1/m
    "v_floor": 0.05,  # m/s: keeps heading correction alive while a move starts or stops
    # Feed-forward is read this far ahead of the reference: the motors' lag plus actuation latency.
    "lead": 0.06,  # s
    # The tracking law may change a wheel's speed this many times faster than the type's
    # acceleration limit: a plan that brakes at the limit leaves feedback no room otherwise.
    "accel_margin": 1.5,
    # Reference clock: full speed while the robot is less than slow_from behind, stopped at
    # slow_from + slow_span; the clock's rate changes by at most 1 / rate_time per second.
    "slow_from": 0.004,  # m
    "slow_span": 0.02,  # m
    "rate_time": 0.25,  # s
    # Settle phase at stops, barriers and the end.
    "settle_position": 0.004,  # m: target; a stop is accepted within tolerance_position
    "settle_heading": 0.4,  # deg
    "accept_position": 0.007,  # m: ... or within these for accept_time
    "accept_heading": 0.7,  # deg
    "accept_time": 0.25,  # s
    "tolerance_position": 0.01,  # m
    "tolerance_heading": 1.0,  # deg
    "settle_stop_timeout": 1.5,  # s at an ordinary stop
    "settle_hold_timeout": 4.0,  # s before a barrier and at the end
    "settle_k_x": 5.0,  # 1/s
    "settle_k_theta": 5.0,  # 1/s
    "settle_k_y": 60.0,  # 1/m^2 (times v)
    "settle_speed": 0.06,  # m/s
    "settle_turn": 30.0,  # deg/s
    "settle_still_time": 0.08,  # s on the mark before a stop counts as settled
    # Wheel gain estimate: measured / commanded wheel travel over this averaging time, within
    # [1 - gain_range, 1 + gain_range]; commands are divided by it.
    "gain_time": 1.5,  # s
    "gain_range": 0.25,
    "gain_min_travel": 20.0,  # deg of commanded travel in the window before the estimate counts
    # Pose filter.
    "slip_sigma": 0.1,  # relative std of each wheel's travel (slip, tyre wear)
    "still_time": 0.3,  # s without an encoder count before the robot counts as standing
    "gyro_warmup": 10.0,  # s standing still before the show when a gyro is fitted
    "gyro_time": 0.1,  # s: how fast the heading follows the gyro's angle
    "gyro_sigma": 0.5,  # deg: the gyro angle's error (whole-degree steps, noise)
    "gyro_bias_time": 60.0,  # s: memory of the gyro bias learnt at standstill
    "fix_sigma_position": 0.01,  # m
    "fix_sigma_heading": 1.0,  # deg
    "fix_history": 2.0,  # s of pose history kept to place late fixes
}

STOP = "stop"
BARRIER = "barrier"
END = "end"


class PlayerError(Exception):
    """A problem the technician must fix; its message is one sentence."""


# --- angles -----------------------------------------------------------------------------------


def compass_to_math(heading_deg):
    # type: (float) -> float
    """Compass degrees (north = +y = 0, clockwise) to mathematical radians (+x = 0, anticlockwise)."""
    return math.radians(90.0 - heading_deg)


def math_to_compass(theta):
    # type: (float) -> float
    """Mathematical radians back to compass degrees in [0, 360)."""
    return (90.0 - math.degrees(theta)) % 360.0


def wrap(angle):
    # type: (float) -> float
    """An angle in radians folded into [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


# --- the table --------------------------------------------------------------------------------


class Table(object):
    """One robot's part of the show, checked and unpacked from a ``ccr-ev3-table`` document."""

    def __init__(self, doc, where="table"):
        # type: (object, str) -> None
        if not isinstance(doc, dict):
            raise PlayerError("%s is not a CCR table (expected a JSON object)." % where)
        if doc.get("format") != TABLE_FORMAT:
            raise PlayerError("%s is not a CCR table (format %r, expected %r)." % (
                where, doc.get("format"), TABLE_FORMAT))
        if doc.get("version") != TABLE_VERSION:
            raise PlayerError("%s has table version %r but this player reads version %d; export it again "
                              "with the CCR that made this player." % (where, doc.get("version"), TABLE_VERSION))
        try:
            self.robot = str(doc["robot"])
            self.dt = float(doc["dt"])
            rtype = doc["type"]
            cal = doc["calibration"]
            hw = doc["hardware"]
            self.type_name = str(rtype["name"])
            self.max_wheel_speed = float(rtype["max_wheel_speed"])
            self.max_wheel_acceleration = float(rtype["max_wheel_acceleration"])
            self.wheel_diameter_left = float(cal["wheel_diameter_left"])
            self.wheel_diameter_right = float(cal["wheel_diameter_right"])
            self.track_width = float(cal["track_width"])
            self.left_port = str(hw.get("left_port", "B"))
            self.right_port = str(hw.get("right_port", "C"))
            self.left_polarity = str(hw.get("left_polarity", "normal"))
            self.right_polarity = str(hw.get("right_polarity", "normal"))
            gyro = hw.get("gyro_port")
            self.gyro_port = None if gyro is None else str(gyro)
            pose = doc["initial_pose"]
            self.initial_pose = (float(pose["x"]), float(pose["y"]), float(pose["heading"]))
            smp = doc["samples"]
            self.x = [float(v) for v in smp["x"]]
            self.y = [float(v) for v in smp["y"]]
            self.heading = [float(v) for v in smp["heading"]]
            self.v = [float(v) for v in smp["v"]]
            self.omega = [float(v) for v in smp["omega"]]
            self.holds = []  # type: list
            for seg in doc["segments"]:
                if seg["stops"]:
                    self.holds.append(Hold(float(seg["t_end"]), STOP, int(seg["index"]), None, 0.0))
            for bar in doc["barriers"]:
                self.holds.append(Hold(float(bar["t_arrive"]), BARRIER, None, int(bar["index"]),
                                       float(bar["t_release"])))
            self.duration = float(doc["duration"])
            self.segments = [(int(s["index"]), float(s["t_start"]), float(s["t_end"])) for s in doc["segments"]]
            gains = dict(DEFAULT_GAINS)
            for key, value in doc.get("controller", {}).items():
                if key not in DEFAULT_GAINS:
                    raise PlayerError("%s sets an unknown controller gain %r." % (where, key))
                gains[key] = float(value)
            self.gains = gains
        except PlayerError:
            raise
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise PlayerError("%s is damaged or incomplete (%s: %s); export it again." % (
                where, type(exc).__name__, exc))
        n = len(self.x)
        if n == 0 or not all(len(a) == n for a in (self.y, self.heading, self.v, self.omega)):
            raise PlayerError("%s has sample arrays of different lengths; export it again." % where)
        if self.dt <= 0 or self.track_width <= 0 or self.wheel_diameter_left <= 0 or self.wheel_diameter_right <= 0:
            raise PlayerError("%s has a non-positive dt, wheel diameter or track width." % where)
        for polarity in (self.left_polarity, self.right_polarity):
            if polarity not in ("normal", "inversed"):
                raise PlayerError("%s has motor polarity %r; use 'normal' or 'inversed'." % (where, polarity))
        self.holds.sort(key=lambda h: (h.t, 0 if h.kind == STOP else 1))
        # The end of the show is the last hold: settle there, then stop.
        self.holds.append(Hold(self.duration, END, None, None, 0.0))

    def reference(self, t):
        # type: (float) -> tuple
        """The planned (x, y, theta rad, v m/s, omega rad/s anticlockwise) at show time ``t``."""
        pos = t / self.dt
        last = len(self.x) - 1
        if pos <= 0:
            i, f = 0, 0.0
        elif pos >= last:
            i, f = last, 0.0
        else:
            i = int(pos)
            f = pos - i
        j = min(i + 1, last)
        x = self.x[i] + f * (self.x[j] - self.x[i])
        y = self.y[i] + f * (self.y[j] - self.y[i])
        dh = (self.heading[j] - self.heading[i] + 180.0) % 360.0 - 180.0
        theta = compass_to_math(self.heading[i] + f * dh)
        v = self.v[i] + f * (self.v[j] - self.v[i])
        omega = -math.radians(self.omega[i] + f * (self.omega[j] - self.omega[i]))
        return x, y, theta, v, omega

    def segment_index(self, t):
        # type: (float) -> int
        """The index of the segment planned at show time ``t`` (-1 before the first)."""
        found = -1
        for index, start, _end in self.segments:
            if start <= t:
                found = index
            else:
                break
        return found


class Hold(object):
    """A point where the reference clock stops: a stop, a barrier arrival or the end."""

    def __init__(self, t, kind, segment, barrier, release):
        # type: (float, str, object, object, float) -> None
        self.t = t
        self.kind = kind
        self.segment = segment
        self.barrier = barrier
        self.release = release


def load_table(path):
    # type: (str) -> Table
    """Read and check the table file at ``path``."""
    try:
        with open(path, "r") as handle:
            doc = json.load(handle)
    except (OSError, IOError) as exc:
        raise PlayerError("cannot read the table %s (%s)." % (path, exc.strerror or exc))
    except ValueError as exc:
        raise PlayerError("the table %s is not valid JSON (%s); export it again." % (path, exc))
    return Table(doc, path)


# --- the pose filter --------------------------------------------------------------------------


def _mat_mul(a, b):
    # type: (list, list) -> list
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def _transpose(a):
    # type: (list) -> list
    return [[a[j][i] for j in range(3)] for i in range(3)]


def _inverse(a):
    # type: (list) -> list
    (p, q, r), (s, t, u), (v, w, x) = a
    det = p * (t * x - u * w) - q * (s * x - u * v) + r * (s * w - t * v)
    inv = [[t * x - u * w, r * w - q * x, q * u - r * t],
           [u * v - s * x, p * x - r * v, r * s - p * u],
           [s * w - t * v, q * v - p * w, p * t - q * s]]
    return [[c / det for c in row] for row in inv]


class PoseFilter(object):
    """Pose from wheel encoders, fused with a gyro and with late external fixes.

    Prediction integrates the wheels' travel (midpoint rule); its covariance grows with each
    wheel's travel (``slip_sigma``).  With a gyro, the heading is a complementary filter: the
    encoders give the fast part, the gyro's angle (less the drift learnt while the wheels stand
    still) pulls the estimate with time constant ``gyro_time``, so slip cannot turn the estimate
    away for long and the gyro's whole-degree steps are smoothed.  A fix (x, y, heading taken at
    time t) is an extended-Kalman update against the estimate stored for time t; the correction is
    carried to the present by rotating the displacement since t by the heading correction.
    """

    def __init__(self, table, pose):
        # type: (Table, Tuple[float, float, float]) -> None
        g = table.gains
        self.gains = g
        self.table = table
        self.x, self.y, self.theta = pose
        self.cov = [[1e-6, 0.0, 0.0], [0.0, 1e-6, 0.0], [0.0, 0.0, 1e-6]]
        self.left = None  # type: Optional[float]
        self.right = None  # type: Optional[float]
        self.gyro = None  # type: Optional[float]
        self.gyro_zero = 0.0  # math heading (rad) at gyro angle 0, drift removed
        self.gyro_drift = 0.0  # deg the gyro has counted without the robot turning
        self.gyro_bias = 0.0  # deg/s, learnt while still
        # Until the robot first moves, the gyro's zero follows the estimate (the initial pose).
        self.gyro_anchored = False
        # The bias is the slope of a straight line through the gyro's readings while the robot
        # stands: each standstill its own intercept, one slope for all (forgotten slowly). The
        # pooled sums are the past standstills'; the window sums the current one's (times from
        # its start, so the sums stay small).
        self.bias_sxx = 0.0  # s^2
        self.bias_sxy = 0.0  # deg s
        self.window = None  # type: Optional[List[float]]  # [start, drift at start, n, St, Sg, Stt, Stg]
        self.still_time = 0.0
        self.history = []  # type: List[Tuple[float, float, float, float]]
        self.fixes_used = 0
        # Only fixes need the covariance; without them the brick saves the matrix work.
        self.with_covariance = False

    def predict(self, now, dt, left_deg, right_deg, gyro_deg):
        # type: (float, float, float, float, Optional[float]) -> None
        """Advance by the encoder readings (degrees) and, if given, the gyro angle (compass degrees)."""
        g = self.gains
        if self.left is None or self.right is None:
            self.left, self.right = left_deg, right_deg
            if gyro_deg is not None:
                self.gyro = gyro_deg
                self.gyro_zero = self.theta + math.radians(gyro_deg)
            self._remember(now)
            return
        table = self.table
        dl = (left_deg - self.left) * math.pi * table.wheel_diameter_left / 360.0
        dr = (right_deg - self.right) * math.pi * table.wheel_diameter_right / 360.0
        wheels_still = left_deg == self.left and right_deg == self.right
        self.left, self.right = left_deg, right_deg
        ds = 0.5 * (dl + dr)
        dtheta = (dr - dl) / table.track_width
        alpha = 0.0
        if gyro_deg is not None and self.gyro is not None:
            self.gyro = gyro_deg
            self.still_time = self.still_time + dt if wheels_still else 0.0
            if self.still_time > g["still_time"]:
                # No encoder count for a while: the robot stands, so the gyro's readings lie on
                # a line whose slope is the bias.  (A single period without a count is only a
                # slow wheel.)
                turned = self._stand(now, dt, gyro_deg)
                if not self.gyro_anchored:
                    # Before the show the heading is the initial pose's: the gyro's zero is
                    # placed by the readings' average, not by one whole-degree reading.
                    self.gyro_zero = self.theta + dtheta + math.radians(turned)
            else:
                self._close_window()
                self.gyro_drift += self.gyro_bias * dt
                turned = gyro_deg - self.gyro_drift
                if not wheels_still:
                    self.gyro_anchored = True
            if self.gyro_anchored:
                gyro_theta = self.gyro_zero - math.radians(turned)
                alpha = min(1.0, dt / g["gyro_time"])
                dtheta += alpha * wrap(gyro_theta - (self.theta + dtheta))
        mid = self.theta + 0.5 * dtheta
        c, s = math.cos(mid), math.sin(mid)
        self.x += ds * c
        self.y += ds * s
        self.theta = wrap(self.theta + dtheta)
        if self.with_covariance:
            self._propagate(ds, c, s, dl, dr, alpha)
        self._remember(now)

    def _stand(self, now, dt, gyro_deg):
        # type: (float, float, float) -> float
        """One period standing still: learn the bias; the angle (deg) the gyro says was turned.

        Each reading is a whole degree (plus noise), so neither one reading nor the angle counted
        between two of them says much; a least-squares line through every reading of the
        standstill does.  While the robot stands the drift advances with the fitted slope from
        the standstill's start, and the angle turned is the line's value at that start less the
        drift then: it does not move while the robot does not, and carries no single reading's
        rounding into the next move.
        """
        g = self.gains
        keep = math.exp(-dt / g["gyro_bias_time"])
        self.bias_sxx *= keep
        self.bias_sxy *= keep
        w = self.window
        if w is None:
            w = self.window = [now, self.gyro_drift, 0.0, 0.0, 0.0, 0.0, 0.0]
        t = now - w[0]
        w[2] += 1.0
        w[3] += t
        w[4] += gyro_deg
        w[5] += t * t
        w[6] += t * gyro_deg
        sxx, sxy = self._window_sums()
        if self.bias_sxx + sxx > 0.0:
            self.gyro_bias = (self.bias_sxy + sxy) / (self.bias_sxx + sxx)
        self.gyro_drift = w[1] + self.gyro_bias * t
        mean_t, mean_g = w[3] / w[2], w[4] / w[2]
        return mean_g - self.gyro_bias * mean_t - w[1]

    def _window_sums(self):
        # type: () -> Tuple[float, float]
        """The current standstill's centred sums (S_tt, S_tg) of the bias line."""
        w = self.window
        if w is None or w[2] < 2.0:
            return 0.0, 0.0
        n = w[2]
        return w[5] - w[3] * w[3] / n, w[6] - w[3] * w[4] / n

    def _close_window(self):
        # type: () -> None
        """The robot moves again: the standstill's readings join the pooled bias line."""
        if self.window is not None:
            sxx, sxy = self._window_sums()
            self.bias_sxx += sxx
            self.bias_sxy += sxy
            self.window = None

    def place(self, x, y, theta):
        # type: (float, float, float) -> None
        """The robot stands at (x, y, theta) (a rehearsal's start): the gyro agrees from now on."""
        if self.gyro is not None:
            self.gyro_zero += wrap(theta - self.theta)
        self.x, self.y, self.theta = x, y, theta

    def _propagate(self, ds, c, s, dl, dr, alpha):
        # type: (float, float, float, float, float, float) -> None
        """Covariance: F P F^T + Q, with wheel-travel noise mapped through the kinematics."""
        g = self.gains
        table = self.table
        f = [[1.0, 0.0, -ds * s], [0.0, 1.0, ds * c], [0.0, 0.0, 1.0]]
        sig = g["slip_sigma"]
        vl = (sig * dl) ** 2 + 1e-12
        vr = (sig * dr) ** 2 + 1e-12
        b = table.track_width
        j = [[0.5 * c, 0.5 * c], [0.5 * s, 0.5 * s], [-1.0 / b, 1.0 / b]]
        q = [[j[i][0] * j[k][0] * vl + j[i][1] * j[k][1] * vr for k in range(3)] for i in range(3)]
        p = _mat_mul(_mat_mul(f, self.cov), _transpose(f))
        p = [[p[i][k] + q[i][k] for k in range(3)] for i in range(3)]
        if alpha > 0:
            # The gyro's pull shrinks the heading's uncertainty towards the gyro's own.
            for i in range(3):
                p[i][2] *= 1.0 - alpha
                p[2][i] *= 1.0 - alpha
            # ... but never below it: the gyro's angle carries its whole-degree steps and drift.
            p[2][2] = max(p[2][2] + (alpha * math.radians(g["gyro_sigma"])) ** 2, math.radians(g["gyro_sigma"]) ** 2)
        self.cov = p

    def _remember(self, now):
        # type: (float) -> None
        self.history.append((now, self.x, self.y, self.theta))
        horizon = now - self.gains["fix_history"]
        while len(self.history) > 1 and self.history[0][0] < horizon:
            self.history.pop(0)

    def fix(self, taken, x, y, heading_deg):
        # type: (float, float, float, float) -> bool
        """Fuse an external pose fix taken at monotonic time ``taken``; False if it is too old."""
        if not self.history or taken < self.history[0][0]:
            return False
        past = self.history[-1]
        for record in self.history:
            if record[0] >= taken:
                past = record
                break
        _t, px, py, ptheta = past
        sp = self.gains["fix_sigma_position"] ** 2
        sh = math.radians(self.gains["fix_sigma_heading"]) ** 2
        r = [[sp, 0.0, 0.0], [0.0, sp, 0.0], [0.0, 0.0, sh]]
        p = self.cov
        s = [[p[i][k] + r[i][k] for k in range(3)] for i in range(3)]
        gain = _mat_mul(p, _inverse(s))
        innovation = [x - px, y - py, wrap(compass_to_math(heading_deg) - ptheta)]
        delta = [sum(gain[i][k] * innovation[k] for k in range(3)) for i in range(3)]
        # Carry the correction to now: the displacement since the fix turns with the heading fix.
        c, sn = math.cos(delta[2]), math.sin(delta[2])
        moved = []
        for record in self.history:
            if record[0] < taken:
                continue
            hx, hy = record[1] - px, record[2] - py
            moved.append((record[0], px + delta[0] + c * hx - sn * hy, py + delta[1] + sn * hx + c * hy,
                          wrap(record[3] + delta[2])))
        ox, oy = self.x - px, self.y - py
        self.x = px + delta[0] + c * ox - sn * oy
        self.y = py + delta[1] + sn * ox + c * oy
        self.theta = wrap(self.theta + delta[2])
        self.gyro_zero += delta[2]  # the gyro now agrees with the corrected heading
        # Joseph form: stays symmetric and positive definite whatever the gain.
        ikh = [[(1.0 if i == k else 0.0) - gain[i][k] for k in range(3)] for i in range(3)]
        krk = _mat_mul(_mat_mul(gain, r), _transpose(gain))
        joseph = _mat_mul(_mat_mul(ikh, p), _transpose(ikh))
        self.cov = [[joseph[i][k] + krk[i][k] for k in range(3)] for i in range(3)]
        self.history = moved or self.history[-1:]
        self.fixes_used += 1
        return True

    def pose(self):
        # type: () -> Tuple[float, float, float]
        """The estimate (x, y, theta in radians, anticlockwise from +x)."""
        return self.x, self.y, self.theta


# --- the controller ---------------------------------------------------------------------------


class WheelGain(object):
    """Each wheel's speed-regulation gain, measured: encoder travel / commanded travel.

    A wheel that turns 8 % slower than commanded (a weak motor, a dragging axle, a low battery)
    would otherwise need a standing tracking error to make up for it.  The commands the motors
    act on now were sent ``lead`` seconds ago; both travels decay with ``gain_time``.
    """

    def __init__(self, gains):
        # type: (dict) -> None
        self.gains = gains
        self.left = 1.0
        self.right = 1.0
        self.measured = [0.0, 0.0]
        self.commanded = [0.0, 0.0]
        self.previous = None  # type: Optional[Tuple[float, float]]

    def update(self, now, dt, left_deg, right_deg, acting):
        # type: (float, float, float, float, tuple) -> None
        """Add one period: encoder positions now and the speeds the motors acted on."""
        if self.previous is None or dt <= 0:
            self.previous = (left_deg, right_deg)
            return
        g = self.gains
        keep = math.exp(-dt / g["gain_time"])
        moved = (left_deg - self.previous[0], right_deg - self.previous[1])
        self.previous = (left_deg, right_deg)
        estimates = []
        for i in range(2):
            speed = acting[i]
            sign = 1.0 if speed >= 0 else -1.0
            self.measured[i] = keep * self.measured[i] + sign * moved[i]
            self.commanded[i] = keep * self.commanded[i] + abs(speed) * dt
            if self.commanded[i] >= g["gain_min_travel"]:
                ratio = self.measured[i] / self.commanded[i]
                estimates.append(max(1.0 - g["gain_range"], min(1.0 + g["gain_range"], ratio)))
            else:
                estimates.append(self.left if i == 0 else self.right)
        self.left, self.right = estimates[0], estimates[1]


class Command(object):
    """Wheel speeds for one period, deg/s of wheel rotation, positive driving forward."""

    def __init__(self, left, right):
        # type: (float, float) -> None
        self.left = left
        self.right = right


class Controller(object):
    """The player's brain: one ``step`` per control period, no I/O.

    ``step(now, left, right, gyro)`` takes the monotonic time and the encoder positions (degrees;
    the gyro angle in compass degrees or None) and returns a ``Command``.  ``release`` decides
    when a barrier lets the robot go: by default at its planned release time (a robot alone on a
    test bench); a conductor (or the simulator) passes its own.
    """

    def __init__(self, table, release=None):
        # type: (Table, Optional[Callable[[Any, float, float], bool]]) -> None
        self.table = table
        self.gains = table.gains
        x, y, heading = table.initial_pose
        self.filter = PoseFilter(table, (x, y, compass_to_math(heading)))
        self.release = release if release is not None else self._planned_release  # type: Callable[[Any, float, float], bool]
        self.t0 = None  # type: Optional[float]
        self.last = 0.0
        self.tau = 0.0
        self.rate = 1.0
        self.hold_index = 0
        self.mode = "track"  # track, settle, wait, done
        self.mode_since = 0.0
        self.still_since = 0.0
        self.good_since = 0.0
        self.cmd_left = 0.0
        self.cmd_right = 0.0
        self.finished = False
        self.events = []  # type: list
        self.record = {}  # type: dict
        self.sent = []  # type: list
        self.wheel_gain = WheelGain(self.gains)

    @staticmethod
    def _planned_release(barrier, show_time, release_at):
        # type: (Any, float, float) -> bool
        return show_time >= release_at

    def show_time(self, now):
        # type: (float) -> float
        """Seconds since the show started for this robot."""
        return now - self.t0 if self.t0 is not None else 0.0

    def waiting_at(self):
        # type: () -> object
        """The barrier index this robot waits at (settled, ready to go), or None."""
        hold = self.table.holds[self.hold_index] if self.hold_index < len(self.table.holds) else None
        if self.mode == "wait" and hold is not None and hold.kind == BARRIER:
            return hold.barrier
        return None

    def skip_to(self, tau, barrier=None, pose=None):
        # type: (float, Any, Optional[Tuple[float, float, float]]) -> None
        """Begin at table time ``tau`` instead of 0, standing still (a rehearsal from a barrier).

        With ``barrier`` (an index of this robot's barriers) the robot starts as if just released
        there; ``pose`` (x, y, compass heading) is where it stands, by default the planned pose.
        Call before the first ``step``.
        """
        holds = self.table.holds
        start = None  # type: Optional[int]
        for i, hold in enumerate(holds):
            if barrier is not None and hold.kind == BARRIER and hold.barrier == barrier:
                start = i + 1
                tau = hold.release
                break
            if barrier is None and hold.t > tau + 1e-9:
                start = i
                break
        if start is None:
            if barrier is not None:
                raise PlayerError("this robot (%s) takes no part in barrier %s." % (self.table.robot, barrier))
            start = len(holds) - 1
        self.hold_index = min(start, len(holds) - 1)
        self.tau = max(0.0, min(tau, self.table.duration))
        if pose is None:
            x, y, theta, _v, _w = self.table.reference(holds[start - 1].t if barrier is not None else self.tau)
        else:
            x, y, theta = pose[0], pose[1], compass_to_math(pose[2])
        self.filter.place(x, y, theta)

    def prepare(self, now, left_deg, right_deg, gyro_deg=None):
        # type: (float, float, float, Optional[float]) -> Command
        """One period before the show, standing still: the pose filter learns the gyro's drift."""
        dt = max(0.0, now - self.last) if self.filter.left is not None else 0.0
        self.last = now
        self.filter.predict(now, dt, left_deg, right_deg, gyro_deg)
        return Command(0.0, 0.0)

    def step(self, now, left_deg, right_deg, gyro_deg=None):
        # type: (float, float, float, Optional[float]) -> Command
        """One control period: estimate, advance the reference, compute wheel speeds."""
        g = self.gains
        if self.t0 is None:
            self.t0 = now
            if self.filter.left is None:
                self.last = now
            self.mode_since = now
        dt = max(0.0, now - self.last)
        self.last = now
        self.wheel_gain.update(now, dt, left_deg, right_deg, self._sent_at(now - g["lead"]))
        self.filter.predict(now, dt, left_deg, right_deg, gyro_deg)
        x, y, theta = self.filter.pose()
        hold = self.table.holds[self.hold_index]
        if self.mode == "track":
            rx, ry, rth, _v, _w = self.table.reference(self.tau)
            ex, ey, eth = self._errors(x, y, theta, rx, ry, rth)
            vr_sign = 1.0 if _v >= 0 else -1.0
            behind = ex * vr_sign if abs(_v) > 1e-3 else 0.0
            target = min(1.0, max(0.0, 1.0 - (behind - g["slow_from"]) / g["slow_span"]))
            # Off to the side, slow down but never stop: only moving on can fix a lateral error.
            sideways = min(1.0, max(0.0, (abs(ey) - g["slow_from"]) / g["slow_span"]))
            target = min(target, 1.0 - 0.5 * sideways)
            step = dt / g["rate_time"]
            self.rate += max(-step, min(step, target - self.rate))
            self.tau += self.rate * dt
            if self.tau >= hold.t:
                self.tau = hold.t
                self._enter("settle", now)
        settled_segment = None
        if self.mode == "track":
            left, right = self._track(x, y, theta)
        elif self.mode == "settle":
            left, right, settled = self._settle(x, y, theta, hold, now)
            if settled:
                settled_segment = hold.segment
                self._leave_hold(hold, now)
        elif self.mode == "wait":
            # Hold the mark with the motors stopped; correct only if pushed off it.
            left, right, _ok = self._settle(x, y, theta, hold, now)
            if not self._off_mark(x, y, theta, hold):
                left, right = 0.0, 0.0
            if self.release(hold.barrier, self.show_time(now), hold.release):
                self.events.append(("release", hold.barrier, self.show_time(now)))
                self.tau = max(self.tau, hold.release)
                self.rate = 1.0
                self.hold_index += 1
                self._enter("track", now)
        else:
            left, right = 0.0, 0.0
        left, right = self._limit(left / self.wheel_gain.left, right / self.wheel_gain.right, dt)
        self.cmd_left, self.cmd_right = left, right
        self.sent.append((now, left, right))
        while len(self.sent) > 2 and self.sent[1][0] <= now - 1.0:
            self.sent.pop(0)
        self.record = {
            "t": now,
            "show_time": self.show_time(now),
            "left": left_deg,
            "right": right_deg,
            "gyro": gyro_deg,
            "pose": [x, y, math_to_compass(theta)],
            "tau": self.tau,
            "segment": self.table.segment_index(self.tau),
            "mode": self.mode,
            "command": [left, right],
            "wheel_gain": [self.wheel_gain.left, self.wheel_gain.right],
            "settled": settled_segment,
        }
        return Command(left, right)

    def _sent_at(self, when):
        # type: (float) -> tuple
        """The wheel speeds sent at monotonic time ``when`` (what the motors act on now)."""
        found = (0.0, 0.0)
        for t, left, right in self.sent:
            if t <= when:
                found = (left, right)
            else:
                break
        return found

    def _enter(self, mode, now):
        # type: (str, float) -> None
        self.mode = mode
        self.mode_since = now
        self.still_since = now
        self.good_since = now

    def _leave_hold(self, hold, now):
        # type: (Hold, float) -> None
        x, y, theta = self.filter.pose()
        self.events.append(("settled", hold.kind, hold.segment, hold.barrier, self.show_time(now),
                            (x, y, math_to_compass(theta))))
        if hold.kind == STOP:
            self.hold_index += 1
            self.rate = 1.0
            self._enter("track", now)
        elif hold.kind == BARRIER:
            self._enter("wait", now)
        else:
            self._enter("done", now)
            self.finished = True

    def _off_mark(self, x, y, theta, hold):
        # type: (float, float, float, Hold) -> bool
        g = self.gains
        rx, ry, rth, _v, _w = self.table.reference(hold.t)
        ex, ey, eth = self._errors(x, y, theta, rx, ry, rth)
        return math.hypot(ex, ey) > g["tolerance_position"] or abs(math.degrees(eth)) > g["tolerance_heading"]

    @staticmethod
    def _errors(x, y, theta, rx, ry, rth):
        # type: (float, float, float, float, float, float) -> tuple
        dx, dy = rx - x, ry - y
        c, s = math.cos(theta), math.sin(theta)
        return c * dx + s * dy, -s * dx + c * dy, wrap(rth - theta)

    def _track(self, x, y, theta):
        # type: (float, float, float) -> tuple
        g = self.gains
        rx, ry, rth, vr, wr = self.table.reference(self.tau)
        ex, ey, eth = self._errors(x, y, theta, rx, ry, rth)
        _fx, _fy, _fth, vf, wf = self.table.reference(self.tau + g["lead"] * self.rate)
        vf *= self.rate
        wf *= self.rate
        vr *= self.rate
        speed = max(abs(vr), g["v_floor"] * self.rate)
        # Kanayama's law with |v_r| in the heading term: stable forwards and backing.
        v = vf * math.cos(eth) + g["k_x"] * ex
        w = wf + vr * g["k_y"] * ey + speed * g["k_theta"] * math.sin(eth)
        return self._wheels(v, w)

    def _settle(self, x, y, theta, hold, now):
        # type: (float, float, float, Hold, float) -> tuple
        g = self.gains
        rx, ry, rth, _v, _w = self.table.reference(hold.t)
        ex, ey, eth = self._errors(x, y, theta, rx, ry, rth)
        dist = math.hypot(ex, ey)
        v = max(-g["settle_speed"], min(g["settle_speed"], g["settle_k_x"] * ex))
        w = g["settle_k_theta"] * eth + g["settle_k_y"] * v * ey
        turn = math.radians(g["settle_turn"])
        w = max(-turn, min(turn, w))
        left, right = self._wheels(v, w)
        heading = abs(math.degrees(eth))
        on_mark = dist <= g["settle_position"] and heading <= g["settle_heading"]
        good = dist <= g["accept_position"] and heading <= g["accept_heading"]
        near = dist <= g["tolerance_position"] and heading <= g["tolerance_heading"]
        timeout = g["settle_stop_timeout"] if hold.kind == STOP else g["settle_hold_timeout"]
        waited = now - self.mode_since
        if not on_mark:
            self.still_since = now
        if not good:
            self.good_since = now
        # On the mark briefly, or close to it for a while (a noisy estimate flickers around the
        # tighter bound), or within tolerance when time is up.
        if (
            now - self.still_since >= g["settle_still_time"]
            or now - self.good_since >= g["accept_time"]
            or (near and waited >= timeout)
        ):
            return 0.0, 0.0, True
        return left, right, waited >= 2.0 * timeout

    def _wheels(self, v, w):
        # type: (float, float) -> tuple
        """Wheel speeds (deg/s) for body speed v (m/s) and anticlockwise rate w (rad/s)."""
        half = 0.5 * self.table.track_width
        left = (v - w * half) * 360.0 / (math.pi * self.table.wheel_diameter_left)
        right = (v + w * half) * 360.0 / (math.pi * self.table.wheel_diameter_right)
        return left, right

    def _limit(self, left, right, dt):
        # type: (float, float, float) -> tuple
        top = self.table.max_wheel_speed
        biggest = max(abs(left), abs(right))
        if biggest > top:
            left, right = left * top / biggest, right * top / biggest
        # Acceleration limit per wheel, scaled together so the curvature holds.
        most = self.gains["accel_margin"] * self.table.max_wheel_acceleration * max(dt, 1e-3)
        dl, dr = left - self.cmd_left, right - self.cmd_right
        over = max(abs(dl), abs(dr)) / most
        if over > 1.0:
            dl, dr = dl / over, dr / over
        return self.cmd_left + dl, self.cmd_right + dr


# --- the EV3 -----------------------------------------------------------------------------------


class Ev3Drive(object):
    """Both large motors (and the gyro, if fitted) through python-ev3dev2."""

    def __init__(self, table):
        # type: (Table) -> None
        from ev3dev2 import DeviceNotFound
        from ev3dev2.motor import LargeMotor

        self.motors = []  # type: list
        ports = ((table.left_port, table.left_polarity, "left"), (table.right_port, table.right_polarity, "right"))
        for port, polarity, side in ports:
            try:
                motor = LargeMotor(_output(port))
            except DeviceNotFound:
                self.stop()
                raise PlayerError("no large motor on port %s (the %s wheel); plug it in or fix the "
                                  "robot's hardware in the export." % (port, side))
            motor.stop_action = "brake"
            motor.polarity = polarity
            self.motors.append(motor)
        self.gyro = None  # type: Any
        if table.gyro_port is not None:
            from ev3dev2.sensor.lego import GyroSensor
            try:
                self.gyro = GyroSensor(_input(table.gyro_port))
                self.gyro.mode = "GYRO-ANG"
            except DeviceNotFound:
                self.stop()
                raise PlayerError("no gyro sensor on port %s; plug it in or export without a gyro."
                                  % table.gyro_port)
        self.sent = [None, None]  # type: list

    def read(self):
        # type: () -> tuple
        """Encoder positions (degrees) and the gyro angle (compass degrees, or None)."""
        left = float(self.motors[0].position)
        right = float(self.motors[1].position)
        gyro = float(self.gyro.angle) if self.gyro is not None else None
        return left, right, gyro

    def command(self, cmd):
        # type: (Command) -> None
        """Send the wheel speeds through the motors' speed regulation."""
        for i, speed in enumerate((cmd.left, cmd.right)):
            value = int(round(speed))
            if value != self.sent[i]:
                motor = self.motors[i]
                motor.speed_sp = value
                motor.run_forever()
                self.sent[i] = value

    def stop(self, action="brake"):
        # type: (str) -> None
        """Stop every opened motor; never raises (it runs while the player is already failing).

        ``action`` is the motors' stop action: ``brake`` (power off, the windings short-circuited:
        the end of a show, an emergency stop) or ``hold`` (the motor's regulation holds the
        position: a stop that the show may go on from).
        """
        for motor in self.motors:
            try:
                motor.stop_action = action
                motor.stop()
            except Exception:  # noqa: BLE001 -- a motor that is gone cannot be stopped; stop the others
                pass
        self.sent = [None, None]  # the next command must start the motors again


def _output(port):
    # type: (str) -> str
    from ev3dev2 import motor as m
    name = "OUTPUT_" + port.upper().replace("OUT", "")
    if not hasattr(m, name):
        raise PlayerError("unknown motor port %r; use A, B, C or D." % port)
    return str(getattr(m, name))


def _input(port):
    # type: (str) -> str
    from ev3dev2 import sensor as s
    name = "INPUT_" + port.upper().replace("IN", "")
    if not hasattr(s, name):
        raise PlayerError("unknown sensor port %r; use 1, 2, 3 or 4." % port)
    return str(getattr(s, name))


def use_sysfs_root(root):
    # type: (str) -> None
    """Point python-ev3dev2 at a device tree other than /sys/class (a test bench).

    Regular files keep stale bytes after a shorter write (sysfs does not), so on such a tree each
    attribute write ends with a newline, as python-ev3dev2's own tests do; real sysfs accepts the
    same bytes.
    """
    import ev3dev2
    ev3dev2.Device.DEVICE_ROOT_PATH = root
    original = ev3dev2.Device._set_attribute

    def _set_attribute(self, attribute, name, value):
        # type: (Any, Any, str, Any) -> Any
        if isinstance(value, str):
            value = value.encode()
        return original(self, attribute, name, value + b"\n")

    ev3dev2.Device._set_attribute = _set_attribute


class FixReceiver(object):
    """External pose fixes as UDP datagrams: JSON {"x", "y", "heading", "age"} (age in seconds)."""

    def __init__(self, port):
        # type: (int) -> None
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("", port))
        self.sock.setblocking(False)

    def poll(self, now):
        # type: (float) -> list
        """Every fix received since the last call, as (taken, x, y, heading)."""
        out = []  # type: List[Tuple[float, float, float, float]]
        while True:
            try:
                data = self.sock.recv(4096)
            except (BlockingIOError, InterruptedError):
                return out
            try:
                msg = json.loads(data.decode("utf-8"))
                out.append((now - float(msg.get("age", 0.0)), float(msg["x"]), float(msg["y"]),
                            float(msg["heading"])))
            except (ValueError, KeyError, TypeError, AttributeError):
                continue


# --- the stage protocol (docs/stage-protocol.md) -------------------------------------------------
#
# The conductor (``ccr run``) imports this section: one implementation of the framing and the
# authentication serves both ends.  A frame is
#
#     magic b"CCRS" | version (1 byte) | length (4 bytes, big-endian) | payload | tag (32 bytes)
#
# where the payload is a UTF-8 JSON object and the tag is HMAC-SHA256 over everything before it.

PROTOCOL_VERSION = 1
MAGIC = b"CCRS"
HEADER = struct.Struct(">4sBI")
TAG_SIZE = 32
#: The tag of the one unauthenticated frame, ``refused`` during the handshake.
NO_TAG = b"\0" * TAG_SIZE
NONCE_SIZE = 16
MIN_KEY_SIZE = 16
#: Before the handshake is done a frame may hold at most this many payload bytes (a peer without
#: the key cannot make the player allocate a table's worth of memory) ...
MAX_HANDSHAKE_PAYLOAD = 4096
#: ... and after it, enough for a table of about fifty minutes of show.
MAX_PAYLOAD = 16 * 1024 * 1024
#: Bytes a player lets queue for a conductor that does not read before it gives the link up.
MAX_PENDING = 256 * 1024
HANDSHAKE_TIMEOUT = 2.0  # s for the whole handshake
HEARTBEAT_INTERVAL = 0.1  # s: the conductor sends at least this often
# s without a valid frame before the player stops and holds.  The stage's promise is "every motor
# stopped within 0.3 s of the last valid frame, measured at the motor files": acting at 0.25 s
# leaves 50 ms for the control period in progress, the writes to the motor files and a busy CPU
# (measured at 0.3 s: 301-317 ms, so a 0.3 s threshold missed the promise).  The conductor declares
# a robot lost after its own 0.3 s (ccr.targets.stage.conductor.SILENCE).
SILENCE_TIMEOUT = 0.25
#: The promise the threshold above keeps (s), checked by the tests at the motor files.
STOP_WITHIN = 0.3
PROGRESS_INTERVAL = 0.1  # s: the player's progress (10 Hz), also its heartbeat
SESSION_LABEL = b"ccr-stage-1 session key"
CONDUCTOR = "conductor"
PLAYER = "player"
_HTTP_METHODS = (b"GET ", b"POST", b"HEAD", b"PUT ", b"DELE", b"OPTI", b"PATC", b"CONN", b"TRAC", b"PRI ")


class ProtocolError(Exception):
    """A stage-protocol failure; ``reason`` is one sentence for the log."""

    def __init__(self, reason):
        # type: (str) -> None
        Exception.__init__(self, reason)
        self.reason = reason


class Refused(ProtocolError):
    """One frame refused (forged, altered, replayed, out of order, malformed); the channel goes on."""


class LinkError(ProtocolError):
    """The link is unusable (closed, truncated, out of step, oversized, garbage); the channel is
    closed (after a failed send: it sends no more, and its reader still reads to the end)."""


class HandshakeError(LinkError):
    """The handshake failed (wrong key, refused, busy, timed out); the channel is closed."""


def read_key(path):
    # type: (str) -> bytes
    """The show key: the bytes of the key file, surrounding whitespace removed (a text editor's newline)."""
    try:
        with open(path, "rb") as handle:
            key = handle.read().strip()
    except (OSError, IOError) as exc:
        raise PlayerError("cannot read the show key %s (%s)." % (path, exc.strerror or exc))
    if len(key) < MIN_KEY_SIZE:
        raise PlayerError("the show key %s holds %d bytes; it needs at least %d (make one with "
                          "`ccr run --new-key FILE`)." % (path, len(key), MIN_KEY_SIZE))
    return key


def new_key_text():
    # type: () -> str
    """A fresh show key as the text of a key file: 32 random bytes in hex and a newline."""
    return binascii.hexlify(os.urandom(32)).decode("ascii") + "\n"


def session_key(key, conductor_nonce, player_nonce):
    # type: (bytes, bytes, bytes) -> bytes
    """The session key both ends derive from the show key and the two nonces of the handshake."""
    return hmac.new(key, SESSION_LABEL + conductor_nonce + player_nonce, hashlib.sha256).digest()


def session_id(conductor_nonce, player_nonce):
    # type: (bytes, bytes) -> str
    """The public name of a session (in every frame, so a frame of another session is named as such)."""
    return hashlib.sha256(conductor_nonce + player_nonce).hexdigest()[:16]


def encode_frame(payload, key):
    # type: (Dict[str, Any], Optional[bytes]) -> bytes
    """One frame holding ``payload`` (a JSON object), tagged with ``key`` (None: the unauthenticated tag)."""
    body = json.dumps(payload, separators=(",", ":"), sort_keys=True).encode("utf-8")
    head = HEADER.pack(MAGIC, PROTOCOL_VERSION, len(body)) + body
    tag = NO_TAG if key is None else hmac.new(key, head, hashlib.sha256).digest()
    return head + tag


def _parse(payload):
    # type: (bytes) -> Optional[Dict[str, Any]]
    """The JSON object in ``payload`` with a string ``type`` and an integer ``seq``, or None."""
    try:
        msg = json.loads(payload.decode("utf-8"))
    except (ValueError, UnicodeDecodeError, RuntimeError):  # RuntimeError: nesting too deep to parse
        return None
    if not isinstance(msg, dict) or not isinstance(msg.get("type"), str):
        return None
    seq = msg.get("seq")
    if not isinstance(seq, int) or isinstance(seq, bool):
        return None
    return msg


def _peer_name(sock):
    # type: (socket.socket) -> str
    try:
        peer = sock.getpeername()
    except (OSError, socket.error):
        return "an unknown peer"
    if isinstance(peer, tuple) and len(peer) >= 2:
        return "%s:%s" % (peer[0], peer[1])
    return str(peer) or "a local socket"


def describe_garbage(data):
    # type: (bytes) -> str
    """Why ``data`` (the first bytes of a frame) is not a CCR frame, for the log."""
    if data[:4] in _HTTP_METHODS:
        first = data.split(b"\r\n", 1)[0][:60]
        return "an HTTP request (%r), not a CCR stage frame" % first
    return "not a CCR stage frame (it begins %r)" % bytes(data[:12])


class Channel(object):
    """One end of an authenticated stage link over a connected TCP socket.

    The conductor calls ``Channel.connect(sock, key)``, the player ``Channel.accept(sock, key)``
    (or, in its non-blocking loop, makes ``Channel(sock, key, PLAYER)`` and calls ``receive(0)``
    until ``established``).  Then ``send(kind, **fields)`` sends one message (``type`` = kind; the
    channel adds ``seq`` and ``session``) and returns its seq; ``receive(timeout)`` returns the
    next valid message (a dict), or None when nothing came within ``timeout`` seconds.
    ``receive`` raises ``Refused`` for a frame it drops (the channel goes on) and ``LinkError``
    when the link is unusable (the channel is then closed).  ``send`` raises ``LinkError`` when
    the peer is gone or does not read; it then sends nothing more but leaves the socket open, so
    that ``receive`` still returns what the peer said before it went and then why the link ended
    (the owner closes the channel).  ``send`` may be called from several threads; ``receive``
    from one.  The socket is switched to non-blocking; every wait is a
    ``select`` bounded by the timeout given.
    """

    def __init__(self, sock, key, side, peer=None):
        # type: (socket.socket, bytes, str, Optional[str]) -> None
        if side not in (CONDUCTOR, PLAYER):
            raise ValueError("side must be %r or %r" % (CONDUCTOR, PLAYER))
        self.sock = sock
        self.key = key
        self.side = side
        self.peer = peer if peer is not None else _peer_name(sock)
        sock.setblocking(False)
        try:
            # Small frames must go out at once: Nagle's algorithm would hold a sync behind the
            # unacknowledged ping before it, spoiling the round trip the clock offset is taken from.
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        except (OSError, socket.error, AttributeError):
            pass  # not a TCP socket (a socket pair in a test)
        self.nonce = os.urandom(NONCE_SIZE)
        self.session_key = None  # type: Optional[bytes]
        self.session = None  # type: Optional[str]
        self.peer_protocol = None  # type: Optional[int]
        self.hello = None  # type: Optional[Dict[str, Any]]
        self.welcome = None  # type: Optional[Dict[str, Any]]
        self.established = False
        self.closed = False
        # Set when a send failed (the peer reset or stopped reading): nothing more is sent, but
        # the socket stays open for the reader, since the peer's last words (a truncated frame,
        # a "stopped" with its reason, its close) are still in our receive buffer and name the
        # cause; closing here would throw them away and report only "broke while sending".
        self.send_failed = False
        # Why the link closed, when it failed (not closed on purpose): whichever thread next
        # touches the closed link reports the first cause, not just "closed".
        self.closed_because = None  # type: Optional[str]
        self.sent_seq = 0
        self.received_seq = 0
        self.last_valid = time.monotonic()  # when the last valid frame arrived
        self.last_bytes = self.last_valid  # when the last bytes of any kind arrived
        #: How long ``send`` waits for the socket to take a frame; 0: queue it, ``flush`` later.
        self.send_timeout = 5.0
        #: Extra fields of the player's ``welcome`` (e.g. what it holds).
        self.welcome_fields = {}  # type: Dict[str, Any]
        self._in = bytearray()
        self._out = bytearray()
        self._lock = threading.Lock()

    # -- the handshake ----------------------------------------------------------------------

    @classmethod
    def connect(cls, sock, key, timeout=HANDSHAKE_TIMEOUT, peer=None, **hello):
        # type: (socket.socket, bytes, float, Optional[str], **Any) -> Channel
        """The conductor's end: send ``hello`` (extra fields from ``hello``), check the ``welcome``."""
        channel = cls(sock, key, CONDUCTOR, peer)
        fields = dict(hello)
        fields.update(type="hello", seq=0, protocol=PROTOCOL_VERSION,
                      nonce=binascii.hexlify(channel.nonce).decode("ascii"))
        channel._queue(encode_frame(fields, key))
        channel.handshake(timeout)
        return channel

    @classmethod
    def accept(cls, sock, key, timeout=HANDSHAKE_TIMEOUT, peer=None, **welcome):
        # type: (socket.socket, bytes, float, Optional[str], **Any) -> Channel
        """The player's end: answer the conductor's ``hello`` (``welcome`` adds fields), await ``ready``."""
        channel = cls(sock, key, PLAYER, peer)
        channel.welcome_fields = welcome
        channel.handshake(timeout)
        return channel

    def handshake(self, timeout=HANDSHAKE_TIMEOUT):
        # type: (float) -> None
        """Run the handshake to its end or raise ``HandshakeError`` (the channel is then closed)."""
        deadline = time.monotonic() + timeout
        while not self.established:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                self.close()
                raise HandshakeError("no handshake from %s within %.1f s" % (self.peer, timeout))
            try:
                msg = self.receive(remaining)
            except HandshakeError:
                raise
            except ProtocolError as exc:  # refused, closed or truncated while shaking hands
                self.close()
                raise HandshakeError("the handshake with %s failed: %s" % (self.peer, exc.reason))
            if msg is not None:  # pragma: no cover -- receive returns nothing before the handshake ends
                self.close()
                raise HandshakeError("%s sent %r before the handshake ended" % (self.peer, msg.get("type")))

    def refuse(self, reason):
        # type: (str) -> None
        """Tell the peer why it is turned away (an unauthenticated ``refused`` frame), then close."""
        try:
            self._queue(encode_frame({"type": "refused", "seq": 0, "reason": reason}, None))
            self._flush(0.2)
        except ProtocolError:
            pass
        self.close()

    # -- sending ----------------------------------------------------------------------------

    def send(self, kind, **fields):
        # type: (str, **Any) -> int
        """Send one message of type ``kind`` with ``fields``; its seq.  ``LinkError`` if the link is gone."""
        with self._lock:
            if not self.established or self.session_key is None:
                raise LinkError("the link to %s is not established" % self.peer)
            if self.send_failed:
                raise self._closed_error()
            seq = self.sent_seq + 1
            payload = dict(fields)
            payload.update(type=kind, seq=seq, session=self.session)
            frame = encode_frame(payload, self.session_key)
            if len(frame) - HEADER.size - TAG_SIZE > MAX_PAYLOAD:
                raise ValueError("a %s message of %d bytes exceeds the protocol's %d" % (kind, len(frame), MAX_PAYLOAD))
            self.sent_seq = seq
            self._queue(frame)
            self._flush(self.send_timeout)
            return seq

    def send_raw(self, data):
        # type: (bytes) -> None
        """Send bytes as they are (tests use this to send forged and garbled frames)."""
        with self._lock:
            self._queue(bytes(data))
            self._flush(self.send_timeout)

    def flush(self):
        # type: () -> bool
        """Write what the socket takes now, without waiting; True when nothing is left queued."""
        with self._lock:
            self._flush(0.0)
            return not self._out

    def _queue(self, frame):
        # type: (bytes) -> None
        if self.closed:
            raise self._closed_error()
        self._out += frame

    def _flush(self, timeout):
        # type: (float) -> None
        deadline = time.monotonic() + timeout
        while self._out:
            try:
                sent = self.sock.send(self._out)
            except (BlockingIOError, InterruptedError):
                sent = 0
            except (OSError, socket.error) as exc:
                if self.closed:  # closed under us by another thread: say why it closed
                    raise self._closed_error()
                raise self._send_broken("the link to %s broke while sending (%s)" % (self.peer, exc))
            del self._out[:sent]
            if not self._out:
                return
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                if timeout > 0 or len(self._out) > MAX_PENDING:
                    pending = len(self._out)
                    raise self._send_broken("%s does not read what is sent to it (%d bytes pending)"
                                            % (self.peer, pending))
                return
            try:
                select.select([], [self.sock], [], remaining)
            except (OSError, ValueError, select.error) as exc:
                if self.closed:  # the reader closed it while we waited for room
                    raise self._closed_error()
                raise self._send_broken("the link to %s failed while sending (%s)" % (self.peer, exc))

    # -- receiving --------------------------------------------------------------------------

    def receiving(self):
        # type: () -> bool
        """True while bytes of an unfinished frame are held (a large table still arriving)."""
        return bool(self._in)

    def fileno(self):
        # type: () -> int
        """The socket's descriptor (for ``select``)."""
        return self.sock.fileno()

    def receive(self, timeout=0.0):
        # type: (float) -> Optional[Dict[str, Any]]
        """The next valid message, or None if none came within ``timeout`` s (0: only what is there)."""
        deadline = time.monotonic() + max(0.0, timeout)
        while True:
            try:
                frame = self._next_frame(deadline)
            except LinkError as exc:
                if self.closed_because is None:
                    self.closed_because = exc.reason
                raise
            if frame is None:
                return None
            was_established = self.established
            msg = self._open(frame)
            if msg is not None or self.established != was_established:
                return msg  # a message, or None as the handshake has just ended

    def _next_frame(self, deadline):
        # type: (float) -> Optional[bytes]
        while True:
            frame = self._split()
            if frame is not None:
                return frame
            if self.closed:
                raise self._closed_error()
            with self._lock:
                if self._out and not self.send_failed:
                    try:
                        self._flush(0.0)
                    except LinkError:
                        pass  # recorded; reading goes on, to the peer's own last words
            remaining = deadline - time.monotonic()
            try:
                readable, _w, _x = select.select([self.sock], [], [], max(0.0, remaining))
            except (OSError, ValueError, select.error) as exc:
                if self.closed:  # another thread closed the socket while we waited
                    raise self._closed_error()
                raise self._broken("the link to %s failed (%s)" % (self.peer, exc))
            if not readable:
                if self.closed:
                    raise self._closed_error()
                return None
            try:
                data = self.sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                continue
            except (OSError, socket.error) as exc:
                if self.closed:
                    raise self._closed_error()
                raise self._broken("the link to %s broke (%s)" % (self.peer, exc))
            if not data:
                held = len(self._in)
                if held:
                    raise self._broken("truncated frame: %s closed the link after %d bytes of an unfinished frame"
                                       % (self.peer, held))
                raise self._broken("%s closed the link" % self.peer)
            self._in += data
            self.last_bytes = time.monotonic()

    def _split(self):
        # type: () -> Optional[bytes]
        """A whole frame cut from the input buffer, or None; ``LinkError`` if the bytes are no frame."""
        buf = self._in
        if not buf:
            return None
        head = bytes(buf[:len(MAGIC)])
        if head != MAGIC[:len(head)]:
            self._garbage(describe_garbage(bytes(buf[:64])))
        if len(buf) < HEADER.size:
            return None
        _magic, version, length = HEADER.unpack(bytes(buf[:HEADER.size]))
        if version != PROTOCOL_VERSION:
            self._garbage("a frame of protocol version %d; this end speaks version %d" % (version, PROTOCOL_VERSION))
        limit = MAX_PAYLOAD if self.established else MAX_HANDSHAKE_PAYLOAD
        if length > limit:
            self._garbage("a frame announcing %d payload bytes, over the limit of %d%s"
                          % (length, limit, "" if self.established else " before the handshake"))
        total = HEADER.size + length + TAG_SIZE
        if len(buf) < total:
            return None
        frame = bytes(buf[:total])
        del buf[:total]
        return frame

    def _garbage(self, reason):
        # type: (str) -> None
        # The stream is out of step: nothing after this can be framed again.
        if self.side == PLAYER and not self.established:
            self.close()
            raise HandshakeError("refused %s: %s" % (self.peer, reason))
        raise self._broken("refused %s: %s" % (self.peer, reason))

    def _open(self, frame):
        # type: (bytes) -> Optional[Dict[str, Any]]
        """Check one frame: the message in it, None for a handshake frame, or ``Refused``."""
        body, tag = frame[:-TAG_SIZE], frame[-TAG_SIZE:]
        payload = body[HEADER.size:]
        if self.side == PLAYER and self.hello is None:
            self._on_hello(body, tag, payload)
            return None
        if self.side == CONDUCTOR and not self.established:
            self._on_welcome(body, tag, payload)
            return None
        key = self.session_key
        if key is None or not hmac.compare_digest(hmac.new(key, body, hashlib.sha256).digest(), tag):
            msg = _parse(payload)
            if msg is not None and msg.get("session") not in (None, self.session):
                raise Refused("refused a frame from %s of another session (%s): replayed or misdirected"
                              % (self.peer, msg.get("session")))
            if tag == NO_TAG:
                said = " (it says: %s)" % msg.get("reason") if msg is not None and msg["type"] == "refused" else ""
                raise Refused("refused an unsigned frame from %s%s" % (self.peer, said))
            raise Refused("refused a frame from %s whose tag does not verify: forged or altered" % self.peer)
        msg = _parse(payload)
        if msg is None or msg.get("session") != self.session:
            raise Refused("refused a frame from %s that is not a message of this session" % self.peer)
        if msg["seq"] <= self.received_seq:
            raise Refused("refused a %s frame from %s with seq %d after %d: repeated or out of order (replayed)"
                          % (msg["type"], self.peer, msg["seq"], self.received_seq))
        self.received_seq = msg["seq"]
        self.last_valid = time.monotonic()
        if not self.established:
            # The player side: the conductor's ``ready`` proves it holds this session's key.
            if msg["type"] != "ready":
                self.close()
                raise HandshakeError("%s sent %r instead of ready" % (self.peer, msg["type"]))
            self.established = True
            return None
        return msg

    def _on_hello(self, body, tag, payload):
        # type: (bytes, bytes, bytes) -> None
        if not hmac.compare_digest(hmac.new(self.key, body, hashlib.sha256).digest(), tag):
            reason = ("wrong key: the conductor's hello is not signed with this player's show key "
                      "(use the same key file on both sides)")
            self.refuse(reason)
            raise HandshakeError("refused %s: %s" % (self.peer, reason))
        msg = _parse(payload)
        nonce = _nonce(msg)
        if msg is None or msg["type"] != "hello" or nonce is None:
            self.refuse("expected a hello")
            raise HandshakeError("refused %s: its first frame is not a hello" % self.peer)
        if msg.get("protocol") != PROTOCOL_VERSION:
            reason = ("the conductor speaks stage protocol %r, this player %d; use the same CCR on both sides"
                      % (msg.get("protocol"), PROTOCOL_VERSION))
            self.refuse(reason)
            raise HandshakeError("refused %s: %s" % (self.peer, reason))
        self.hello = msg
        self.peer_protocol = PROTOCOL_VERSION
        self.session_key = session_key(self.key, nonce, self.nonce)
        self.session = session_id(nonce, self.nonce)
        self.last_valid = time.monotonic()
        fields = dict(self.welcome_fields)
        fields.update(type="welcome", seq=1, session=self.session, protocol=PROTOCOL_VERSION,
                      nonce=binascii.hexlify(self.nonce).decode("ascii"), clock=time.monotonic())
        self.sent_seq = 1
        with self._lock:
            self._queue(encode_frame(fields, self.session_key))
            self._flush(0.0)

    def _on_welcome(self, body, tag, payload):
        # type: (bytes, bytes, bytes) -> None
        msg = _parse(payload)
        if tag == NO_TAG and msg is not None and msg["type"] == "refused":
            self.close()
            raise HandshakeError("the player at %s refused the handshake: %s (this refusal is not authenticated)"
                                 % (self.peer, msg.get("reason")))
        nonce = _nonce(msg)
        if msg is None or msg["type"] != "welcome" or nonce is None:
            self.close()
            raise HandshakeError("%s did not answer with a welcome: it is not a CCR player" % self.peer)
        key = session_key(self.key, self.nonce, nonce)
        if not hmac.compare_digest(hmac.new(key, body, hashlib.sha256).digest(), tag):
            self.close()
            raise HandshakeError("wrong key: the welcome from %s is not signed with the show key (the player "
                                 "holds a different key file)" % self.peer)
        if msg.get("session") != session_id(self.nonce, nonce) or msg["seq"] != 1:
            self.close()
            raise HandshakeError("the welcome from %s is not for this session" % self.peer)
        self.welcome = msg
        self.peer_protocol = msg.get("protocol")
        self.session_key = key
        self.session = msg["session"]
        self.received_seq = 1
        self.last_valid = time.monotonic()
        self.established = True
        self.send("ready")

    def _broken(self, reason):
        # type: (str) -> LinkError
        """Close the channel for ``reason`` and return the error to raise.

        The reason is recorded before the socket closes: another thread sending on this channel
        (the conductor's heartbeat) must report why it closed, not only that it is closed.
        """
        if self.closed_because is None:
            self.closed_because = reason
        self.close()
        return LinkError(reason)

    def _send_broken(self, reason):
        # type: (str) -> LinkError
        """Stop sending for ``reason`` and return the error to raise; the socket stays open.

        The receiving side still reads what the peer sent before it went (a player's "stopped"
        and its reason, a truncated frame, its close) and reports that cause; whoever owns the
        channel closes it (the player when it loses the conductor, the conductor at the end).
        """
        if self.closed_because is None:
            self.closed_because = reason
        self.send_failed = True
        return LinkError(reason)

    def _closed_error(self):
        # type: () -> LinkError
        if self.closed_because is not None:
            return LinkError("the link to %s is closed: %s" % (self.peer, self.closed_because))
        return LinkError("the link to %s is closed" % self.peer)

    def close(self):
        # type: () -> None
        """Close the socket (idempotent)."""
        self.closed = True
        try:
            self.sock.close()
        except (OSError, socket.error):
            pass


def _nonce(msg):
    # type: (Optional[Dict[str, Any]]) -> Optional[bytes]
    if msg is None or not isinstance(msg.get("nonce"), str):
        return None
    try:
        nonce = binascii.unhexlify(msg["nonce"].encode("ascii"))
    except (ValueError, TypeError, UnicodeEncodeError, binascii.Error):
        return None
    return nonce if len(nonce) == NONCE_SIZE else None



# --- the player's server mode (``--listen``) --------------------------------------------------

#: Connections allowed to be in their handshake at once; more are refused as busy.
MAX_HANDSHAKES = 4
#: Messages handled between two looks at the clock.
MAX_MESSAGES_PER_SERVICE = 64
#: How far ahead a ``start`` may be scheduled.
MAX_START_AHEAD = 600.0  # s
#: A period's length when no table says otherwise.
IDLE_PERIOD = 0.02  # s
MOVING = ("armed", "running", "stopping")


def _finite(value, name):
    # type: (Any, str) -> float
    """``value`` as a finite float (a ValueError names the field otherwise)."""
    number = float(value)
    if math.isnan(number) or math.isinf(number):
        raise ValueError("%s must be a finite number, not %r" % (name, value))
    return number


def _sha256(text):
    # type: (str) -> str
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _write_cache(path, text):
    # type: (str, str) -> None
    """Write ``text`` to ``path`` whole or not at all (a power cut leaves no half table)."""
    tmp = path + ".part"
    with open(tmp, "w") as handle:
        handle.write(text)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)


def parse_address(text):
    # type: (str) -> Tuple[str, int]
    """``HOST:PORT`` (``[v6]:PORT`` for IPv6) as (host, port)."""
    host, sep, port = text.rpartition(":")
    if not sep or not port.isdigit() or int(port) > 65535:
        raise PlayerError("--listen takes HOST:PORT (e.g. 0.0.0.0:5005), not %r." % text)
    return host.strip("[]") or "0.0.0.0", int(port)


class StageServer(object):
    """The player's server mode: waits for a conductor and plays what it says (docs/stage-protocol.md).

    One loop serves the network and the control periods: between periods it waits in ``select``
    on the sockets, so a message is handled when it arrives and a period starts on time.  ``make_drive``
    opens the motors of a table (``Ev3Drive`` on a brick); ``err`` receives the one-line reports.
    """

    def __init__(self, listener, key, cache, log=None, err=None, make_drive=None, clock=time.monotonic):
        # type: (socket.socket, bytes, str, Any, Any, Optional[Callable[[Table], Any]], Callable[[], float]) -> None
        self.listener = listener
        listener.setblocking(False)
        self.key = key
        self.cache = cache
        self.log = log
        self.err = err if err is not None else sys.stderr
        self.make_drive = make_drive if make_drive is not None else Ev3Drive
        self.clock = clock
        self.link = None  # type: Optional[Channel]
        self.pending = []  # type: List[Tuple[Channel, float]]
        self.table = None  # type: Optional[Table]
        self.table_sha = None  # type: Optional[str]
        self.drive = None  # type: Any
        self.drive_error = None  # type: Optional[str]
        self.controller = None  # type: Optional[Controller]
        self.mode = "idle"  # idle, armed, running, stopping, held, done
        self.start_at = 0.0
        self.from_barrier = None  # type: Any
        self.from_time = None  # type: Optional[float]
        self.releases = {}  # type: Dict[Any, float]
        self.anchor = (0.0, 0.0)  # (monotonic, table time) the lateness counts from
        self.arrival_lateness = 0.0
        self.events_seen = 0
        self.ramp = (0.0, 0.0)
        self.next_progress = 0.0
        self.now = clock()
        self.period = IDLE_PERIOD
        self.last_tick = self.now
        self.handlers = {
            "ping": self._on_ping, "sync": self._on_sync, "load": self._on_load, "table": self._on_table,
            "start": self._on_start, "release": self._on_release, "stop": self._on_stop,
            "estop": self._on_estop, "bye": self._on_bye,
        }  # type: Dict[str, Callable[[Dict[str, Any]], None]]

    # -- the loop ---------------------------------------------------------------------------

    def serve(self, until=None):
        # type: (Optional[Callable[[], bool]]) -> None
        """Serve until ``until()`` is true (never, by default: Ctrl-C or SIGTERM end the player)."""
        next_tick = self.clock()
        while until is None or not until():
            due = self._due(next_tick)
            now = self.clock()
            if now < due:
                wake = due
                if self.link is not None and self.mode in MOVING:
                    # Wake for the heartbeat's deadline too: the stop does not wait for a period.
                    wake = min(wake, self.link.last_valid + SILENCE_TIMEOUT)
                self._wait(wake - now)
                self.service(self.clock())
                continue
            self.service(now)
            self.tick(max(now, due))
            if due < next_tick:
                next_tick = due + self.period  # a start or a release sets the grid
            else:
                next_tick += self.period
            now = self.clock()
            if next_tick < now - self.period:
                next_tick = now  # overran by more than a period: do not try to catch up in a burst

    def _due(self, next_tick):
        # type: (float) -> float
        """When the next period must run: the grid, or sooner for a start or a release instant."""
        due = next_tick
        if self.mode == "armed":
            due = min(due, self.start_at)
        elif self.mode == "running" and self.controller is not None:
            barrier = self.controller.waiting_at()
            at = self.releases.get(barrier) if barrier is not None else None
            if at is not None and at > self.last_tick:
                due = min(due, at)
        return due

    def _wait(self, seconds):
        # type: (float) -> None
        sockets = [self.listener]  # type: List[Any]
        sockets.extend(ch for ch, _deadline in self.pending)
        if self.link is not None:
            sockets.append(self.link)
        try:
            select.select(sockets, [], [], max(0.0, seconds))
        except (OSError, ValueError, select.error):
            time.sleep(max(0.0, min(seconds, 0.005)))  # a socket closed under us: the next service sees it

    def service(self, now):
        # type: (float) -> None
        """Accept connections, advance handshakes, handle every message that has arrived, keep the heartbeat."""
        self.now = now
        self._accept(now)
        self._handshakes(now)
        self._drain()
        link = self.link
        if link is not None and link.send_failed:
            self._lose(link.closed_because or "the link to %s failed while sending" % link.peer)
        if self.link is not None:
            self._heartbeat(self.clock())
        if self.link is not None:
            try:
                self.link.flush()
            except LinkError as exc:
                self._lose(exc.reason)

    def _drain(self):
        # type: () -> None
        """Handle the messages the conductor's link holds now (a bounded number: a flood of them
        must not keep the next control period from running)."""
        link = self.link
        budget = MAX_MESSAGES_PER_SERVICE
        while link is not None and link is self.link and budget > 0:
            budget -= 1
            try:
                msg = link.receive(0.0)
            except Refused as exc:
                self.say(exc.reason)
                self._send("error", code="refused", message=exc.reason)
                continue
            except LinkError as exc:
                self._lose(exc.reason)
                return
            if msg is None:
                break
            self._handle(msg)

    def _heartbeat(self, now):
        # type: (float) -> None
        link = self.link
        if link is None:
            return
        silent = now - link.last_valid
        if silent < SILENCE_TIMEOUT:
            return
        if self.mode not in MOVING and link.receiving() and now - link.last_bytes <= SILENCE_TIMEOUT:
            return  # at rest, a large frame still arriving counts as life
        self._lose("no valid message from %s for %.2f s" % (link.peer, silent), reason="silence")

    def _lose(self, why, reason="link"):
        # type: (str, str) -> None
        """The conductor is gone: stop and hold, say so, close, listen for the next one."""
        link = self.link
        moving = self.mode in MOVING
        self._hold()
        if link is not None and not link.closed:
            self._send("stopped", reason=reason)
            link.close()
        self.link = None
        self.say("%s; %s; waiting for the next conductor." % (
            why, "motors stopped and holding" if moving else "motors at rest"))

    def _hold(self, action="hold"):
        # type: (str) -> None
        """Stop the motors at once and abandon the show (a new ``start`` begins a new one)."""
        if self.mode not in MOVING:
            return  # already at rest: braked at the end, or held, or never started
        if self.drive is not None:
            self.drive.stop(action)
        if self.mode in MOVING:
            self.mode = "held"
            self._event("held", action=action)

    def _accept(self, now):
        # type: (float) -> None
        while True:
            try:
                conn, addr = self.listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except (OSError, socket.error) as exc:
                self.say("cannot accept a connection (%s)." % exc)
                return
            peer = "%s:%s" % (addr[0], addr[1]) if isinstance(addr, tuple) else str(addr)
            channel = Channel(conn, self.key, PLAYER, peer)
            if self.link is not None:
                self._busy(channel)
                continue
            if len(self.pending) >= MAX_HANDSHAKES:
                channel.refuse("busy: too many connections in their handshake")
                self.say("refused %s: too many connections in their handshake." % peer)
                continue
            channel.welcome_fields = {
                "robot": self.table.robot if self.table is not None else None,
                "sha256": self.table_sha,
                "tables": self._cached_count(),
                "state": self.mode,
            }
            self.pending.append((channel, now + HANDSHAKE_TIMEOUT))

    def _busy(self, channel):
        # type: (Channel) -> None
        peer = self.link.peer if self.link is not None else "?"
        channel.refuse("busy: this player is serving another conductor (%s)" % peer)
        self.say("refused %s: busy with the conductor at %s." % (channel.peer, peer))

    def _handshakes(self, now):
        # type: (float) -> None
        still = []  # type: List[Tuple[Channel, float]]
        for channel, deadline in self.pending:
            try:
                channel.receive(0.0)
            except ProtocolError as exc:
                channel.close()
                self.say(exc.reason if exc.reason.startswith("refused") else "refused %s: %s" % (channel.peer, exc.reason))
                continue
            if channel.established:
                if self.link is None:
                    self.link = channel
                    self.next_progress = now
                    self.say("conductor %s connected (session %s)." % (channel.peer, channel.session))
                    # What it sent after its ready (a goodbye, say) comes before any other
                    # connection's turn.
                    self._drain()
                else:
                    self._busy(channel)
            elif now > deadline:
                channel.refuse("no handshake within %.1f s" % HANDSHAKE_TIMEOUT)
                self.say("refused %s: no handshake within %.1f s." % (channel.peer, HANDSHAKE_TIMEOUT))
            else:
                still.append((channel, deadline))
        self.pending = still

    # -- messages ---------------------------------------------------------------------------

    def _handle(self, msg):
        # type: (Dict[str, Any]) -> None
        kind = msg["type"]
        handler = self.handlers.get(kind)
        if handler is None:
            self._error("bad-message", "unknown message type %r" % kind)
            return
        try:
            handler(msg)
        except ProtocolError as exc:  # the link broke while answering
            if self.link is not None:
                self._lose(exc.reason)
        except PlayerError as exc:
            self._error("state", str(exc))
        except (KeyError, TypeError, ValueError, AttributeError, IndexError, OverflowError) as exc:
            self._error("bad-message", "a %s message with a missing or bad field (%s: %s)" % (kind, type(exc).__name__, exc))

    def _on_ping(self, msg):
        # type: (Dict[str, Any]) -> None
        pass

    def _on_sync(self, msg):
        # type: (Dict[str, Any]) -> None
        self._send("clock", echo=msg["seq"], t=self.clock(), t_conductor=msg.get("t"))

    def _on_load(self, msg):
        # type: (Dict[str, Any]) -> None
        sha = str(msg["sha256"]).lower()
        self._not_moving("load a table")
        if sha != self.table_sha:
            path = os.path.join(self.cache, sha + ".json")
            text = None  # type: Optional[str]
            if len(sha) == 64 and all(c in "0123456789abcdef" for c in sha) and os.path.exists(path):
                try:
                    with open(path, "r") as handle:
                        text = handle.read()
                except (OSError, IOError, UnicodeDecodeError) as exc:
                    self.say("cannot read the cached table %s (%s); asking for it." % (path, exc))
            if text is None or _sha256(text) != sha:
                self._send("need", sha256=sha)
                return
            try:
                self._install(text, sha, "the cached table " + path)
            except PlayerError as exc:
                self.say("%s; asking for it again." % exc)
                self._send("need", sha256=sha)
                return
        self._have()

    def _on_table(self, msg):
        # type: (Dict[str, Any]) -> None
        sha = str(msg["sha256"]).lower()
        text = msg["text"]
        self._not_moving("load a table")
        if not isinstance(text, str):
            raise TypeError("text must be the table's JSON text")
        if _sha256(text) != sha:
            self._error("table", "the table sent does not hash to %s (damaged in transit or a wrong hash)" % sha)
            return
        try:
            self._install(text, sha, "the table sent")
        except PlayerError as exc:
            self._error("table", str(exc))
            return
        try:
            if not os.path.isdir(self.cache):
                os.makedirs(self.cache)
            _write_cache(os.path.join(self.cache, sha + ".json"), text)
        except (OSError, IOError) as exc:
            self.say("cannot cache the table in %s (%s); it plays, but must be sent again next time." % (self.cache, exc))
        self._have()

    def _install(self, text, sha, where):
        # type: (str, str, str) -> None
        try:
            doc = json.loads(text)
        except ValueError as exc:
            raise PlayerError("%s is not valid JSON (%s)." % (where, exc))
        table = Table(doc, where)
        old = self.table
        same_hardware = old is not None and (old.left_port, old.right_port, old.left_polarity, old.right_polarity,
                                             old.gyro_port) == (table.left_port, table.right_port,
                                                                table.left_polarity, table.right_polarity,
                                                                table.gyro_port)
        if self.drive is not None and not same_hardware:
            self.drive.stop()
            self.drive = None
        if self.drive is None:
            try:
                self.drive = self.make_drive(table)
                self.drive_error = None
            except PlayerError as exc:
                self.drive_error = str(exc)
                self.say(self.drive_error)
        self.table = table
        self.table_sha = sha
        self.period = table.dt
        self.controller = Controller(table, release=self._release)
        self.mode = "idle"
        self.say("loaded the table of %s (%s, %.1f s)." % (table.robot, sha[:12], table.duration))

    def _have(self):
        # type: () -> None
        table = self.table
        if table is None:  # pragma: no cover -- only called after a table is installed
            return
        self._send("have", sha256=self.table_sha, robot=table.robot, duration=table.duration,
                   barriers=[h.barrier for h in table.holds if h.kind == BARRIER])
        if self.drive_error is not None:
            self._error("hardware", self.drive_error)

    def _on_start(self, msg):
        # type: (Dict[str, Any]) -> None
        at = _finite(msg["at"], "at")
        barrier = msg.get("from_barrier")
        from_time = msg.get("from_time")
        pose = msg.get("pose")
        if barrier is not None and from_time is not None:
            raise PlayerError("give from_barrier or from_time, not both.")
        if self.table is None:
            raise PlayerError("no table is loaded; send load (and table) first.")
        if msg.get("sha256") is not None and str(msg["sha256"]).lower() != self.table_sha:
            raise PlayerError("the loaded table is %s, not %s." % (self.table_sha, msg["sha256"]))
        self._not_moving("start")
        if self.drive is None:
            raise PlayerError(self.drive_error or "the motors are not open.")
        if at > self.clock() + MAX_START_AHEAD:
            raise PlayerError("the start instant is more than %d s ahead (check the clock offset)." % MAX_START_AHEAD)
        controller = self.controller
        if controller is None or controller.t0 is not None:
            controller = Controller(self.table, release=self._release)
        if barrier is not None:
            barrier = int(barrier)
        if barrier is not None or from_time is not None or pose is not None:
            where = None if pose is None else (_finite(pose[0], "pose"), _finite(pose[1], "pose"),
                                               _finite(pose[2], "pose"))
            controller.skip_to(_finite(from_time or 0.0, "from_time"), barrier, where)
        self.controller = controller
        self.from_barrier = barrier
        self.from_time = None if from_time is None else float(from_time)
        self.releases = {}
        self.events_seen = len(controller.events)
        self.start_at = at
        self.mode = "armed"
        self._event("armed", at=at, from_barrier=barrier)

    def _on_release(self, msg):
        # type: (Dict[str, Any]) -> None
        barrier = int(msg["barrier"])
        self.releases[barrier] = _finite(msg.get("at", self.clock()), "at")

    def _on_stop(self, msg):
        # type: (Dict[str, Any]) -> None
        if self.mode == "running":
            self.mode = "stopping"
            controller = self.controller
            self.ramp = (controller.cmd_left, controller.cmd_right) if controller is not None else (0.0, 0.0)
            self._event("stopping")
            return
        if self.mode == "armed":
            self.mode = "held"
        if self.mode != "stopping":
            self._stopped("stop")

    def _on_estop(self, msg):
        # type: (Dict[str, Any]) -> None
        if self.drive is not None:
            self.drive.stop("brake")
        if self.mode in MOVING:
            self.mode = "held"
        self._stopped("estop")
        self.say("emergency stop from %s: motors off." % (self.link.peer if self.link is not None else "?"))

    def _on_bye(self, msg):
        # type: (Dict[str, Any]) -> None
        link = self.link
        moving = self.mode in MOVING
        self._hold()
        self._stopped("bye")
        if link is not None:
            try:
                link.flush()
            except LinkError:
                pass  # it has gone already; nothing more to tell it
            link.close()
        self.link = None
        self.say("conductor %s said goodbye%s." % (link.peer if link is not None else "?",
                                                   "; motors stopped and holding" if moving else ""))

    def _not_moving(self, what):
        # type: (str) -> None
        if self.mode in MOVING:
            raise PlayerError("cannot %s while the show runs (mode %s); stop first." % (what, self.mode))

    def _release(self, barrier, show_time, release_at):
        # type: (Any, float, float) -> bool
        at = self.releases.get(barrier)
        return at is not None and self.now >= at - 1e-4

    # -- the control period -----------------------------------------------------------------

    def tick(self, now):
        # type: (float) -> None
        """One control period at monotonic time ``now``."""
        self.now = now
        self.last_tick = now
        drive, controller = self.drive, self.controller
        if drive is not None and controller is not None:
            self._control(now, drive, controller)
        # Progress goes out in every state, with or without a table: it is the player's heartbeat.
        if self.link is not None and now >= self.next_progress:
            self.next_progress += PROGRESS_INTERVAL
            if self.next_progress <= now:
                self.next_progress = now + PROGRESS_INTERVAL  # fell behind: no burst to catch up
            self._progress(now)

    def _control(self, now, drive, controller):
        # type: (float, Any, Controller) -> None
        left, right, gyro = drive.read()
        if self.mode == "armed" and now >= self.start_at - 1e-4:
            # The show clock starts now: its first period advances the reference by nothing (the
            # periods of standing by before it were the filter's, not the show's).
            controller.last = now
            self.mode = "running"
            self.anchor = (now, controller.tau)
            self.arrival_lateness = 0.0
            self._send("started", at=now, from_barrier=self.from_barrier, from_time=self.from_time)
            self._event("started", at=now, from_barrier=self.from_barrier, from_time=self.from_time)
        if self.mode == "running":
            drive.command(controller.step(now, left, right, gyro))
            self._controller_events(now)
            if controller.finished:
                drive.stop("brake")
                self.mode = "done"
                self._send("done", t=now, lateness=self._lateness(now), **self._pose())
                self._event("done")
        elif self.mode == "stopping":
            controller.prepare(now, left, right, gyro)
            step = self.table.max_wheel_acceleration * self.period if self.table is not None else 1e9
            l, r = self.ramp
            biggest = max(abs(l), abs(r))
            if biggest <= step:
                drive.stop("hold")
                self.mode = "held"
                self._stopped("stop")
            else:
                scale = (biggest - step) / biggest
                self.ramp = (l * scale, r * scale)
                drive.command(Command(self.ramp[0], self.ramp[1]))
        else:
            controller.prepare(now, left, right, gyro)
        if self.log is not None and self.mode in ("running", "stopping"):
            record = dict(controller.record) if self.mode == "running" else {"t": now}
            record["stage"] = self.mode
            self.log.write(json.dumps(record) + "\n")

    def _controller_events(self, now):
        # type: (float) -> None
        controller = self.controller
        if controller is None:  # pragma: no cover
            return
        while self.events_seen < len(controller.events):
            event = controller.events[self.events_seen]
            self.events_seen += 1
            if event[0] == "settled" and event[1] == BARRIER:
                hold = controller.table.holds[controller.hold_index]
                self.arrival_lateness = self._table_now(now) - hold.t
                self._send("arrived", barrier=event[3], t=now, lateness=self.arrival_lateness, **self._pose())
                self._event("arrived", barrier=event[3])
            elif event[0] == "release":
                self.anchor = (now, controller.tau)
                self._send("released", barrier=event[1], at=now)
                self._event("released", barrier=event[1])

    def _table_now(self, now):
        # type: (float) -> float
        return self.anchor[1] + (now - self.anchor[0])

    def _lateness(self, now):
        # type: (float) -> float
        controller = self.controller
        if controller is None or self.mode not in ("running", "stopping", "done"):
            return 0.0
        if controller.mode == "wait" or self.mode == "done":
            return self.arrival_lateness if controller.mode == "wait" else self._table_now(now) - controller.tau
        return self._table_now(now) - controller.tau

    def _pose(self):
        # type: () -> Dict[str, Any]
        if self.controller is None:
            return {"x": None, "y": None, "heading": None}
        x, y, theta = self.controller.filter.pose()
        return {"x": x, "y": y, "heading": math_to_compass(theta)}

    def _progress(self, now):
        # type: (float) -> None
        controller = self.controller
        fields = self._pose()
        if controller is not None and self.mode in ("running", "stopping", "done", "held"):
            mode = controller.mode if self.mode == "running" else self.mode
            fields.update(segment=controller.table.segment_index(controller.tau), tau=controller.tau,
                          barrier=controller.waiting_at())
        else:
            mode = self.mode
            fields.update(segment=-1, tau=0.0, barrier=None)
        self._send("progress", t=now, lateness=self._lateness(now), mode=mode, **fields)

    # -- reporting --------------------------------------------------------------------------

    def _stopped(self, reason):
        # type: (str) -> None
        self._send("stopped", reason=reason, t=self.clock(), **self._pose())
        self._event("stopped", reason=reason)

    def _error(self, code, message):
        # type: (str, str) -> None
        self.say("%s: %s" % (code, message))
        self._send("error", code=code, message=message)

    def _send(self, kind, **fields):
        # type: (str, **Any) -> None
        link = self.link
        if link is None or link.closed or not link.established:
            return
        link.send_timeout = 0.0  # never wait: the control period comes first
        try:
            link.send(kind, **fields)
        except LinkError:
            # Not lost here: the conductor's last words (a stop, a bye) and its close may still
            # wait unread; the next service reads them first, then gives the link up for the
            # send's reason if they did not end it (service, within a period).
            pass

    def _event(self, name, **fields):
        # type: (str, **Any) -> None
        if self.log is not None:
            record = dict(fields)
            record.update(t=self.clock(), event=name)
            self.log.write(json.dumps(record) + "\n")

    def say(self, text):
        # type: (str) -> None
        """One line on stderr (and in the log) for the technician."""
        try:
            self.err.write("ccr_player: %s\n" % text)
            self.err.flush()
        except (OSError, IOError, ValueError):
            pass
        self._event("message", text=text)

    def _cached_count(self):
        # type: () -> int
        try:
            return sum(1 for name in os.listdir(self.cache) if name.endswith(".json"))
        except (OSError, IOError):
            return 0

    def close(self):
        # type: () -> None
        """Stop the motors and close every socket (every exit path of the player runs this)."""
        if self.drive is not None:
            self.drive.stop()
        for channel, _deadline in self.pending:
            channel.close()
        self.pending = []
        if self.link is not None:
            self.link.close()
            self.link = None
        try:
            self.listener.close()
        except (OSError, socket.error):
            pass


def listen(address, key_path, cache, log=None):
    # type: (str, str, str, Any) -> StageServer
    """A server listening on ``address`` (``HOST:PORT``; port 0 picks one) with the key in ``key_path``."""
    key = read_key(key_path)
    host, port = parse_address(address)
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
        sock.listen(8)
    except (OSError, socket.error) as exc:
        sock.close()
        raise PlayerError("cannot listen on %s (%s)." % (address, exc))
    server = StageServer(sock, key, cache, log=log)
    bound = sock.getsockname()
    server.say("listening on %s:%d (stage protocol %d)." % (host, bound[1], PROTOCOL_VERSION))
    return server



def play(controller, drive, log=None, clock=time.monotonic, sleep=time.sleep, fixes=None):
    # type: (Controller, Ev3Drive, Any, Callable[[], float], Callable[[float], None], Optional[FixReceiver]) -> None
    """Run the show: one controller step per period until the end; the caller stops the motors."""
    period = controller.table.dt
    next_tick = clock()
    if drive.gyro is not None:
        # Stand still first: the gyro's drift is learnt before the show clock starts.
        warm_until = next_tick + controller.gains["gyro_warmup"]
        while clock() < warm_until:
            left, right, gyro = drive.read()
            drive.command(controller.prepare(clock(), left, right, gyro))
            next_tick += period
            wait = next_tick - clock()
            if wait > 0:
                sleep(wait)
    while not controller.finished:
        now = clock()
        if fixes is not None:
            for taken, fx, fy, fh in fixes.poll(now):
                controller.filter.fix(taken, fx, fy, fh)
        left, right, gyro = drive.read()
        cmd = controller.step(now, left, right, gyro)
        drive.command(cmd)
        if log is not None:
            log.write(json.dumps(controller.record) + "\n")
        next_tick += period
        now = clock()
        if next_tick < now - period:
            next_tick = now  # overran by more than a period: do not try to catch up in a burst
        wait = next_tick - now
        if wait > 0:
            sleep(wait)


def _terminate(signum, frame):
    # type: (int, Any) -> None
    raise KeyboardInterrupt()


def main(argv=None):
    # type: (Optional[List[str]]) -> int
    """``python3 ccr_player.py TABLE [options]`` or ``... --listen HOST:PORT --key KEYFILE``; the exit code."""
    parser = argparse.ArgumentParser(
        prog="ccr_player.py",
        description="Play one robot's CCR table on an EV3, alone (TABLE) or cued by a conductor (--listen).")
    parser.add_argument("table", nargs="?", help="the robot's table (ROBOT.json from `ccr ev3 export`)")
    parser.add_argument("--listen", metavar="HOST:PORT",
                        help="wait for a conductor (`ccr run`) on this address instead of playing TABLE")
    parser.add_argument("--key", metavar="KEYFILE", help="the show key file (with --listen)")
    parser.add_argument("--cache", metavar="DIR",
                        help="where --listen keeps the tables it received (default: tables/ beside this file)")
    parser.add_argument("--sysfs", metavar="ROOT", help="device tree instead of /sys/class (test bench)")
    parser.add_argument("--log", metavar="FILE", help="write one JSON line per control period to FILE")
    parser.add_argument("--fixes", type=int, metavar="PORT", help="listen for external pose fixes on this UDP port")
    args = parser.parse_args(argv)
    if (args.table is None) == (args.listen is None):
        parser.error("give either TABLE or --listen HOST:PORT")
    if args.listen is not None and args.key is None:
        parser.error("--listen needs --key KEYFILE (the show key, the same file as the conductor's)")
    signal.signal(signal.SIGTERM, _terminate)
    drive = None  # type: Optional[Ev3Drive]
    server = None  # type: Optional[StageServer]
    log = None  # type: Any
    try:
        table = load_table(args.table) if args.table is not None else None
        if args.sysfs:
            use_sysfs_root(args.sysfs)
        try:
            import ev3dev2  # noqa: F401
        except ImportError:
            raise PlayerError("python-ev3dev2 is not installed; run the player on ev3dev or pip install python-ev3dev2.")
        if args.log:
            log = open(args.log, "w")
        if table is None:
            cache = args.cache or os.path.join(os.path.dirname(os.path.abspath(__file__)), "tables")
            server = listen(args.listen, args.key, cache, log)
            server.serve()
            return 0  # pragma: no cover -- serve only returns through an exception
        drive = Ev3Drive(table)
        fixes = FixReceiver(args.fixes) if args.fixes else None
        controller = Controller(table)
        controller.filter.with_covariance = fixes is not None
        play(controller, drive, log, fixes=fixes)
        return 0
    except PlayerError as exc:
        sys.stderr.write("ccr_player: error: %s\n" % exc)
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("ccr_player: interrupted; motors stopped.\n")
        return 130
    except Exception as exc:  # noqa: BLE001 -- one sentence for the technician, motors stopped below
        sys.stderr.write("ccr_player: error: %s: %s (motors stopped).\n" % (type(exc).__name__, exc))
        return 3
    finally:
        if drive is not None:
            drive.stop()
        if server is not None:
            server.close()
        if log is not None:
            log.close()


if __name__ == "__main__":
    sys.exit(main())
