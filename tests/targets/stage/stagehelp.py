"""Shows, processes and bounded waits for the stage tests (real players over 127.0.0.1)."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import ccr
from ccr.targets.ev3.table import deployable_robots, robot_table
from ccr.targets.stage.conductor import Conductor, ShowResult
from ccr.targets.stage.config import load_stage
from ccr.targets.stage.events import StageEvent
from ccr.targets.stage.simulate import SimulatedRobot
from tests.targets.ev3.children import interruptible_children
from tests.targets.shows import side_by_side

ROOT = Path(ccr.__file__).resolve().parent.parent

#: The conductor's silence limit in tests that are not about it: the machine running the tests is
#: shared by many jobs, and a player starved for 0.3 s would be "lost" with the protocol's limit.
#: The tests of that limit (a frozen player, a frozen conductor) keep the protocol's 0.3 s; the
#: players always do.
TEST_SILENCE = 1.0

#: Two robots side by side meet at one barrier, then drive on (about 6 s of show).
PAIR = side_by_side([(0.4, 0.4), (0.4, 0.4)])

#: Two robots with a long drive each (a fault has time to happen mid-move).
LONG_PAIR = side_by_side([(1.5, 1.5), (1.0, 1.0)], width=6, start_x=-2)


def cli(*args: str, timeout: float = 120.0, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    """``python -m ccr.cli ARGS`` as the user runs it, bounded in time."""
    return subprocess.run([sys.executable, "-m", "ccr.cli", *args], capture_output=True, text=True,
                          timeout=timeout, check=False, env=env(), cwd=cwd)


def start_cli(*args: str, cwd: Path | None = None) -> subprocess.Popen[str]:
    """``python -m ccr.cli ARGS`` started in the background (the caller kills it in ``finally``);
    it takes a test's SIGINT as Ctrl-C, whatever this process inherited."""
    with interruptible_children():
        return subprocess.Popen([sys.executable, "-m", "ccr.cli", *args], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, env=env(), cwd=cwd)


def env() -> dict[str, str]:
    """The environment for a child that imports this checkout's ccr."""
    out = dict(os.environ)
    out["PYTHONPATH"] = str(ROOT) + (os.pathsep + out["PYTHONPATH"] if out.get("PYTHONPATH") else "")
    return out


def wait_until(predicate: Callable[[], bool], timeout: float, what: str, step: float = 0.01) -> float:
    """Poll ``predicate`` until true; the monotonic time it became true.  Fails the test after ``timeout``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return time.monotonic()
        time.sleep(step)
    raise AssertionError(f"{what}: not within {timeout} s")


def driving(robot: SimulatedRobot) -> bool:
    """Whether the motor files say the robot drives: both motors run and the wheels have turned."""
    return all(c == "run-forever" for c in robot.commands()) and max(abs(p) for p in robot.position()) > 30


def tables_of(plan: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Every deployable robot's table document."""
    return {r["name"]: robot_table(plan, r) for r in deployable_robots(plan)}


class ConductorThread:
    """A real :class:`Conductor` (the real protocol) for the stage file ``stage_file``, run in a thread."""

    def __init__(self, stage_file: Path, plan: dict[str, Any], **kwargs: Any) -> None:
        self.logged: list[str] = []
        self.conductor = Conductor(plan, tables_of(plan), load_stage(stage_file), log=self.logged.append, **kwargs)
        self.events: list[StageEvent] = []
        self.conductor.subscribe(self.events.append)
        self.result: ShowResult | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        self.result = self.conductor.run()

    def start(self) -> ConductorThread:
        self.thread.start()
        return self

    def join(self, timeout: float) -> ShowResult:
        self.thread.join(timeout)
        assert self.result is not None, f"the conductor did not finish within {timeout} s"
        return self.result

    def kinds(self, kind: str) -> list[StageEvent]:
        return [e for e in list(self.events) if e.kind == kind]


class FollowedRun:
    """``python -m ccr.cli ARGS`` in the background, its output read line by line as it comes.

    A test waits for a line (:meth:`wait_line`) to act at that moment of the run (send a cue);
    :meth:`finish` waits for the exit, and the process is killed if it outlives that (use as a
    context manager: it is killed on the way out whatever happens).
    """

    def __init__(self, *args: str, cwd: Path | None = None) -> None:
        self.proc = start_cli(*args, cwd=cwd)
        self.out: list[str] = []
        self.err: list[str] = []
        self._readers = [
            threading.Thread(target=self._read, args=(self.proc.stdout, self.out), daemon=True),
            threading.Thread(target=self._read, args=(self.proc.stderr, self.err), daemon=True),
        ]
        for reader in self._readers:
            reader.start()

    @staticmethod
    def _read(stream: Any, into: list[str]) -> None:
        with stream:
            for line in stream:
                into.append(line)

    def wait_line(self, needle: str, timeout: float) -> str:
        """The first line of standard output containing ``needle``; fails after ``timeout`` s or
        when the run ends without it."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for line in list(self.out):
                if needle in line:
                    return line
            if self.proc.poll() is not None and not any(r.is_alive() for r in self._readers):
                break
            time.sleep(0.01)
        raise AssertionError(f"no line with {needle!r} within {timeout} s:\n{''.join(self.out)}{''.join(self.err)}")

    def finish(self, timeout: float) -> tuple[int, str, str]:
        """Wait for the exit (killing the run after ``timeout`` s); the code, stdout and stderr."""
        try:
            code = self.proc.wait(timeout=timeout)
        finally:
            self.kill()
        for reader in self._readers:
            reader.join(10)
        return code, "".join(self.out), "".join(self.err)

    def kill(self) -> None:
        """Kill the run if it still runs (idempotent)."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)
        for reader in self._readers:
            reader.join(10)  # they close the pipes at the end of the output

    def __enter__(self) -> FollowedRun:
        return self

    def __exit__(self, *exc: object) -> None:
        self.kill()


@contextlib.contextmanager
def frozen_process(proc: subprocess.Popen[Any]) -> Iterator[None]:
    """``proc`` frozen (SIGSTOP: its sockets open, nothing said) for the block, and continued
    after it whatever happens (a test that fails must not leave a frozen process behind)."""
    proc.send_signal(signal.SIGSTOP)
    try:
        yield
    finally:
        with contextlib.suppress(ProcessLookupError):
            proc.send_signal(signal.SIGCONT)
