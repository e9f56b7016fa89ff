"""``ccr compile`` end to end: exit codes, located diagnostics, the report, and no partial output.

Each case runs twice: in-process through ``ccr.cli.main`` (fast, and what library users get) and
as ``python -m ccr.cli`` in a subprocess (what a technician types, including interpreter start-up
and the real stderr, where a stray traceback would show).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from ccr.cli import main

ROOT = Path(__file__).resolve().parents[1]
HEADER = "from ccr import *\nscene(width=10, depth=5)\n"

GOOD = HEADER + textwrap.dedent(
    """\
    nille = robot("Nille", color(255, 128, 128))
    initialPose(nille, 0, 1, north)
    maxSpeed(5)
    move(nille, 1)
    circleRight(nille, 0.5, 90)
    wait(nille, 0.5)
    """
)
GOOD_WARNING_LINE = 5  # maxSpeed(5) is above the EV3's top speed: a located `limit` warning


@dataclass(frozen=True)
class Bad:
    """A script that must be refused with exit 2 and an error at ``line`` (None: no line)."""

    name: str
    text: str | None  # None: the script file does not exist
    line: int | None
    needle: str  # a word the message must contain
    code: str = "script-error"  # DESIGN.md: a curvature the robot cannot drive is a `limit` error


BAD = [
    Bad(
        "misspelled-name",
        HEADER + 'nille = robot("Nille", color(255, 128, 128))\ninitialPose(nile, 0, 1, north)\n',
        4,
        "nille",
    ),
    Bad(
        "move-before-initialPose",
        HEADER + 'nille = robot("Nille", color(255, 128, 128))\nmove(nille, 1)\n',
        4,
        "initialPose",
    ),
    Bad("empty-file", "", 1, "empty"),
    Bad("missing-file", None, None, "show.py"),
    Bad(
        "syntax-error",
        HEADER + 'nille = robot("Nille", color(255, 128, 128))\nmove(nille 1)\n',
        4,
        "syntax",
    ),
    Bad(
        "nan",
        HEADER + 'nille = robot("Nille", color(255, 128, 128))\ninitialPose(nille, 0, 1, north)\n'
        'move(nille, float("nan"))\n',
        5,
        "nan",
    ),
    Bad(
        "second-initialPose",
        HEADER + 'nille = robot("Nille", color(255, 128, 128))\ninitialPose(nille, 0, 1, north)\n'
        "move(nille, 1)\ninitialPose(nille, 1, 1, north)\n",
        6,
        "initialPose",
    ),
    Bad(
        "unit-before-scene",
        "from ccr import *\nx = hsw / 2\nscene(width=10, depth=5)\n",
        2,
        "scene",
    ),
    Bad(
        "script-raises",
        HEADER + "def helper(n):\n    return 1 / n\n\nhelper(0)\n",
        4,
        "ZeroDivisionError",
    ),
    Bad(
        "circle-tighter-than-the-robot",
        HEADER + 'nille = robot("Nille", color(255, 128, 128))\ninitialPose(nille, 0, 1, north)\n'
        "circleRight(nille, 0.05, 90)\n",
        5,
        "radius",
        "limit",
    ),
]

REPORT_KEYS = {"severity", "code", "message", "robots", "t_start", "t_end", "src"}


def _write(tmp: Path, text: str | None) -> None:
    if text is not None:
        (tmp / "show.py").write_text(text, encoding="utf-8")


def _run_main(capsys: pytest.CaptureFixture[str], *extra: str) -> tuple[int, str, str]:
    code = main(["compile", "show.py", "--out", "out", "-q", *extra])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _run_subprocess(tmp: Path, *extra: str) -> tuple[int, str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    env.pop("CCR_DEBUG", None)  # a debug trace would defeat the "no traceback" check
    proc = subprocess.run(
        [sys.executable, "-m", "ccr.cli", "compile", "show.py", "--out", "out", "-q", *extra],
        cwd=tmp,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    return proc.returncode, proc.stdout, proc.stderr


def _check_report_shape(report: dict[str, Any]) -> list[dict[str, Any]]:
    diagnostics = report["diagnostics"]
    assert isinstance(diagnostics, list)
    for diag in diagnostics:
        assert set(diag) == REPORT_KEYS, diag
        assert diag["severity"] in ("error", "warning")
        assert isinstance(diag["code"], str) and diag["code"]
        assert isinstance(diag["message"], str) and diag["message"]
        assert isinstance(diag["robots"], list)
        assert diag["t_start"] is None or isinstance(diag["t_start"], (int, float))
        assert diag["t_end"] is None or isinstance(diag["t_end"], (int, float))
        assert isinstance(diag["src"], list)
        for loc in diag["src"]:
            assert set(loc) == {"file", "line"}, loc
            assert isinstance(loc["file"], str) and isinstance(loc["line"], int)
    return diagnostics


def _no_output(out: Path) -> None:
    """Nothing a target could mistake for a plan: no plan.json and no half-written temp files."""
    assert not (out / "plan.json").exists()
    if out.exists():
        leftovers = [p.name for p in out.iterdir() if p.name != ".ccr-cache"]
        assert not leftovers, leftovers


# --- good input ---------------------------------------------------------------------------------


@pytest.mark.parametrize("how", ["main", "subprocess"])
def test_good_script_writes_plan_and_report(
    how: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    _write(tmp_path, GOOD)
    extra = ("--report", "report.json")
    code, _, err = _run_main(capsys, *extra) if how == "main" else _run_subprocess(tmp_path, *extra)
    assert code == 0, err
    assert "Traceback" not in err
    plan = json.loads((tmp_path / "out" / "plan.json").read_text(encoding="utf-8"))
    assert plan["format"] == "ccr-plan"
    assert [r["name"] for r in plan["robots"]] == ["Nille"]
    assert [s["kind"] for s in plan["robots"][0]["segments"]] == ["move", "circleRight", "wait"]
    diagnostics = _check_report_shape(json.loads((tmp_path / "report.json").read_text(encoding="utf-8")))
    limits = [d for d in diagnostics if d["code"] == "limit"]
    assert limits, diagnostics
    assert limits[0]["severity"] == "warning"
    assert limits[0]["src"][0] == {"file": "show.py", "line": GOOD_WARNING_LINE}
    # Warnings are printed compiler-style and do not change the exit code.
    assert f"show.py:{GOOD_WARNING_LINE}: warning[limit]:" in err


def test_example_compiles_from_repository(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    code = main(["compile", str(ROOT / "examples" / "interleaving.py"), "--out", str(out), "-q"])
    err = capsys.readouterr().err
    assert code == 0, err
    plan = json.loads((out / "plan.json").read_text(encoding="utf-8"))
    assert {r["name"] for r in plan["robots"]} == {"Nille", "Frederik"}


def test_not_quiet_prints_a_summary(tmp_path: Path) -> None:
    # In a subprocess: progress output goes to the real terminal streams, not pytest's capture.
    _write(tmp_path, GOOD)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    proc = subprocess.run(
        [sys.executable, "-m", "ccr.cli", "compile", "show.py", "--out", "out"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert "compiled show.py" in proc.stdout and "plan.json" in proc.stdout


# --- bad input ----------------------------------------------------------------------------------


@pytest.mark.parametrize("how", ["main", "subprocess"])
@pytest.mark.parametrize("bad", BAD, ids=lambda b: b.name)
def test_bad_script_exit_2_located_no_output(
    bad: Bad,
    how: str,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.chdir(tmp_path)
    _write(tmp_path, bad.text)
    extra = ("--report", "report.json")
    code, _, err = _run_main(capsys, *extra) if how == "main" else _run_subprocess(tmp_path, *extra)
    assert code == 2, err
    assert "Traceback" not in err, err
    assert "internal error" not in err, err
    first = err.strip().splitlines()[0]
    if bad.line is None:
        assert f"error[{bad.code}]:" in first, err
    else:
        assert first.startswith(f"show.py:{bad.line}: error[{bad.code}]: "), err
    assert bad.needle.lower() in err.lower(), err
    _no_output(tmp_path / "out")
    diagnostics = _check_report_shape(json.loads((tmp_path / "report.json").read_text(encoding="utf-8")))
    errors = [d for d in diagnostics if d["severity"] == "error"]
    assert errors and errors[0]["code"] == bad.code, diagnostics
    if bad.line is not None:
        assert errors[0]["src"] == [{"file": "show.py", "line": bad.line}]


def test_the_written_plan_is_the_librarys_plan_text_even_if_the_script_tampers(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The worker writes plan.json's text into the command's temporary file: the same bytes as
    ``Plan.dumps``, whatever the script wrote into that file while it ran."""
    from ccr.compile import compile_file

    monkeypatch.chdir(tmp_path)
    tamper = "import pathlib\nfor p in pathlib.Path('out').glob('.plan.json.*.tmp'):\n    p.write_text('forged')\n"
    _write(tmp_path, GOOD + tamper)
    assert main(["compile", "show.py", "--out", "out", "-q", "--no-cache"]) == 0, capsys.readouterr().err
    expected = compile_file(tmp_path / "show.py").plan.dumps().encode("utf-8")
    assert (tmp_path / "out" / "plan.json").read_bytes() == expected
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["plan.json"]


def test_an_unchanged_recompile_prints_reports_and_writes_the_same(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The second compile copies the first one's plan (the plan record): nothing it prints, reports
    or writes differs, even when the script writes into the temporary file while it runs."""
    from ccr.compile import compile_file

    monkeypatch.chdir(tmp_path)
    tamper = "import pathlib\nfor p in pathlib.Path('out').glob('.plan.json.*.tmp'):\n    p.write_text('forged' * 99999)\n"
    _write(tmp_path, GOOD + tamper)
    runs = []
    for _ in range(2):
        assert main(["compile", "show.py", "--out", "out", "--report", "report.json"]) == 0
        captured = capsys.readouterr()
        runs.append((captured.out, captured.err, Path("report.json").read_bytes(), Path("out/plan.json").read_bytes()))
    assert runs[0] == runs[1]
    assert runs[1][3] == compile_file(tmp_path / "show.py").plan.dumps().encode("utf-8")
    assert f"show.py:{GOOD_WARNING_LINE}: warning[limit]:" in runs[1][1]
    assert (tmp_path / "out" / ".ccr-cache" / "plan-record.json").exists()


def test_failed_compile_keeps_the_previous_plan(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A broken edit must not destroy the last good plan a rehearsal may still be using."""
    monkeypatch.chdir(tmp_path)
    _write(tmp_path, GOOD)
    assert main(["compile", "show.py", "--out", "out", "-q"]) == 0
    before = (tmp_path / "out" / "plan.json").read_bytes()
    _write(tmp_path, GOOD + "move(nille, -1)\n")
    assert main(["compile", "show.py", "--out", "out", "-q"]) == 2
    capsys.readouterr()
    assert (tmp_path / "out" / "plan.json").read_bytes() == before
    assert sorted(p.name for p in (tmp_path / "out").iterdir() if p.name != ".ccr-cache") == ["plan.json"]


def test_bad_command_line_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["compile", "show.py", "--dt", "nan"])
    assert info.value.code == 2
    assert "Traceback" not in capsys.readouterr().err
