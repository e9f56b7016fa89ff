"""A fake EV3 device tree that a plant keeps moving, for the real player on real python-ev3dev2.

:func:`make_tree` writes ``ROOT/tacho-motor/motorN/`` folders with the attribute files that
python-ev3dev2's ``LargeMotor`` opens (group read/write bits as the library expects).
:class:`SysfsPlant` then runs a :class:`~ccr.targets.sim.plant.Plant` in real time: it reads the
``command`` and ``speed_sp`` the player writes, and rewrites ``position``, ``speed`` and ``state``
in place (the library keeps its files open), each value padded to a fixed width so that a shorter
number never leaves stale digits behind.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

from ccr.targets.sim.plant import Plant

#: Width of every value the plant writes: longer than any count a show reaches.
FIELD = 15


def make_tree(root: Path, ports: tuple[str, ...] = ("B", "C"), gyro_port: str | None = None) -> list[Path]:
    """Create a tacho motor per port (``motor0`` on the first) and optionally a gyro; the motor folders."""
    if gyro_port is not None:
        sensor = root / "lego-sensor" / "sensor0"
        sensor.mkdir(parents=True, exist_ok=True)
        for name, text, mode in (
            ("address", f"ev3-ports:in{gyro_port}", 0o444),
            ("driver_name", "lego-ev3-gyro", 0o444),
            ("modes", "GYRO-ANG GYRO-RATE GYRO-FAS GYRO-G&A GYRO-CAL", 0o444),
            ("mode", "GYRO-ANG", 0o664),
            ("decimals", "0", 0o444),
            ("num_values", "1", 0o444),
            ("units", "deg", 0o444),
            ("bin_data_format", "s16", 0o444),
            ("value0", "0".ljust(FIELD), 0o444),
        ):
            path = sensor / name
            path.write_text(text + "\n")
            path.chmod(mode)
    folders = []
    for i, port in enumerate(ports):
        folder = root / "tacho-motor" / f"motor{i}"
        folder.mkdir(parents=True, exist_ok=True)
        files = {
            "address": (f"ev3-ports:out{port}", 0o444),
            "driver_name": ("lego-ev3-l-motor", 0o444),
            "max_speed": ("1050", 0o444),
            "count_per_rot": ("360", 0o444),
            "commands": ("run-forever run-to-abs-pos run-to-rel-pos run-timed run-direct stop reset", 0o444),
            "stop_actions": ("coast brake hold", 0o444),
            "command": ("", 0o620),
            "speed_sp": ("0", 0o664),
            "stop_action": ("coast", 0o664),
            "polarity": ("normal", 0o664),
            "position": ("0", 0o664),
            "speed": ("0", 0o444),
            "state": ("", 0o444),
        }
        for name, (text, mode) in files.items():
            path = folder / name
            path.write_text(text.ljust(FIELD) + "\n" if name in ("position", "speed", "state") else text + "\n")
            path.chmod(mode)
        folders.append(folder)
    return folders


def _first_line(path: Path) -> str:
    with open(path, "rb") as handle:
        return handle.read().split(b"\n", 1)[0].decode("ascii", "replace").strip()


class _Attribute:
    """One attribute file kept open and rewritten in place, as sysfs would show a new value."""

    def __init__(self, path: Path) -> None:
        self.handle = open(path, "r+b")  # noqa: SIM115 -- held open for the plant's lifetime

    def write(self, value: str) -> None:
        self.handle.seek(0)
        self.handle.write(value.ljust(FIELD).encode("ascii") + b"\n")
        self.handle.flush()

    def close(self) -> None:
        self.handle.close()


class SysfsPlant:
    """Moves ``plant`` in real time from what the player writes into the fake tree at ``folders``.

    Runs in a thread (``start`` / ``stop``); ``trace`` records (monotonic time, x, y, heading)
    every ``period`` seconds; ``commands`` records every command string seen per motor.
    """

    def __init__(self, plant: Plant, folders: list[Path], period: float = 0.004) -> None:
        self.plant = plant
        self.folders = folders
        self.period = period
        self.trace: list[tuple[float, float, float, float]] = []
        self.commands: list[list[str]] = [[] for _ in folders]
        self.t0 = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None

    def start(self) -> None:
        """Begin moving (the plant's time 0 is now)."""
        self.t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="sysfs-plant", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread (the plant stays where it is)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)

    def last_command(self, motor: int) -> str:
        """The command the player last wrote to ``motor`` (read from the file now)."""
        return _first_line(self.folders[motor] / "command")

    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as exc:  # reported to the test through .error
            self.error = exc

    def _loop(self) -> None:
        position = [_Attribute(f / "position") for f in self.folders]
        speed = [_Attribute(f / "speed") for f in self.folders]
        state = [_Attribute(f / "state") for f in self.folders]
        gyro_file = self.folders[0].parent.parent / "lego-sensor" / "sensor0" / "value0"
        gyro = _Attribute(gyro_file) if gyro_file.exists() else None
        target = [0.0, 0.0]  # a missing motor stays still
        last_cmd = ["" for _ in self.folders]
        next_tick = self.t0
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                for i, folder in enumerate(self.folders):
                    cmd = _first_line(folder / "command")
                    if cmd != last_cmd[i]:
                        self.commands[i].append(cmd)
                        last_cmd[i] = cmd
                    sp = _first_line(folder / "speed_sp")
                    polarity = -1.0 if _first_line(folder / "polarity") == "inversed" else 1.0
                    running = cmd == "run-forever"
                    target[i] = polarity * float(sp or 0) if running else 0.0
                self.plant.advance(now - self.t0)
                self.plant.command(target[0], target[1])
                counts = self.plant.encoders()
                for i in range(len(self.folders)):
                    polarity = -1.0 if _first_line(self.folders[i] / "polarity") == "inversed" else 1.0
                    position[i].write(str(int(polarity * counts[i])))
                    speed[i].write(str(round(polarity * self.plant.speed[i])))
                    state[i].write("running" if abs(self.plant.speed[i]) > 1.0 else "")
                if gyro is not None:
                    gyro.write(str(round(self.plant.gyro())))
                x, y, heading = self.plant.pose()
                self.trace.append((now, x, y, heading))
                next_tick += self.period
                wait = next_tick - time.monotonic()
                if wait > 0:
                    time.sleep(wait)
                elif wait < -0.05:
                    next_tick = time.monotonic()
        finally:
            for attr in (*position, *speed, *state, *([gyro] if gyro else [])):
                attr.close()


def heading_error(a: float, b: float) -> float:
    """|a - b| in compass degrees, folded into [0, 180]."""
    return abs((a - b + 180.0) % 360.0 - 180.0)


def pose_at(trace: list[tuple[float, float, float, float]], when: float) -> tuple[float, float, float]:
    """The plant's recorded pose at monotonic time ``when`` (the first record at or after it)."""
    for t, x, y, heading in trace:
        if t >= when:
            return x, y, heading
    _t, x, y, heading = trace[-1]
    return x, y, heading


