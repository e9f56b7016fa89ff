"""A seeded differential-drive plant: what a real EV3 robot does with the speeds it is sent.

Error sources (all in :class:`PlantParams`, documented in docs/simulator.md): per-wheel diameter
error, track-width error, first-order motor lag, speed-regulation gain error and noise, slip that
is correlated in time, 1° encoder quantisation, actuation latency, jitter of the controller's
period, gyro bias, drift and noise, and external pose fixes with noise and latency.  One seed gives
one robot's errors and noise; the same seed always gives the same run.
"""

from __future__ import annotations

import json
import math
import os
import random
from collections import deque
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

#: The EV3 large motor's top speed (deg/s): the speed regulation cannot do more.
MOTOR_TOP_SPEED = 1050.0


@dataclass(frozen=True)
class PlantParams:
    """The plant's error model; fractions are relative (0.02 = 2 %), times in seconds.

    ``*_spread`` fields draw a fresh error per robot and seed, uniformly in ``[-spread, +spread]``,
    on top of the fixed ``*_error`` fields.
    """

    wheel_error_left: float = 0.0  # relative diameter error of the left wheel (true / nominal - 1)
    wheel_error_right: float = 0.0
    wheel_spread: float = 0.0  # each wheel's diameter error drawn in [-spread, spread]
    track_error: float = 0.0  # relative track-width error
    track_spread: float = 0.0
    motor_lag: float = 0.0  # s: first-order time constant of each motor's speed response
    gain_left: float = 1.0  # speed regulation: true steady speed / commanded speed
    gain_right: float = 1.0
    speed_noise: float = 0.0  # deg/s: standard deviation of the wheel speed noise
    slip: float = 0.0  # mean fraction of wheel travel lost to slip (correlated in time)
    slip_time: float = 1.0  # s: correlation time of the slip
    encoder_resolution: float = 1.0  # deg: one tacho count
    latency: float = 0.0  # s: from the player's command to the motor acting on it
    jitter: float = 0.0  # s: standard deviation of the controller's period
    gyro_bias: float = 0.0  # deg/s, drawn in [-bias, bias] per robot
    gyro_drift: float = 0.0  # deg/s per sqrt(s): random walk of the bias
    gyro_noise: float = 0.0  # deg: white noise on each reading
    gyro_resolution: float = 1.0  # deg: the EV3 gyro reports whole degrees
    fix_rate: float = 10.0  # Hz of external pose fixes (when the sensors include fixes)
    fix_noise_position: float = 0.01  # m
    fix_noise_heading: float = 1.0  # deg
    fix_latency: float = 0.1  # s from taking a fix to the player receiving it

    def to_json(self) -> dict[str, float]:
        """The ``--plant`` file form: every field by name."""
        return asdict(self)


#: The plant the issue measures: ±2 % wheel diameter, ±3 % track, 5 % correlated slip, 20 ms
#: latency, 50 ms motor lag, with regulation noise, a gyro as on a real EV3, fixes at 10 Hz.
STAGE = PlantParams(
    wheel_spread=0.02,
    track_spread=0.03,
    motor_lag=0.05,
    speed_noise=4.0,
    slip=0.05,
    latency=0.02,
    jitter=0.002,
    gyro_bias=0.5,
    gyro_drift=0.002,
    gyro_noise=0.3,
)

#: Errors the encoders can see: motor lag, one wheel 8 % slower than commanded, timing jitter.
ENCODER_VISIBLE = PlantParams(motor_lag=0.05, gain_right=0.92, jitter=0.003, latency=0.01, speed_noise=2.0)

#: A perfect robot (quantisation only).
IDEAL = PlantParams()

PRESETS: dict[str, PlantParams] = {"stage": STAGE, "encoder-visible": ENCODER_VISIBLE, "ideal": IDEAL}


def load_plant(spec: str | os.PathLike[str]) -> PlantParams:
    """A preset by name (``stage``, ``encoder-visible``, ``ideal``) or a JSON file of fields.

    A file may name a ``preset`` to start from; raises ``ValueError`` with a sentence otherwise.
    """
    if str(spec) in PRESETS:
        return PRESETS[str(spec)]
    try:
        data = json.loads(Path(spec).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{spec}: not a plant preset ({', '.join(PRESETS)}) or a readable JSON file ({exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{spec}: expected a JSON object of plant fields")
    base = PRESETS.get(str(data.pop("preset", "ideal")))
    if base is None:
        raise ValueError(f"{spec}: unknown preset; use one of {', '.join(PRESETS)}")
    known = {f.name for f in fields(PlantParams)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"{spec}: unknown plant field(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
    for key, value in data.items():
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{spec}: {key} must be a number")
    return replace(base, **{k: float(v) for k, v in data.items()})


class Plant:
    """One robot on the stage floor, integrated in small steps between the controller's periods.

    ``heading`` is compass degrees like everywhere in CCR; internally the state is the
    mathematical angle ``theta`` (radians, anticlockwise from +x).
    """

    #: Integration step (s): well below the motor lag and the control period.
    STEP = 0.01

    def __init__(
        self,
        params: PlantParams,
        wheel_diameter: float,
        track_width: float,
        pose: tuple[float, float, float],
        seed: int | str,
        noise_seed: int | None = None,
    ) -> None:
        self.params = params
        rng = random.Random(f"ccr-plant:{seed}")
        p = params
        self.d_left = wheel_diameter * (1.0 + p.wheel_error_left + rng.uniform(-p.wheel_spread, p.wheel_spread))
        self.d_right = wheel_diameter * (1.0 + p.wheel_error_right + rng.uniform(-p.wheel_spread, p.wheel_spread))
        self.track = track_width * (1.0 + p.track_error + rng.uniform(-p.track_spread, p.track_spread))
        self.gyro_bias_now = rng.uniform(-p.gyro_bias, p.gyro_bias)
        # The build comes from the seed; ``noise_seed`` repeats a run of the same robot with new noise.
        self.rng = rng if noise_seed is None else random.Random(f"ccr-plant:{seed}:noise:{noise_seed}")
        self.gyro_offset = 0.0  # deg: integrated bias and drift
        self.t = 0.0
        self.x, self.y = pose[0], pose[1]
        self.theta = math.radians(90.0 - pose[2])
        self.heading_travelled = 0.0  # compass degrees turned since the start (what a gyro sees)
        self.speed = [0.0, 0.0]  # true wheel speeds, deg/s
        self.angle = [0.0, 0.0]  # true wheel angles, deg
        self.slip_state = [0.0, 0.0]  # unit Ornstein-Uhlenbeck processes
        self.target = [0.0, 0.0]
        self.pending: deque[tuple[float, float, float]] = deque()
        self.v = 0.0
        self.omega = 0.0  # compass deg/s
        self.fix_due: deque[tuple[float, float, float, float, float]] = deque()
        self.next_fix = 0.0

    # --- the motors ------------------------------------------------------------------------
    def command(self, left: float, right: float) -> None:
        """The player sends wheel speeds (deg/s) now; they act after the latency."""
        self.pending.append((self.t + self.params.latency, left, right))

    def encoders(self) -> tuple[float, float]:
        """Tacho counts (whole degrees) of both wheels, as the motor driver reports them."""
        res = self.params.encoder_resolution
        return (math.floor(self.angle[0] / res) * res, math.floor(self.angle[1] / res) * res)

    def gyro(self) -> float:
        """The EV3 gyro's angle (compass degrees, whole degrees) with bias, drift and noise."""
        p = self.params
        reading = self.heading_travelled + self.gyro_offset
        if p.gyro_noise:
            reading += self.rng.gauss(0.0, p.gyro_noise)
        return float(round(reading / p.gyro_resolution) * p.gyro_resolution)

    def pose(self) -> tuple[float, float, float]:
        """The true pose (x, y, compass heading in [0, 360))."""
        return self.x, self.y, (90.0 - math.degrees(self.theta)) % 360.0

    # --- fixes -----------------------------------------------------------------------------
    def fixes(self, now: float) -> list[tuple[float, float, float, float]]:
        """Fixes that have arrived by ``now``: (taken, x, y, heading), noisy and late."""
        out = []
        while self.fix_due and self.fix_due[0][0] <= now:
            _arrives, taken, x, y, h = self.fix_due.popleft()
            out.append((taken, x, y, h))
        return out

    # --- integration -----------------------------------------------------------------------
    def advance(self, until: float, with_fixes: bool = False) -> None:
        """Integrate from the current time to ``until``."""
        p = self.params
        while self.t < until - 1e-12:
            h = min(self.STEP, until - self.t)
            while self.pending and self.pending[0][0] <= self.t + 1e-12:
                _at, left, right = self.pending.popleft()
                self.target = [left * p.gain_left, right * p.gain_right]
            blend = 1.0 - math.exp(-h / p.motor_lag) if p.motor_lag > 0 else 1.0
            travel = [0.0, 0.0]
            for i, diameter in enumerate((self.d_left, self.d_right)):
                speed = self.speed[i] + (self.target[i] - self.speed[i]) * blend
                if p.speed_noise and self.target[i] != 0.0:  # a braked motor holds still
                    speed += self.rng.gauss(0.0, p.speed_noise) * math.sqrt(blend if blend < 1.0 else 1.0)
                speed = max(-MOTOR_TOP_SPEED, min(MOTOR_TOP_SPEED, speed))
                self.speed[i] = speed
                self.angle[i] += speed * h
                loss = 0.0
                if p.slip:
                    a = math.exp(-h / p.slip_time)
                    self.slip_state[i] = a * self.slip_state[i] + math.sqrt(1.0 - a * a) * self.rng.gauss(0.0, 1.0)
                    # Slip loses travel, never adds it: mean `slip`, never below zero.
                    loss = min(0.5, p.slip * abs(self.slip_state[i]) * math.sqrt(math.pi / 2.0))
                travel[i] = speed * h * math.pi * diameter / 360.0 * (1.0 - loss)
            ds = 0.5 * (travel[0] + travel[1])
            dtheta = (travel[1] - travel[0]) / self.track
            mid = self.theta + 0.5 * dtheta
            self.x += ds * math.cos(mid)
            self.y += ds * math.sin(mid)
            self.theta += dtheta
            self.heading_travelled -= math.degrees(dtheta)
            if p.gyro_drift:
                self.gyro_bias_now += p.gyro_drift * math.sqrt(h) * self.rng.gauss(0.0, 1.0)
            self.gyro_offset += self.gyro_bias_now * h
            self.v = ds / h
            self.omega = -math.degrees(dtheta) / h
            self.t += h
            if with_fixes and self.t >= self.next_fix:
                self.next_fix += 1.0 / p.fix_rate
                x, y, heading = self.pose()
                self.fix_due.append(
                    (
                        self.t + p.fix_latency,
                        self.t,
                        x + self.rng.gauss(0.0, p.fix_noise_position),
                        y + self.rng.gauss(0.0, p.fix_noise_position),
                        heading + self.rng.gauss(0.0, p.fix_noise_heading),
                    )
                )

    def next_period(self, dt: float) -> float:
        """The controller's next period: ``dt`` with jitter (never shorter than half of it)."""
        if not self.params.jitter:
            return dt
        return max(0.5 * dt, dt + self.rng.gauss(0.0, self.params.jitter))

    def truth(self) -> dict[str, Any]:
        """The robot's true build (for reports): wheel diameters, track width."""
        return {"wheel_diameter_left": self.d_left, "wheel_diameter_right": self.d_right, "track_width": self.track}
