"""Fitting in parallel (issue 13): ``--jobs N`` and ``--scheduler`` give the plan ``--jobs 1`` gives,
byte for byte, and the work really runs in other processes.

The show chains fitted moves with ``=`` on both sides, so a fit's start curvature is the end
curvature of the fit before it: those must wait for the wave before theirs, and a wrong order
would give another plan.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from ccr.compile import compile_file, compile_script
from ccr.frontend import run_source
from ccr.optimize import PathCache, Workers, optimize
from ccr.optimize.parallel import MIN_PARALLEL, guided_batches
from ccr.timeline import lower

#: Two robots; each a chain of fitted moves joined by ``=`` (waves of one fit each), one move
#: repeated at another place (the same relative fit, made once), and loose moves around them.
SHOW = """from ccr import *
scene(width=10, depth=5)
a = robot("A", color(1, 2, 3))
b = robot("B", color(3, 2, 1))
initialPose(a, -3, 1, north)
initialPose(b, 2, 1, north)
moveTo(a, -3, 2.2, north, "=")
moveTo(a, -2.2, 3.2, east, "==")
moveTo(a, -1.4, 2.4, south, "=")
circleRight(a, 0.5, 90, "=")
moveTo(a, -3, 1.5, west)
moveTo(b, 3, 2, east)
moveTo(b, 4, 3, east)
moveTo(b, 3, 3.5, west, "=")
move(b, 0.4, "=")
moveToBacking(b, 2, 2, north)
synchronize()
moveTo(a, -2, 2, east, smart)
moveTo(b, 3, 3, south, smart)
"""


@pytest.fixture(scope="module")
def show(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("parallel") / "show.py"
    path.write_text(SHOW, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def serial_plan(show: Path) -> str:
    return compile_file(show, jobs=1).plan.dumps()


def test_the_show_has_chained_fits_and_enough_of_them(show: Path) -> None:
    """The show exercises what the test claims: pinned starts and more fits than MIN_PARALLEL."""
    timeline = lower(run_source(SHOW, str(show)))
    moves = [s for segs in timeline.segments.values() for s in segs if s.kind.startswith("moveTo")]
    assert len(moves) > MIN_PARALLEL
    chained = [s for s in moves if s.control.start == "carry"]
    assert len(chained) >= 2


def test_two_processes_give_the_same_plan(show: Path, serial_plan: str) -> None:
    assert compile_file(show, jobs=2).plan.dumps() == serial_plan


def test_more_processes_than_fits_give_the_same_plan(show: Path, serial_plan: str) -> None:
    assert compile_file(show, jobs=5).plan.dumps() == serial_plan


def test_a_warm_parallel_compile_gives_the_same_plan(show: Path, serial_plan: str, tmp_path: Path) -> None:
    """Cache hits and fresh fits mix: the first compile fills the cache for half the moves."""
    script = run_source(SHOW, str(show))
    first = PathCache(tmp_path)
    with Workers(2) as workers:
        assert compile_script(script, cache=first, workers=workers).plan.dumps() == serial_plan
    assert first.hits == 0 and first.misses > MIN_PARALLEL
    again = PathCache(tmp_path)
    with Workers(2) as workers:
        assert compile_script(script, cache=again, workers=workers).plan.dumps() == serial_plan
    assert (again.hits, again.misses) == (first.misses, 0)


def test_identical_relative_fits_of_one_wave_are_made_once(tmp_path: Path) -> None:
    """Two robots make the same move at different places: one fit, stored once."""
    text = """from ccr import *
scene(width=10, depth=5)
a = robot("A", color(1, 2, 3))
b = robot("B", color(3, 2, 1))
initialPose(a, -3, 1, north)
initialPose(b, 2, 1, north)
moveTo(a, -2, 2, east)
moveTo(b, 3, 2, east)
"""
    cache = PathCache(tmp_path)
    plan = compile_script(run_source(text, "twins.py"), cache=cache).plan
    assert (cache.hits, cache.misses) == (0, 1)
    assert len([p for p in tmp_path.rglob("*.json") if p.parent.name != "profiles"]) == 1
    ends = [rp.segments[-1].segment.end_pose for rp in plan.robots]
    assert [(e.x, e.y) for e in ends] == [(-2, 2), (3, 2)]


def _pids(items: Sequence[int]) -> list[int]:
    return [os.getpid() for _ in items]


def test_the_pool_runs_the_units_in_other_processes() -> None:
    with Workers(2) as workers:
        pids = workers.map(_pids, list(range(4 * MIN_PARALLEL)))
    assert len(pids) == 4 * MIN_PARALLEL
    assert os.getpid() not in pids


def test_a_small_batch_runs_here_without_starting_a_pool() -> None:
    with Workers(2) as workers:
        assert workers.map(_pids, list(range(MIN_PARALLEL - 1))) == [os.getpid()] * (MIN_PARALLEL - 1)
        assert workers._pool is None


def _squares(items: Sequence[int]) -> list[int]:
    return [i * i for i in items]


def test_map_keeps_the_order_and_reports_every_item() -> None:
    seen: list[int] = []
    with Workers(3) as workers:
        got = workers.map(_squares, list(range(100)), on_done=seen.append)
    assert got == [i * i for i in range(100)]
    assert sum(seen) == 100 and len(seen) > 1


def test_jobs_below_one_is_refused() -> None:
    with pytest.raises(ValueError, match="at least 1"):
        Workers(0)


def test_optimize_with_and_without_workers_agree(show: Path) -> None:
    timeline = lower(run_source(SHOW, str(show)))
    alone = optimize(timeline)
    with Workers(2) as workers:
        pooled = optimize(timeline, workers=workers)
    assert alone == pooled


class _Recording(Workers):
    """Workers that note the size of every batch of fits they are given."""

    def __init__(self) -> None:
        super().__init__(1)
        self.waves: list[int] = []

    def map(self, function, items, on_done=None):  # type: ignore[no-untyped-def]
        if function.__name__ == "fit_batch":
            self.waves.append(len(items))
        return super().map(function, items, on_done)


def test_a_chain_of_joined_fits_takes_one_wave_per_link(show: Path) -> None:
    """A's three moveTos joined by ``=`` need three waves (each starts where the one before
    ends); every other fit, B's included, goes into the first wave."""
    timeline = lower(run_source(SHOW, str(show)))
    workers = _Recording()
    optimize(timeline, workers=workers)
    fits = sum(1 for segs in timeline.segments.values() for s in segs if s.kind.startswith("moveTo"))
    assert workers.waves == [fits - 2, 1, 1]


def test_ccr_compile_jobs_2_writes_the_plan_jobs_1_writes(
    show: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from ccr.cli import main

    monkeypatch.chdir(show.parent)
    assert main(["compile", "show.py", "-q", "--jobs", "1", "--out", "one", "--no-cache"]) == 0
    assert main(["compile", "show.py", "-q", "--jobs", "2", "--out", "two", "--no-cache"]) == 0
    assert (show.parent / "two" / "plan.json").read_bytes() == (show.parent / "one" / "plan.json").read_bytes()
    assert "Traceback" not in capsys.readouterr().err


@pytest.mark.parametrize("value", ["0", "-3", "two", "1.5"])
def test_a_bad_jobs_value_is_a_bad_command_line(value: str, capsys: pytest.CaptureFixture[str]) -> None:
    from ccr.cli import main

    with pytest.raises(SystemExit) as stop:
        main(["compile", "show.py", "--jobs", value])
    assert stop.value.code == 2
    assert "--jobs" in capsys.readouterr().err


def _entries(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*.json"))}


def test_pool_workers_write_the_cache_the_serial_compile_writes(show: Path, tmp_path: Path) -> None:
    """Local workers store their own fits and profile chains: the same entries, byte for byte."""
    compile_file(show, cache_dir=tmp_path / "one", jobs=1)
    compile_file(show, cache_dir=tmp_path / "two", jobs=2)
    one = _entries(tmp_path / "one")
    assert any(name.startswith("profiles") for name in one) and len(one) > MIN_PARALLEL
    assert _entries(tmp_path / "two") == one


@given(st.integers(0, 5000), st.integers(1, 64))
def test_guided_batches_cover_the_items_in_order_and_shrink(count: int, jobs: int) -> None:
    bounds = guided_batches(count, jobs)
    assert [start for start, _ in bounds] == [0, *(end for _, end in bounds)][: len(bounds)]
    assert (bounds[-1][1] if bounds else 0) == count
    sizes = [end - start for start, end in bounds]
    assert all(size >= 1 for size in sizes)
    assert sizes == sorted(sizes, reverse=True)
    # The first batch leaves work for the others; the number of hand-overs grows like log(count).
    assert not sizes or sizes[0] <= max(1, math.ceil(count / (3 * jobs)))
    assert len(sizes) <= 3 * jobs * (math.log(count + 1) + 1)
