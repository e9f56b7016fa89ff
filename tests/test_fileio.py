"""The one atomic writer: file modes follow the umask, and a killed writer's temporary goes away."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from ccr.fileio import STALE_AFTER, pending_file, write_atomic, write_atomic_chunks

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("umask", [0o022, 0o002, 0o077, 0o027])
def test_a_new_file_gets_the_umask_mode(umask: int, tmp_path: Path) -> None:
    old = os.umask(umask)
    try:
        write_atomic(tmp_path / "plan.json", "{}")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "plan.json").stat().st_mode) == 0o666 & ~umask


def test_an_existing_file_keeps_its_mode(tmp_path: Path) -> None:
    target = tmp_path / "plan.json"
    target.write_text("old", encoding="utf-8")
    target.chmod(0o640)
    write_atomic(target, "new")
    assert target.read_text(encoding="utf-8") == "new"
    assert stat.S_IMODE(target.stat().st_mode) == 0o640


def test_chunks_are_written_as_their_join(tmp_path: Path) -> None:
    chunks = ["{", '"a":', "é" * 3, *(["x" * 1000] * 3000), "}"]  # past one gathered write
    write_atomic_chunks(tmp_path / "plan.json", iter(chunks))
    assert (tmp_path / "plan.json").read_text(encoding="utf-8") == "".join(chunks)


def test_a_failing_chunk_leaves_the_old_file_and_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "plan.json"
    target.write_text("old", encoding="utf-8")

    def chunks() -> Iterator[str]:
        yield "x" * (2 << 20)  # already written to the temporary when the next one fails
        raise ValueError("Out of range float values are not JSON compliant")

    with pytest.raises(ValueError, match="JSON compliant"):
        write_atomic_chunks(target, chunks())
    assert target.read_text(encoding="utf-8") == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["plan.json"]


def test_a_pending_file_takes_the_place_of_the_target_only_when_committed(tmp_path: Path) -> None:
    target = tmp_path / "plan.json"
    target.write_text("old", encoding="utf-8")
    target.chmod(0o640)
    with pending_file(target) as pending:
        assert pending.temporary.parent == tmp_path and str(os.getpid()) in pending.temporary.name
        assert stat.S_IMODE(pending.temporary.stat().st_mode) == 0o640  # ready for another process
        pending.temporary.write_text("abandoned", encoding="utf-8")
    assert target.read_text(encoding="utf-8") == "old"
    with pytest.raises(KeyboardInterrupt), pending_file(target) as pending:
        pending.temporary.write_text("interrupted", encoding="utf-8")
        raise KeyboardInterrupt
    assert [p.name for p in tmp_path.iterdir()] == ["plan.json"]
    with pending_file(target) as pending:
        pending.temporary.write_text("new", encoding="utf-8")
        pending.commit()
    assert target.read_text(encoding="utf-8") == "new"
    assert stat.S_IMODE(target.stat().st_mode) == 0o640
    assert [p.name for p in tmp_path.iterdir()] == ["plan.json"]


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_temporaries_of_a_dead_writer_are_removed(tmp_path: Path) -> None:
    dead = tmp_path / f".plan.json.{_dead_pid()}.abc123.tmp"
    dead.write_text("torn", encoding="utf-8")
    write_atomic(tmp_path / "plan.json", "{}")
    assert not dead.exists()


def test_temporaries_of_a_live_writer_are_kept(tmp_path: Path) -> None:
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        live = tmp_path / f".plan.json.{sleeper.pid}.abc123.tmp"
        live.write_text("being written", encoding="utf-8")
        write_atomic(tmp_path / "plan.json", "{}")
        assert live.exists()
    finally:
        sleeper.kill()
        sleeper.wait()


@pytest.mark.parametrize(("age", "removed"), [(STALE_AFTER + 60, True), (5.0, False)], ids=["old", "recent"])
def test_temporaries_without_a_pid_go_by_age(age: float, removed: bool, tmp_path: Path) -> None:
    legacy = tmp_path / ".plan.json.k3j_x9.tmp"
    legacy.write_text("torn", encoding="utf-8")
    then = time.time() - age
    os.utime(legacy, (then, then))
    write_atomic(tmp_path / "plan.json", "{}")
    assert legacy.exists() != removed


def test_a_writer_killed_mid_write_leaves_nothing_for_long(tmp_path: Path) -> None:
    """A real writer, killed (SIGKILL) between writing its temporary and renaming it."""
    code = (
        "import os, sys, time\n"
        "import ccr.fileio as f\n"
        "os.replace = lambda a, b: (print('written', flush=True), time.sleep(60))\n"
        f"f.write_atomic({str(tmp_path / 'plan.json')!r}, 'x' * 100000)\n"
    )
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    with subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True) as proc:
        try:
            assert proc.stdout is not None and proc.stdout.readline().strip() == "written"
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
        finally:
            if proc.poll() is None:
                proc.kill()
    left = [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    assert left, "the killed writer should have left its temporary"
    write_atomic(tmp_path / "plan.json", "{}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.json"]
