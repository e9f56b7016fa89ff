"""Building the show for the page: the files a script reads are watched, and edits to them count."""

from __future__ import annotations

import json
import os
import sys
import textwrap
from pathlib import Path

import pytest

from ccr.compile import compile_file, plan_of
from ccr.targets.web.command import Watcher
from ccr.targets.web.server import ViewState
from ccr.targets.web.show import ShowSource

SCRIPT = textwrap.dedent(
    """\
    from ccr import *
    import steps_helper
    scene(width=6, depth=4)
    nille = robot("Nille", color(255, 128, 128))
    initialPose(nille, 0, 1, north)
    with open("distance.txt") as f:
        d = float(f.read())
    move(nille, d)
    steps_helper.turn(nille)
    """
)
HELPER = "from ccr import *\n\ndef turn(rob):\n    circleRight(rob, 0.5, {angle})\n"


@pytest.fixture
def show(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.chdir(tmp_path)  # the script opens its data file relative to where ccr runs
    (tmp_path / "show.py").write_text(SCRIPT)
    (tmp_path / "steps_helper.py").write_text(HELPER.format(angle=90))
    (tmp_path / "distance.txt").write_text("1.0")
    return tmp_path / "show.py"


def _end_heading(source: ShowSource) -> float:
    build = source.build()
    assert build.page is not None, build.errors
    (robot,) = build.page.meta["robots"]
    return float(robot["segments"][-1]["t_end"])


def test_watches_the_script_its_modules_and_its_data(show: Path) -> None:
    build = ShowSource(show, plan_of, verify=False).build()
    assert build.errors == ()
    names = {p.name for p in build.watched}
    assert names == {"show.py", "steps_helper.py", "distance.txt"}
    assert build.watched[0] == show.resolve()
    assert "steps_helper" not in sys.modules  # the next build imports the edited helper afresh


def test_an_edited_helper_reaches_the_next_build(show: Path) -> None:
    source = ShowSource(show, plan_of, verify=False)
    quarter = _end_heading(source)
    (show.parent / "steps_helper.py").write_text(HELPER.format(angle=270))
    three_quarters = _end_heading(source)
    assert three_quarters > quarter + 1.0  # three times the arc takes clearly longer


def test_a_script_error_is_located_and_keeps_the_watch_list(show: Path) -> None:
    (show.parent / "steps_helper.py").write_text("def turn(rob):\n    circleRight(rob, 0.5, 90\n")
    build = ShowSource(show, plan_of, verify=False).build()
    assert build.page is None
    (diag,) = build.errors
    # Located at the import in show.py; the message names the helper's own line.
    assert diag.code == "script-error" and diag.src[0].line == 2
    assert "steps_helper.py" in diag.message
    assert {p.name for p in build.watched} >= {"show.py", "steps_helper.py"}


def test_plan_files_are_shown_as_they_are(tmp_path: Path) -> None:
    root = Path(__file__).resolve().parents[3]
    plan = compile_file(root / "examples" / "three_robots.py").plan
    path = tmp_path / "plan.json"
    path.write_text(plan.dumps())
    build = ShowSource(path, plan_of, verify=False).build()
    assert build.page is not None and build.watched == (path.resolve(),)
    assert build.page.meta["duration"] == json.loads(plan.dumps())["duration"]


@pytest.mark.parametrize(("text", "words"), [("{", "not JSON"), ('{"format": "x"}', "format")])
def test_bad_plan_files_are_errors_naming_the_file(tmp_path: Path, text: str, words: str) -> None:
    path = tmp_path / "plan.json"
    path.write_text(text)
    build = ShowSource(path, plan_of).build()
    assert build.page is None
    assert words in build.errors[0].message and "plan.json" in build.errors[0].message


def test_watcher_rebuilds_on_change_only(show: Path) -> None:
    state = ViewState("show.py")
    watcher = Watcher(ShowSource(show, plan_of, verify=False), state)
    watcher.rebuild()
    assert state.version == 1 and not watcher.changed()
    data = show.parent / "distance.txt"
    data.write_text("1.5")
    os.utime(data, ns=(data.stat().st_atime_ns, data.stat().st_mtime_ns + 1_000_000))
    assert watcher.changed()
    watcher.rebuild()
    assert state.version == 2 and not watcher.changed()
    show.write_text(SCRIPT.replace("move(nille, d)", "move(nille, d)\nmove(nille, undefined_name)"))
    assert watcher.changed()
    watcher.rebuild()
    assert state.version == 2  # the last good plan stays
    (error,) = state.status()["errors"]
    assert "show.py:9" in error["text"] and "undefined_name" in error["text"]
