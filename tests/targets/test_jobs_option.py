"""``--jobs N`` on the targets that compile a script (issue 13): ``ccr annotate``, ``ccr export
mcap``, ``ccr sim`` and ``ccr view`` fit in ``N`` processes (default: all cores) and write what
``--jobs 1`` writes, byte for byte.

Each command runs twice on a show with more fits than :data:`MIN_PARALLEL` (so ``--jobs 2``
really starts a pool), without the fit cache; a recording :class:`Workers` proves the number
reached the compiler, so the comparison is not between two serial runs.
"""

from __future__ import annotations

import socket
from pathlib import Path
from typing import Any, ClassVar

import pytest

import ccr.compile
from ccr.cli import _parser, main
from ccr.optimize import Workers
from ccr.optimize.parallel import all_cores
from ccr.schedule import Plan
from tests.optimize.test_parallel import SHOW


class _Recording(Workers):
    """Workers that note the number of processes each compile asked for."""

    asked: ClassVar[list[int]] = []

    def __init__(self, jobs: int = 1, scheduler: str | None = None) -> None:
        super().__init__(jobs, scheduler)
        _Recording.asked.append(jobs)


@pytest.fixture()
def show(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.chdir(tmp_path)  # the default fit cache (out/.ccr-cache) would land here
    monkeypatch.setattr(ccr.compile, "Workers", _Recording)
    _Recording.asked = []
    path = tmp_path / "show.py"
    path.write_text(SHOW, encoding="utf-8")
    return path


def _outputs(show: Path, jobs: int) -> bytes:
    folder = show.parent / f"jobs{jobs}"
    folder.mkdir()
    main(["export", "mcap", str(show), "-o", str(folder / "show.mcap"), "--no-cache", "-q", "--jobs", str(jobs)])
    main(["annotate", str(show), "-o", str(folder / "annotated.py"), "--no-cache", "--jobs", str(jobs)])
    main(["sim", str(show), "--out", str(folder), "--jobs", str(jobs)])
    files = ("show.mcap", "annotated.py", "executed.json")
    return b"".join((folder / name).read_bytes() for name in files)


@pytest.mark.slow  # six compiles and two simulations
def test_annotate_mcap_and_sim_write_the_same_bytes_with_two_processes(show: Path) -> None:
    serial = _outputs(show, 1)
    assert _Recording.asked == [1, 1, 1]
    assert _outputs(show, 2) == serial
    assert _Recording.asked[3:] == [2, 2, 2]


@pytest.mark.slow
def test_view_compiles_with_the_jobs_it_is_given(show: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``ccr view`` hands its loader the jobs: the loader's plan is the serial one."""
    import ccr.targets.web.command as view

    sources: list[tuple[Any, ...]] = []
    monkeypatch.setattr(view, "ShowSource", lambda *args: sources.append(args))
    with socket.socket() as busy:  # a busy port ends the command before it serves
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = str(busy.getsockname()[1])
        assert main(["view", str(show), "--port", port, "--no-browser", "--no-cache", "--jobs", "2"]) == 2
    (path, load, _cache, _verify), = sources
    plan = load(path)
    assert isinstance(plan, Plan)
    assert _Recording.asked == [2]
    assert plan.dumps() == ccr.compile.compile_file(show, jobs=1).plan.dumps()


@pytest.mark.parametrize("command", [["annotate", "s.py"], ["export", "mcap", "s.py"], ["sim", "s.py"], ["view", "s.py"]])
def test_jobs_defaults_to_all_cores_and_refuses_zero(command: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert _parser().parse_args(command).jobs == all_cores()
    with pytest.raises(SystemExit):
        _parser().parse_args([*command, "--jobs", "0"])
    assert "must lie in 1.." in capsys.readouterr().err
