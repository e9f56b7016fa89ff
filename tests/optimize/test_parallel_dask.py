"""``--scheduler``: the same work units on a real Dask distributed cluster (a ``LocalCluster`` on
127.0.0.1) give the plan ``--jobs 1`` gives, byte for byte; a missing Dask or an unreachable
scheduler is a clear command-line error (exit 2), never a traceback."""

from __future__ import annotations

import sys
from collections.abc import Iterator, Sequence
from pathlib import Path

import pytest

from ccr.cli import main
from ccr.compile import compile_file
from ccr.optimize import Workers, WorkersError, WorkersWarning
from tests.optimize.test_parallel import SHOW

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    """A one-worker cluster in this process, listening on 127.0.0.1 only."""
    cluster = distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=False,
        host="127.0.0.1",
        protocol="tcp://",  # a real socket, as a remote cluster is reached (not in-process queues)
        dashboard_address=None,
        worker_dashboard_address=None,
    )
    try:
        yield cluster.scheduler_address
    finally:
        cluster.close(timeout=10)


@pytest.fixture
def show(tmp_path: Path) -> Path:
    path = tmp_path / "show.py"
    path.write_text(SHOW, encoding="utf-8")
    return path


def test_the_cluster_gives_the_plan_one_process_gives(show: Path, scheduler: str) -> None:
    serial = compile_file(show, jobs=1).plan.dumps()
    assert compile_file(show, scheduler=scheduler).plan.dumps() == serial


def test_the_cluster_really_runs_the_units(scheduler: str) -> None:
    with Workers(scheduler=scheduler) as workers:
        names = workers.map(_thread_names, list(range(20)))
    assert len(names) == 20
    assert all(n != "MainThread" for n in names), names  # the cluster's worker thread, not ours


def _thread_names(items: Sequence[int]) -> list[str]:
    import threading

    return [threading.current_thread().name for _ in items]


def test_ccr_compile_with_scheduler_writes_the_same_plan(
    show: Path, scheduler: str, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(show.parent)
    assert main(["compile", "show.py", "-q", "--jobs", "1", "--out", "one"]) == 0
    assert main(["compile", "show.py", "-q", "--scheduler", scheduler, "--out", "dask"]) == 0
    one = (show.parent / "one" / "plan.json").read_bytes()
    assert (show.parent / "dask" / "plan.json").read_bytes() == one
    assert "Traceback" not in capsys.readouterr().err


def test_an_unreachable_scheduler_is_a_bad_command_line(
    show: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(show.parent)
    monkeypatch.setenv("CCR_SCHEDULER_TIMEOUT", "1")  # the worker process may be spawned: not an attribute
    (show.parent / "out").mkdir()
    (show.parent / "out" / "plan.json").write_text("the old plan", encoding="utf-8")
    # Port 9 (discard) has no scheduler on a test machine; the connection is refused until the timeout.
    code = main(["compile", "show.py", "-q", "--scheduler", "tcp://127.0.0.1:9"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "cannot reach the Dask scheduler at 'tcp://127.0.0.1:9'" in err and "Traceback" not in err, err
    assert (show.parent / "out" / "plan.json").read_text(encoding="utf-8") == "the old plan"


def test_a_malformed_address_is_a_bad_command_line(
    show: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(show.parent)
    code = main(["compile", "show.py", "-q", "--scheduler", "no-port-here"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "cannot reach the Dask scheduler" in err and "Traceback" not in err, err


def test_without_dask_the_error_says_what_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # what an environment without it sees
    with pytest.raises(WorkersError, match=r"pip install 'ccr\[dask\]'"):
        Workers(scheduler="tcp://127.0.0.1:8786")


def test_a_worker_with_several_threads_counts_once_and_is_warned_about() -> None:
    """The fits hold the GIL: a two-thread worker fits one path at a time, so it is one job, and
    the user hears how to start the workers instead."""
    cluster = distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=2,
        processes=False,
        host="127.0.0.1",
        protocol="tcp://",
        dashboard_address="127.0.0.1:0",  # None means the default port, which the module's cluster holds
        worker_dashboard_address=None,
    )
    try:
        with pytest.warns(WorkersWarning, match=r"--nthreads 1 --nworkers N"):
            workers = Workers(scheduler=cluster.scheduler_address)
        with workers:
            assert workers.jobs == 1
            assert workers.map(_thread_names, list(range(8))) and not workers.local
    finally:
        cluster.close(timeout=10)


def test_one_thread_workers_are_not_warned_about(scheduler: str) -> None:
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", WorkersWarning)
        with Workers(scheduler=scheduler) as workers:
            assert workers.jobs == 1
