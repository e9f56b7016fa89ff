"""Recompiling after a small change re-fits only the moves that changed (issue 3)."""

from __future__ import annotations

from pathlib import Path

from ccr.compile import compile_script
from ccr.frontend import run_source
from ccr.optimize.cache import PathCache

SHOW = """from ccr import *
scene(width=10, depth=5)
a = robot("A", color(1, 2, 3))
b = robot("B", color(3, 2, 1))
initialPose(a, -3, 1, north)
initialPose(b, 3, 1, north)
moveTo(a, -2, 3, east)
moveTo(b, 2, 3, west)
synchronize()
moveTo(a, -1, 2, south)
moveTo(b, {last_x}, 2, south)
"""


def test_only_the_changed_move_is_refitted(tmp_path: Path) -> None:
    first = PathCache(tmp_path)
    compile_script(run_source(SHOW.format(last_x=1.0), "show.py"), cache=first)
    assert first.misses == 4 and first.hits == 0
    second = PathCache(tmp_path)
    compile_script(run_source(SHOW.format(last_x=1.5), "show.py"), cache=second)
    assert (second.hits, second.misses) == (3, 1)


def test_unchanged_show_fits_nothing(tmp_path: Path) -> None:
    compile_script(run_source(SHOW.format(last_x=1.0), "show.py"), cache=PathCache(tmp_path))
    again = PathCache(tmp_path)
    compile_script(run_source(SHOW.format(last_x=1.0), "show.py"), cache=again)
    assert (again.hits, again.misses) == (4, 0)
