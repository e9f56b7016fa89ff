"""Running scripts: every kind of bad input is a located ScriptError, never a CCR traceback."""

from __future__ import annotations

import textwrap

import pytest

from ccr.diagnostics import CCRError, ScriptError
from ccr.frontend import run_source
from ccr.ir import Instruction

HEADER = "from ccr import *\nscene(width=10, depth=5)\n"


def located_error(body: str, header: str = HEADER) -> tuple[int, str]:
    """Run a script expected to fail; return (line, message) of its single diagnostic."""
    with pytest.raises(CCRError) as info:
        run_source(header + textwrap.dedent(body), "show.py")
    (diag,) = info.value.diagnostics
    assert diag.src, f"diagnostic without location: {diag.format()}"
    assert diag.src[0].file == "show.py"
    assert diag.code == "script-error", diag.format()
    return diag.src[0].line, diag.message


def test_valid_script_records_everything() -> None:
    script = run_source(
        HEADER
        + textwrap.dedent(
            """
            nille = robot("Nille", color(255, 128, 128))
            initialPose(nille, hsw/2, 0, north)
            moveTo(nille, hsw/2, 3, north)
            synchronize()
            """
        ),
        "show.py",
    )
    assert [r.name for r in script.robots] == ["Nille"]
    assert script.robots[0].initial_pose.x == 2.5
    assert len(script.events) == 2
    assert script.events[0].src is not None and script.events[0].src.line == 6


def test_exception_raised_by_the_script() -> None:
    line, message = located_error("x = 1\ny = 1 / 0\n")
    assert line == 4
    assert "ZeroDivisionError" in message


def test_move_before_initial_pose() -> None:
    line, message = located_error('nille = robot("Nille", color(1, 2, 3))\nmove(nille, 1)\n')
    assert line == 4
    assert "initialPose" in message


def test_second_initial_pose_after_moves() -> None:
    line, message = located_error(
        'n = robot("Nille", color(1, 2, 3))\ninitialPose(n, 0, 1, north)\nmove(n, 1)\ninitialPose(n, 0, 2, north)\n'
    )
    assert line == 6
    assert "already moved" in message


def test_misspelled_name_suggests_closest() -> None:
    line, message = located_error('n = robot("Nille", color(1, 2, 3))\ninitialPose(n, 0, 1, north)\nmoveTo(n, 0, 2, nroth)\n')
    assert line == 5
    assert "'north'" in message


def test_misspelled_instruction_suggests_closest() -> None:
    _, message = located_error('n = robot("Nille", color(1, 2, 3))\ninitialPose(n, 0, 1, north)\nmovTo(n, 0, 2, north)\n')
    assert "'moveTo'" in message


def test_unit_before_scene() -> None:
    line, message = located_error("x = hsw / 2\n", header="from ccr import *\n")
    assert line == 2
    assert "hsw" in message and "scene(" in message


@pytest.mark.parametrize("bad", ["float('nan')", "float('inf')", "-float('inf')"])
def test_nan_and_infinite(bad: str) -> None:
    line, message = located_error(f'n = robot("Nille", color(1, 2, 3))\ninitialPose(n, 0, 1, north)\nmove(n, {bad})\n')
    assert line == 5
    assert "finite" in message


@pytest.mark.parametrize("radius", ["0", "-1"])
def test_zero_or_negative_radius(radius: str) -> None:
    line, message = located_error(f'n = robot("Nille", color(1, 2, 3))\ninitialPose(n, 0, 1, north)\ncircleRight(n, {radius}, 90)\n')
    assert line == 5
    assert "radius must be positive" in message


def test_wrong_argument_count_and_type() -> None:
    line, message = located_error('n = robot("Nille", color(1, 2, 3))\ninitialPose(n, 0, 1, north)\nmoveTo(n, 1)\n')
    assert line == 5 and "needs a pose" in message
    line, message = located_error('n = robot("Nille", color(1, 2, 3))\ninitialPose(n, 0, 1, north)\nmove(n, "far")\n')
    assert line == 5 and "must be a number" in message
    line, message = located_error('n = robot("Nille", color(1, 2, 3))\ninitialPose(n, 0, 1, north)\nmove("Nille", 1)\n')
    assert line == 5 and "must be a robot" in message
    line, message = located_error('n = robot("Nille", color(1, 2, 3))\ninitialPose(n, 0, 1, north)\nwait(n, 1, 2)\n')
    assert line == 5 and "wait takes" in message


def test_empty_script() -> None:
    with pytest.raises(ScriptError) as info:
        run_source("# nothing here\n\n", "show.py")
    assert "empty" in info.value.plain_message


def test_missing_scene() -> None:
    with pytest.raises(ScriptError) as info:
        run_source("from ccr import *\nx = 1\n", "show.py")
    assert "scene" in info.value.plain_message


def test_robot_never_placed_is_reported_at_its_creation() -> None:
    line, message = located_error('n = robot("Nille", color(1, 2, 3))\n')
    assert line == 3
    assert "never placed" in message


def test_syntax_error_is_located() -> None:
    line, message = located_error("move(n, 1\n")
    assert line >= 3
    assert "syntax" in message


def test_error_inside_user_function_names_the_inner_line() -> None:
    line, _ = located_error(
        'n = robot("Nille", color(1, 2, 3))\ninitialPose(n, 0, 1, north)\n'
        "def steps(rob):\n    move(rob, -1)\n\nsteps(n)\n"
    )
    assert line == 6


def test_builtin_max_still_works() -> None:
    script = run_source(HEADER + 'n = robot("N", color(1,2,3))\ninitialPose(n, max(1, 2), 1, north)\nmaxSpeed(max)\nmove(n, 1)\n')
    assert script.robots[0].initial_pose.x == 2
    (instr,) = script.events
    assert isinstance(instr, Instruction)
    assert instr.speed.max_speed == pytest.approx(script.robots[0].type.max_speed)


def test_recordings_do_not_leak_between_runs() -> None:
    first = run_source(HEADER + 'n = robot("N", color(1,2,3))\ninitialPose(n, 0, 1, north)\n')
    second = run_source(HEADER + 'm2 = robot("M", color(1,2,3))\ninitialPose(m2, 0, 1, north)\n')
    assert [r.name for r in first.robots] == ["N"]
    assert [r.name for r in second.robots] == ["M"]


def test_instruction_outside_a_recording() -> None:
    import ccr

    with pytest.raises(ScriptError) as info:
        ccr.scene(width=1, depth=1)
    assert "ccr compile" in info.value.plain_message
