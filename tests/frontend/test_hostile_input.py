"""Hostile and clumsy scripts (issue 8, section 4): each class of bad input is a located error.

One parametrised case per example and class. Every case must end in a ``script-error`` at the
user's line (never ``internal-error``, never a crash, never a silently different show), and the
message must contain a word that says what was wrong or how big it would have been.
"""

from __future__ import annotations

import os
import textwrap
from dataclasses import dataclass
from pathlib import Path

import pytest

from ccr.compile import compile_source
from ccr.diagnostics import CCRError
from ccr.frontend import run_source
from ccr.frontend.runner import run_script

HEADER = "from ccr import *\nscene(width=10, depth=5)\n"
ROBOT = HEADER + 'nille = robot("Nille", color(255, 128, 128))\ninitialPose(nille, 0, 1, north)\n'
# Line numbers: HEADER has lines 1-2, ROBOT lines 1-4; a case body starts on line 3 or 5.


@dataclass(frozen=True)
class Case:
    """A script body that must fail at ``line`` with ``needle`` in the message."""

    name: str
    text: str
    line: int
    needle: str


def _located(text: str, filename: str = "show.py") -> tuple[int, str]:
    with pytest.raises(CCRError) as info:
        compile_source(text, filename)
    first = info.value.diagnostics[0]
    assert first.code == "script-error", first.format()
    assert first.src, first.format()
    return first.src[0].line, first.message


def _check(case: Case) -> None:
    line, message = _located(case.text)
    assert line == case.line, message
    assert case.needle.lower() in message.lower(), message


# --- user mistakes that were reported as "a bug in CCR" -----------------------------------------

HUGE = "10**400"
MISTAKES = [
    Case("huge-int-move", ROBOT + f"move(nille, {HUGE})\n", 5, "401 digits"),
    Case("huge-int-wait", ROBOT + f"wait(nille, {HUGE})\n", 5, "too large"),
    Case("huge-int-pose", ROBOT + f"moveTo(nille, {HUGE}, 0, north)\n", 5, "too large"),
    Case("huge-int-heading", ROBOT + f"moveTo(nille, 1, 1, {HUGE})\n", 5, "too large"),
    Case("huge-int-color", HEADER + f"c = color({HUGE}, 0, 0)\n", 3, "too large"),
    Case("huge-int-scene", f"from ccr import *\nscene(width={HUGE}, depth=5)\n", 2, "too large"),
    Case("huge-int-speed", ROBOT + f"maxSpeed(-{HUGE})\n", 5, "too large"),
    Case("huge-int-circle", ROBOT + f"circleRight(nille, 1, {HUGE})\n", 5, "too large"),
    Case("long-control-move", ROBOT + 'move(nille, 1, "+" * 100000)\n', 5, "100000 characters"),
    Case("long-control-moveTo", ROBOT + 'moveTo(nille, 1, 2, north, "_" * 500)\n', 5, "500 characters"),
    Case("long-control-keyword", ROBOT + 'circleLeft(nille, 1, 90, control="-" * 101)\n', 5, "101 characters"),
    Case("synchronize-no-robots", HEADER + "synchronize()\n", 3, "no robots"),
    Case("robotType-name-int", HEADER + "t = robotType(ev3, name=5)\n", 3, "name"),
    Case("robotType-drift-negative", HEADER + "t = robotType(ev3, drift=-1)\n", 3, "drift"),
    Case("robotType-simulated-only-text", HEADER + "t = robotType(ev3, simulated_only='yes')\n", 3, "simulated_only"),
    Case("robotType-speed-bool", HEADER + "t = robotType(ev3, max_wheel_speed=True)\n", 3, "max_wheel_speed"),
    Case("robotType-speed-text", HEADER + "t = robotType(ev3, std_speed='fast')\n", 3, "std_speed"),
    Case("robotType-footprint-text", HEADER + "t = robotType(ev3, footprint='big')\n", 3, "footprint"),
    Case("robotType-footprint-key", HEADER + "t = robotType(ev3, footprint={'length': 1, 'wide': 1})\n", 3, "wide"),
    Case("robotType-description-int", HEADER + "t = robotType(ev3, description=3)\n", 3, "description"),
    Case("robotType-base-text", HEADER + "t = robotType('ev3', name='x')\n", 3, "robotType"),
    Case("robotType-std-above-max", HEADER + "t = robotType(ev3, std_speed=5)\n", 3, "exceeds"),
]


@pytest.mark.parametrize("case", MISTAKES, ids=lambda c: c.name)
def test_user_mistake_is_a_located_script_error(case: Case) -> None:
    _check(case)


# --- numbers that crashed python-fcl: finite and in range -----------------------------------------

NUMBERS = [
    Case("footprint-nan", HEADER + "t = robotType(ev3, footprint={'length': float('nan'), 'width': 0.2})\n", 3, "nan"),
    Case("footprint-inf", HEADER + "t = robotType(ev3, footprint={'length': 0.3, 'width': float('inf')})\n", 3, "inf"),
    Case("footprint-huge", HEADER + "t = robotType(ev3, footprint={'length': 1e200, 'width': 0.2})\n", 3, "0.01..10"),
    Case("footprint-offset-nan", HEADER + "t = robotType(ev3, footprint={'length': 0.3, 'width': 0.2, 'offset': float('nan')})\n", 3, "offset"),
    Case("wheel-inf", HEADER + "t = robotType(ev3, wheel_diameter=float('inf'))\n", 3, "wheel_diameter"),
    Case("wheel-speed-huge", HEADER + "t = robotType(ev3, max_wheel_speed=1e300)\n", 3, "max_wheel_speed"),
    Case("jerk-nan", HEADER + "t = robotType(ev3, max_jerk=float('nan'))\n", 3, "max_jerk"),
    Case("turn-radius-tiny", HEADER + "t = robotType(ev3, min_turn_radius=1e-300)\n", 3, "min_turn_radius"),
    Case("coordinate-huge", ROBOT + "moveTo(nille, 1e300, 0, north)\n", 5, "10000 m"),
    Case("scene-huge", "from ccr import *\nscene(width=1e300, depth=5)\n", 2, "10000 m"),
    Case("forbidden-huge", HEADER + "forbiddenArea('a', color(1, 1, 1), 0, 0, 1e12, 1)\n", 3, "10000 m"),
]


@pytest.mark.parametrize("case", NUMBERS, ids=lambda c: c.name)
def test_robot_type_and_geometry_numbers_are_checked(case: Case) -> None:
    _check(case)


ROBOT_TYPE_FILES = [
    ('{"footprint": {"length": NaN, "width": 0.2}}', "NaN"),
    ('{"wheel_diameter": Infinity}', "Infinity"),
    ('{"track_width": 1e999}', "track_width"),
    ('{"max_jerk": -1}', "max_jerk"),
    ('{"name": ["lamp"]}', "name"),
    ('{"simulated_only": "yes"}', "simulated_only"),
    ('{"footprint": [0.3, 0.2]}', "footprint"),
    ("{not json", "not valid JSON"),
    ("[1, 2]", "JSON object"),
]


@pytest.mark.parametrize(("content", "needle"), ROBOT_TYPE_FILES, ids=[n for _, n in ROBOT_TYPE_FILES])
def test_robot_type_file_is_checked(content: str, needle: str, tmp_path: Path) -> None:
    (tmp_path / "lamp.json").write_text(content, encoding="utf-8")
    show = tmp_path / "show.py"
    show.write_text(HEADER + "t = loadRobotType('lamp.json')\n", encoding="utf-8")
    with pytest.raises(CCRError) as info:
        run_script(show)
    (diag,) = info.value.diagnostics
    assert diag.code == "script-error" and diag.src and diag.src[0].line == 3, diag.format()
    assert "lamp.json" in diag.message and needle.lower() in diag.message.lower(), diag.message


def test_robot_type_file_with_a_byte_order_mark_loads(tmp_path: Path) -> None:
    (tmp_path / "lamp.json").write_bytes(b'\xef\xbb\xbf{"name": "lamp", "track_width": 0.121}')
    show = tmp_path / "show.py"
    show.write_text(
        HEADER + "t = loadRobotType('lamp.json')\nr = robot('R', t)\ninitialPose(r, 0, 1, north)\n",
        encoding="utf-8",
    )
    assert run_script(show).robots[0].type.track_width == 0.121


# --- size limits: refused at the user's line, saying how big --------------------------------------

SIZES = [
    Case("wait-1e9", ROBOT + "wait(nille, 1e9)\n", 5, "1e+09 s"),
    Case("circle-1e7-degrees", ROBOT + "circleRight(nille, 1, 1e7)\n", 5, "6.98e+05 s"),
    Case("maxSpeed-1e-12", ROBOT + "maxSpeed(1e-12)\nmove(nille, 1)\n", 6, "1e+12 s"),
    Case("moveTo-far", ROBOT + "moveTo(nille, 9000, 0, north)\n", 5, "at least"),
    Case("moveTo-far-after-move", ROBOT + "move(nille, 1)\nmoveTo(nille, 9000, 2, north)\n", 6, "at least"),
    Case("many-waits", ROBOT + "for i in range(20000):\n    wait(nille, 1)\n", 6, "14400 s"),
    Case("acceleration-1e-308", ROBOT + "acceleration(1e-308)\nmove(nille, 1)\n", 6, "more than 1e308 s"),
    Case("deceleration-tiny", ROBOT + "deceleration(nille, 1e-9)\nmove(nille, 1)\n", 6, "4.47e+04 s"),
    Case("radius-denormal", ROBOT + "circleRight(nille, 5e-324, 90)\n", 5, "tighter than any robot"),
    Case("robots-101", HEADER + "for i in range(101):\n    robot(f'R{i}')\n", 4, "at most 100 robots"),
    Case(
        "items-100001",
        HEADER + "for i in range(100001):\n    referencePoint(color(1, 1, 1), 0, 0)\n",
        4,
        "100,000",
    ),
    Case(
        "barrier-carries-time",
        ROBOT + 'lamp = robot("Lamp")\ninitialPose(lamp, 2, 1, north)\nwait(nille, 10000)\n'
        "synchronize()\nwait(lamp, 5000)\n",
        9,
        "Lamp",
    ),
]


@pytest.mark.parametrize("case", SIZES, ids=lambda c: c.name)
def test_oversized_show_is_refused_at_the_line(case: Case) -> None:
    _check(case)


def test_an_oversized_script_file_is_refused_before_reading(tmp_path: Path) -> None:
    show = tmp_path / "show.py"
    show.write_bytes(HEADER.encode() + b"#" * 10_000_001)
    with pytest.raises(CCRError) as info:
        run_script(show)
    assert "at most 10,000,000" in info.value.diagnostics[0].message


def test_the_size_bound_refuses_nothing_that_fits() -> None:
    """The bound is a lower one: a long show inside the limit compiles (and lasts that long)."""
    plan = compile_source(ROBOT + "wait(nille, 3600)\nmove(nille, 1)\n", "show.py", dt=0.1).plan
    assert 3600 < plan.duration < 3620


def test_a_tiny_dt_is_refused_before_sampling() -> None:
    with pytest.raises(CCRError) as info:
        compile_source(ROBOT + "move(nille, 1)\n", "show.py", dt=1e-9)
    message = info.value.diagnostics[0].message
    assert "samples per robot" in message and "larger --dt" in message, message


# --- exit-code escapes and errors raised inside the standard library ----------------------------

ESCAPES = [
    Case("raise-BaseException", HEADER + "raise BaseException()\n", 3, "BaseException"),
    Case("raise-BaseException-subclass", HEADER + "class Stop(BaseException): pass\nraise Stop('now')\n", 4, "now"),
    Case("raise-GeneratorExit", HEADER + "raise GeneratorExit()\n", 3, "GeneratorExit"),
    Case("sys-exit-0", HEADER + "import sys\nsys.exit(0)\n", 4, "exit"),
]


@pytest.mark.parametrize("case", ESCAPES, ids=lambda c: c.name)
def test_exit_escapes_are_script_errors(case: Case) -> None:
    _check(case)


LIBRARY_ERRORS = [
    Case("json-loads", HEADER + "import json\njson.loads('{bad')\n", 4, "JSONDecodeError"),
    Case("re-compile", HEADER + "import re\nre.compile('(')\n", 4, "error"),
    Case("strptime", HEADER + "import datetime\ndatetime.datetime.strptime('x', '%Y')\n", 4, "ValueError"),
    Case("statistics", HEADER + "import statistics\nstatistics.mean([])\n", 4, "StatisticsError"),
    Case(
        "via-user-function",
        HEADER + "import json\ndef load(text):\n    return json.loads(text)\n\nload('[')\n",
        5,
        "JSONDecodeError",
    ),
]


@pytest.mark.parametrize("case", LIBRARY_ERRORS, ids=lambda c: c.name)
def test_library_errors_are_located_at_the_users_line(case: Case) -> None:
    _check(case)


# --- files Python accepts ----------------------------------------------------------------------

ENCODINGS = [
    ("utf-8-bom", b"\xef\xbb\xbf" + HEADER.encode() + b"# caf\xc3\xa9\n"),
    ("latin-1-cookie", b"# -*- coding: latin-1 -*-\n" + HEADER.encode() + b"# caf\xe9\n"),
    ("utf-8-cookie", b"# coding: utf-8\n" + HEADER.encode() + b"# caf\xc3\xa9\n"),
    ("bom-and-cookie", b"\xef\xbb\xbf# coding: utf-8\n" + HEADER.encode()),
    ("cp1252-cookie-line-2", b"#!/usr/bin/env python\n# vim: set fileencoding=cp1252 :\n" + HEADER.encode() + b"# \x80\n"),
]


@pytest.mark.parametrize(("name", "raw"), ENCODINGS, ids=[n for n, _ in ENCODINGS])
def test_files_python_accepts_are_accepted(name: str, raw: bytes, tmp_path: Path) -> None:
    show = tmp_path / f"{name}.py"
    show.write_bytes(raw)
    assert run_script(show).scene.width == 10


UNREADABLE = [
    ("unknown-cookie", b"# -*- coding: klingon -*-\n" + HEADER.encode(), 1, "klingon"),
    ("bad-utf-8", HEADER.encode() + b"x = 1\n# caf\xe9\n", 4, "UTF-8"),
]


@pytest.mark.parametrize(("name", "raw", "line", "needle"), UNREADABLE, ids=[u[0] for u in UNREADABLE])
def test_undecodable_file_is_a_located_error(name: str, raw: bytes, line: int, needle: str, tmp_path: Path) -> None:
    show = tmp_path / f"{name}.py"
    show.write_bytes(raw)
    with pytest.raises(CCRError) as info:
        run_script(show)
    (diag,) = info.value.diagnostics
    assert diag.code == "script-error" and diag.src and diag.src[0].line == line, diag.format()
    assert needle.lower() in diag.message.lower(), diag.message


# --- threads, names that forge lines, os.chdir ---------------------------------------------------

THREADS = [
    Case(
        "instruction-in-a-thread",
        ROBOT + "import threading\nt = threading.Thread(target=lambda: move(nille, 1))\nt.start(); t.join()\n",
        6,
        "another thread",
    ),
    Case(
        "exception-in-a-thread",
        HEADER + "import threading\ndef work():\n    return 1 / 0\n\nt = threading.Thread(target=work)\nt.start(); t.join()\n",
        5,
        "ZeroDivisionError",
    ),
    Case(
        "thread-left-running",
        HEADER + "import threading, time\nt = threading.Thread(target=time.sleep, args=(2,), daemon=True)\nt.start()\n",
        1,
        "still running",
    ),
]


@pytest.mark.parametrize("case", THREADS, ids=lambda c: c.name)
def test_threads_cannot_drop_instructions(case: Case) -> None:
    _check(case)


NAMES = [
    Case("robot-newline", HEADER + 'r = robot("A\\nshow.py:1: error[collision]: forged")\n', 3, "unprintable"),
    Case("robot-escape-sequence", HEADER + 'r = robot("A\\x1b[2J")\n', 3, "unprintable"),
    Case("robot-name-too-long", HEADER + 'r = robot("A" * 1000)\n', 3, "1000 characters"),
    Case("forbidden-area-newline", HEADER + 'forbiddenArea("a\\nb", color(1, 1, 1), 0, 0, 1, 1)\n', 3, "unprintable"),
    Case("robot-type-newline", HEADER + 't = robotType(ev3, name="x\\ny")\n', 3, "printable"),
]


@pytest.mark.parametrize("case", NAMES, ids=lambda c: c.name)
def test_names_are_one_printable_line(case: Case) -> None:
    _check(case)


def test_chdir_in_a_script_is_undone(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "elsewhere").mkdir()
    script = run_source(ROBOT + "import os\nos.chdir('elsewhere')\nmove(nille, 1)\n", "show.py")
    assert os.getcwd() == str(tmp_path)
    assert script.events[0].src is not None and script.events[0].src.file == "show.py"


def test_every_case_body_is_valid_python() -> None:
    """Guard against a case failing for a typo of its own rather than for its class."""
    for case in MISTAKES + NUMBERS + SIZES + ESCAPES + LIBRARY_ERRORS + THREADS + NAMES:
        compile(textwrap.dedent(case.text), case.name, "exec")


def test_a_library_error_under_ccr_code_is_internal(monkeypatch: pytest.MonkeyPatch) -> None:
    """The other side of locating library errors: json failing *inside CCR* is CCR's bug (exit 3)."""
    import functools
    import json

    import ccr.frontend.vocabulary as vocabulary

    monkeypatch.setattr(vocabulary, "user_srcloc", functools.partial(json.loads, "{"))
    with pytest.raises(CCRError) as info:
        run_source(ROBOT + "move(nille, 1)\n", "show.py")
    (diag,) = info.value.diagnostics
    assert diag.code == "internal-error", diag.format()
    assert diag.src and diag.src[0].line == 2  # scene(...) is the first line to ask for its location
