"""Starting a real ``ccr view`` process on 127.0.0.1 for the tests, bounded in time."""

from __future__ import annotations

import json
import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[3]
START_TIMEOUT_S = 90.0  # a cold compile of a small show on a busy 2-core machine, with margin


@dataclass
class Viewer:
    """A running ``ccr view``: its process, its address and what it printed."""

    proc: subprocess.Popen[str]
    url: str
    stdout: list[str] = field(default_factory=list)
    stderr: list[str] = field(default_factory=list)
    readers: list[threading.Thread] = field(default_factory=list)

    def get(self, route: str) -> Any:
        """GET a JSON endpoint."""
        with urllib.request.urlopen(self.url + route.lstrip("/"), timeout=10) as resp:
            return json.loads(resp.read())

    def post(self, route: str, doc: object) -> tuple[int, str]:
        """POST JSON; (status, body text)."""
        req = urllib.request.Request(
            self.url + route.lstrip("/"),
            data=json.dumps(doc).encode(),
            headers={"Content-Type": "application/json"},
            method="POST",
        )
        try:
            with urllib.request.urlopen(req, timeout=10) as resp:
                return resp.status, resp.read().decode()
        except urllib.error.HTTPError as exc:
            return exc.code, exc.read().decode()

    def wait_version(self, above: int, timeout: float = 30.0) -> int:
        """Wait until the server has published a version above ``above``."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            v = int(self.get("/api/status")["version"])
            if v > above:
                return v
            time.sleep(0.05)
        raise AssertionError(f"no version above {above} within {timeout} s; stderr: {self.stderr}")

    def stop(self) -> int:
        """Ctrl-C, as a person stops it; the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        for reader in self.readers:  # they end at the pipes' end of file
            reader.join(timeout=10)
        for stream in (self.proc.stdout, self.proc.stderr):
            if stream is not None:
                stream.close()
        return int(self.proc.returncode)


def start_viewer(show: Path, out: Path, *extra: str) -> Viewer:
    """Run ``python -m ccr.cli view SHOW --port 0 --no-browser`` and wait for its address."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "ccr.cli", "view", str(show), "--port", "0", "--no-browser", "--out", str(out), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=ROOT,
    )
    lines: queue.Queue[str] = queue.Queue()
    viewer = Viewer(proc, "")

    def drain(stream: Any, into: list[str], forward: bool) -> None:
        for line in stream:
            into.append(line.rstrip("\n"))
            if forward:
                lines.put(line)

    assert proc.stdout is not None and proc.stderr is not None
    viewer.readers = [
        threading.Thread(target=drain, args=(proc.stdout, viewer.stdout, True), daemon=True),
        threading.Thread(target=drain, args=(proc.stderr, viewer.stderr, False), daemon=True),
    ]
    for reader in viewer.readers:
        reader.start()
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        try:
            line = lines.get(timeout=0.2)
        except queue.Empty:
            if proc.poll() is not None:
                viewer.stop()
                raise AssertionError(f"ccr view exited with {proc.returncode}: {viewer.stderr}") from None
            continue
        found = re.search(r"http://127\.0\.0\.1:\d+/", line)
        if found:
            viewer.url = found.group(0)
            return viewer
    proc.kill()
    viewer.stop()
    raise AssertionError(f"ccr view printed no address within {START_TIMEOUT_S} s: {viewer.stderr}")
