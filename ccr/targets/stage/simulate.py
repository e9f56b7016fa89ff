"""A simulated stage on one machine: a real ``ccr_player.py`` process per robot on 127.0.0.1.

Each robot gets its own fake EV3 device tree (``ccr.targets.sim.sysfs.make_tree``) and its own
player process listening on a free loopback port, exactly as on a brick (``--listen``, ``--key``,
``--sysfs``).  One helper process (``python -m ccr.targets.stage.simulate PLANTS.json``) runs the
simulator's plant for every tree (:class:`~ccr.targets.sim.sysfs.SysfsPlant`): it reads the speeds
the players write and moves the encoders.  The plants live outside the conductor's process so
that the conductor's CPU figures are its own, and so that killing the conductor (a fault test)
leaves the robots' bodies running, as on stage.

Every child is started so that it dies with its parent (``PR_SET_PDEATHSIG`` on Linux) and is
killed in :meth:`SimulatedStage.close`: a test or a ``ccr run --simulate`` that is killed leaves
no player listening behind.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from ccr.targets.ev3.table import PLAYER_FILE, deployable_robots, export_tables
from ccr.targets.sim.plant import IDEAL, Plant, PlantParams
from ccr.targets.sim.sysfs import SysfsPlant, make_tree
from ccr.targets.stage.config import new_key, write_stage

__all__ = ["HOST", "SIMULATED_SILENCE", "SimulatedRobot", "SimulatedStage", "SimulationError"]

#: The simulated stage never listens anywhere but on the loopback interface.
HOST = "127.0.0.1"
#: The plants' period (s): the plant integrates in 10 ms steps anyway, the player runs every 20 ms.
PLANT_PERIOD = 0.01
_LISTENING = re.compile(r"listening on 127\.0\.0\.1:(\d+)")
#: The conductor's silence limit (s) on a simulated stage: every player shares this computer with
#: whatever else runs on it, and one starved for the protocol's 0.3 s is not a lost robot.  The
#: players keep their 0.3 s (a silent conductor still stops them); a stage file may say otherwise.
SIMULATED_SILENCE = 1.0
#: How long a player may take to start listening (importing python-ev3dev2 on a loaded machine).
START_TIMEOUT = 30.0


class SimulationError(RuntimeError):
    """The simulated stage could not be set up; the message is one sentence."""


def _die_with_parent() -> None:  # pragma: no cover -- runs in the child between fork and exec
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        pr_set_pdeathsig = 1
        libc.prctl(pr_set_pdeathsig, signal.SIGTERM)
    except (OSError, AttributeError):
        pass


@dataclass
class SimulatedRobot:
    """One robot of the simulated stage: its tree, its port, its player process."""

    name: str
    port: int
    root: Path
    motors: list[Path]
    log: Path
    stderr: Path
    process: subprocess.Popen[bytes] | None = None

    @property
    def address(self) -> tuple[str, int]:
        """Where its player listens."""
        return HOST, self.port

    def commands(self) -> list[str]:
        """The command each motor file holds now (``run-forever``, ``stop`` ...)."""
        out = []
        for folder in self.motors:
            try:
                out.append((folder / "command").read_text(encoding="ascii").split("\n", 1)[0].strip())
            except OSError:
                out.append("")
        return out

    def stopped(self) -> bool:
        """Whether every motor's last command is a stop (what the motor files say)."""
        return all(c in ("stop", "") for c in self.commands())

    def position(self) -> list[float]:
        """The encoder counts the plant has written into the motor files."""
        out = []
        for folder in self.motors:
            try:
                out.append(float((folder / "position").read_text(encoding="ascii").split("\n", 1)[0] or 0))
            except (OSError, ValueError):
                out.append(0.0)
        return out


@dataclass
class SimulatedStage:
    """Players and plants for every deployable robot of ``plan`` (a plan.json document).

    ``plants`` overrides the plant of named robots (e.g. a robot whose motors run 30 % slow);
    ``directory`` keeps the trees, logs, key and stage file (a temporary folder by default, removed
    on :meth:`close`).  Use as a context manager; :attr:`stage_file` is ready once it is entered.
    """

    plan: dict[str, Any]
    plant: PlantParams = IDEAL
    plants: dict[str, PlantParams] = field(default_factory=dict)
    seed: int = 0
    directory: Path | None = None
    lost_robot: str = "stop-all"
    osc_listen: tuple[str, int] | None = None
    #: The stage file's ``[safety] silence``: the conductor's limit before a robot is lost.
    silence: float | None = SIMULATED_SILENCE
    #: The stage file's ``[safety] late_margin`` (None: the default).
    late_margin: float | None = None
    robots: dict[str, SimulatedRobot] = field(default_factory=dict, init=False)
    stage_file: Path = field(default=Path(), init=False)
    key_file: Path = field(default=Path(), init=False)
    _plant_process: subprocess.Popen[bytes] | None = field(default=None, init=False)
    _own_directory: bool = field(default=False, init=False)

    def __enter__(self) -> SimulatedStage:
        try:
            self.start()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def start(self) -> None:
        """Build the trees, start the plant process and one player per robot; wait until they listen."""
        if self.directory is None:
            self.directory = Path(tempfile.mkdtemp(prefix="ccr-stage-"))
            self._own_directory = True
        base = self.directory
        base.mkdir(parents=True, exist_ok=True)
        ev3 = base / "ev3"
        export_tables(self.plan, ev3)
        self.key_file = base / "show.key"
        if not self.key_file.exists():
            new_key(self.key_file)
        deployable = deployable_robots(self.plan)
        if not deployable:
            raise SimulationError("the show has no robot to put on stage (only simulated performers)")
        specs = []
        for index, robot in enumerate(deployable):
            name = robot["name"]
            root = base / "robots" / f"r{index}"
            motors = make_tree(root / "sys")
            rtype = robot["type"]
            pose = robot["initial_pose"]
            specs.append(
                {
                    "name": name,
                    "motors": [str(m) for m in motors],
                    "params": asdict(self.plants.get(name, self.plant)),
                    "wheel_diameter": rtype["wheel_diameter"],
                    "track_width": rtype["track_width"],
                    "pose": [pose["x"], pose["y"], pose["heading"]],
                    "seed": f"{self.seed}:{name}",
                }
            )
            self.robots[name] = SimulatedRobot(
                name=name, port=0, root=root, motors=motors, log=root / "player.log", stderr=root / "player.err"
            )
        spec_file = base / "plants.json"
        spec_file.write_text(json.dumps(specs), encoding="utf-8")
        with open(base / "plants.err", "wb") as err:
            self._plant_process = subprocess.Popen(
                [sys.executable, "-m", "ccr.targets.stage.simulate", str(spec_file)],
                stdin=subprocess.PIPE,
                stdout=subprocess.DEVNULL,
                stderr=err,
                preexec_fn=_die_with_parent,  # noqa: PLW1509 -- no thread of ours runs between fork and exec
                env=_child_env(),
            )
        for sim in self.robots.values():
            self._start_player(sim, ev3 / PLAYER_FILE)  # all at once: each takes a while to import
        deadline = time.monotonic() + START_TIMEOUT
        for sim in self.robots.values():
            self._wait_listening(sim, deadline)
        write_stage(
            base / "stage.toml",
            self.key_file,
            {name: r.address for name, r in self.robots.items()},
            lost_robot=self.lost_robot,
            osc_listen=self.osc_listen,
            silence=self.silence,
            late_margin=self.late_margin,
        )
        self.stage_file = base / "stage.toml"

    def _start_player(self, robot: SimulatedRobot, player_file: Path) -> None:
        cache = robot.root / "cache"
        cache.mkdir(exist_ok=True)
        command = [
            sys.executable, str(player_file),
            "--listen", f"{HOST}:0",  # the player binds a free port and says which
            "--key", str(self.key_file),
            "--sysfs", str(robot.root / "sys"),
            "--cache", str(cache),
            "--log", str(robot.log),
        ]
        with open(robot.stderr, "wb") as err:
            robot.process = subprocess.Popen(
                command,
                stdin=subprocess.DEVNULL,
                stdout=err,
                stderr=err,
                preexec_fn=_die_with_parent,  # noqa: PLW1509 -- no thread of ours runs between fork and exec
                cwd=robot.root,
            )

    def _wait_listening(self, robot: SimulatedRobot, deadline: float) -> None:
        """Wait for the player's "listening on 127.0.0.1:PORT" line; its port."""
        while True:
            process = robot.process
            assert process is not None
            text = robot.stderr.read_text(encoding="utf-8", errors="replace")
            found = _LISTENING.search(text)
            if found:
                robot.port = int(found.group(1))
                return
            if process.poll() is not None:
                last = text.strip().splitlines()[-1] if text.strip() else f"exit status {process.returncode}"
                raise SimulationError(f"the simulated player of {robot.name} did not start: {last}")
            if time.monotonic() > deadline:
                raise SimulationError(f"the simulated player of {robot.name} did not listen within {START_TIMEOUT:g} s")
            time.sleep(0.05)

    def kill(self, name: str) -> None:
        """Kill robot ``name``'s player process at once (SIGKILL: no goodbye, as a crash)."""
        process = self.robots[name].process
        if process is not None and process.poll() is None:
            process.kill()
            process.wait(timeout=10)

    def close(self) -> None:
        """Stop every player (SIGTERM, then SIGKILL) and the plants; remove a temporary folder."""
        for robot in self.robots.values():
            if robot.process is not None and robot.process.poll() is None:
                robot.process.terminate()
        for robot in self.robots.values():
            if robot.process is not None:
                try:
                    robot.process.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    robot.process.kill()
                    robot.process.wait(timeout=5)
        if self._plant_process is not None:
            with contextlib.suppress(OSError):
                if self._plant_process.stdin is not None:
                    self._plant_process.stdin.close()
            try:
                self._plant_process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self._plant_process.kill()
                self._plant_process.wait(timeout=5)
            self._plant_process = None
        if self._own_directory and self.directory is not None:
            shutil.rmtree(self.directory, ignore_errors=True)
            self._own_directory = False


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    # The plant process imports ccr from wherever this process did (a worktree, a venv):
    # this file is ROOT/ccr/targets/stage/simulate.py.
    root = str(Path(__file__).resolve().parents[3])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


# --- the plant process -----------------------------------------------------------------------


def run_plants(specs: list[dict[str, Any]], stop: threading.Event) -> list[SysfsPlant]:
    """Run one :class:`SysfsPlant` per spec until ``stop`` is set; the plants (stopped)."""
    plants = []
    known = set(PlantParams.__dataclass_fields__)
    for spec in specs:
        params = PlantParams(**{k: v for k, v in spec["params"].items() if k in known})
        pose = tuple(spec["pose"])
        body = Plant(params, spec["wheel_diameter"], spec["track_width"], (pose[0], pose[1], pose[2]), spec["seed"])
        harness = SysfsPlant(body, [Path(m) for m in spec["motors"]], period=PLANT_PERIOD)
        harness.start()
        plants.append(harness)
    stop.wait()
    for harness in plants:
        harness.stop()
    return plants


def _plants_main(argv: list[str]) -> int:
    """``python -m ccr.targets.stage.simulate PLANTS.json``: run until stdin closes or SIGTERM."""
    specs = json.loads(Path(argv[0]).read_text(encoding="utf-8"))
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda _sig, _frame: stop.set())

    def _watch_stdin() -> None:
        with contextlib.suppress(OSError, ValueError):
            sys.stdin.buffer.read()  # returns at EOF: the stage that started us has gone
        stop.set()

    threading.Thread(target=_watch_stdin, daemon=True).start()
    run_plants(specs, stop)
    return 0


if __name__ == "__main__":
    sys.exit(_plants_main(sys.argv[1:]))
