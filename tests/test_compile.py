"""The plan record (issue 13): an unchanged recompile copies its previous plan, and nothing that
decides a plan can change without the copy being refused and the plan compiled again."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import typing
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import ccr.compile
from ccr.compile import PLAN_RECORD, PLAN_SOURCES, WrittenPlan, compile_file, compile_to_file, plan_key, read_record
from ccr.diagnostics import CCRError
from ccr.frontend import run_script
from ccr.ir import Script
from tests.scripts_gen import render, shows

ROOT = Path(__file__).resolve().parents[1]

SHOW = """\
from ccr import *
scene(width=10, depth=5)
t = loadRobotType("type.json")
a = robot("A", t, color(1, 2, 3))
b = robot("B", color(3, 2, 1))
initialPose(a, -3, 1, north)
initialPose(b, 3, 1, north)
maxSpeed(b, 5)
moveTo(a, -2, 3, east)
circleRight(b, 0.5, 90)
synchronize()
moveTo(a, -1, 2, south)
move(b, {last})
"""
TYPE = {"name": "slow ev3", "std_speed": 0.2}


def _show(folder: Path, last: float = 0.5, rtype: dict[str, object] | None = None) -> Path:
    (folder / "type.json").write_text(json.dumps(TYPE if rtype is None else rtype), encoding="utf-8")
    script = folder / "show.py"
    script.write_text(SHOW.format(last=last), encoding="utf-8")
    return script


def _compile(script: Path, out: Path, dt: float = 0.02, reuse: bool = True) -> tuple[WrittenPlan, bytes]:
    """What ``ccr compile`` does: write into a temporary file, then put it in place of plan.json."""
    out.mkdir(exist_ok=True)
    target, pending = out / "plan.json", out / ".plan.json.pending"
    written = compile_to_file(script, pending, dt=dt, cache_dir=out / ".ccr-cache", previous=target, reuse=reuse)
    os.replace(pending, target)
    return written, target.read_bytes()


def _fresh(script: Path, dt: float = 0.02) -> bytes:
    """The plan text a compile without any cache writes."""
    return compile_file(script, dt=dt).plan.dumps().encode("utf-8")


def test_an_unchanged_recompile_copies_the_plan(tmp_path: Path) -> None:
    script = _show(tmp_path)
    first, text = _compile(script, tmp_path / "out")
    assert not first.reused and text == _fresh(script)
    again, same = _compile(script, tmp_path / "out")
    assert again.reused and same == text
    # What the command prints and reports comes back as it was.
    assert again.diagnostics == first.diagnostics and again.diagnostics  # the clamped maxSpeed
    assert again.headline == first.headline
    assert (again.plan_bytes, again.sha256) == (first.plan_bytes, first.sha256)


@pytest.mark.parametrize(
    "change",
    [
        pytest.param(lambda folder: _show(folder, last=0.75), id="script-edited"),
        pytest.param(lambda folder: _show(folder, rtype={**TYPE, "std_speed": 0.15}), id="robot-type-file-edited"),
        pytest.param(lambda folder: _show(folder, rtype={**TYPE, "name": "renamed"}), id="robot-type-renamed"),
    ],
)
def test_a_change_of_what_the_script_records_compiles_again(tmp_path: Path, change: typing.Any) -> None:
    script = _show(tmp_path)
    _compile(script, tmp_path / "out")
    change(tmp_path)
    written, text = _compile(script, tmp_path / "out")
    assert not written.reused
    assert text == _fresh(script)


def test_another_sample_period_compiles_again(tmp_path: Path) -> None:
    script = _show(tmp_path)
    _compile(script, tmp_path / "out")
    written, text = _compile(script, tmp_path / "out", dt=0.05)
    assert not written.reused and text == _fresh(script, dt=0.05)


def test_other_code_compiles_again(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """An edited CCR (or another release of a fitting library) never serves an older plan."""
    script = _show(tmp_path)
    _compile(script, tmp_path / "out")
    monkeypatch.setattr(ccr.compile, "code_fingerprint", lambda: "another CCR")
    written, _ = _compile(script, tmp_path / "out")
    assert not written.reused


@pytest.mark.parametrize(
    "damage",
    [
        pytest.param(lambda b: b[:-1] + (b"]" if b[-1:] != b"]" else b"}"), id="last-byte"),
        pytest.param(lambda b: b[: len(b) // 2], id="truncated"),
        pytest.param(lambda b: b + b" ", id="longer"),
        pytest.param(lambda _: b"", id="empty"),
    ],
)
def test_a_plan_file_changed_since_is_not_passed_on(tmp_path: Path, damage: typing.Any) -> None:
    script = _show(tmp_path)
    _, text = _compile(script, tmp_path / "out")
    plan = tmp_path / "out" / "plan.json"
    plan.write_bytes(damage(text))
    written, again = _compile(script, tmp_path / "out")
    assert not written.reused and again == text


def test_a_missing_plan_file_compiles_again(tmp_path: Path) -> None:
    script = _show(tmp_path)
    _, text = _compile(script, tmp_path / "out")
    (tmp_path / "out" / "plan.json").unlink()
    written, again = _compile(script, tmp_path / "out")
    assert not written.reused and again == text


@pytest.mark.parametrize(
    "damage",
    [
        pytest.param(lambda _: "garbage", id="garbage"),
        pytest.param(lambda t: t.replace('"robots": 2', '"robots": 3'), id="edited-body"),
        pytest.param(lambda t: t.replace("plan-record-1", "plan-record-0"), id="other-layout"),
        pytest.param(lambda t: t[: len(t) // 2], id="truncated"),
        pytest.param(lambda _: "\udcff", id="not-utf8"),
    ],
)
def test_a_damaged_record_compiles_again(tmp_path: Path, damage: typing.Any) -> None:
    script = _show(tmp_path)
    _, text = _compile(script, tmp_path / "out")
    record = tmp_path / "out" / ".ccr-cache" / PLAN_RECORD
    record.write_bytes(damage(record.read_text(encoding="utf-8")).encode("utf-8", "surrogateescape"))
    written, again = _compile(script, tmp_path / "out")
    assert not written.reused and again == text
    assert read_record(record, plan_key(run_script(script), 0.02)) is not None  # written anew


def test_a_forged_record_with_its_digest_still_needs_the_plan_bytes(tmp_path: Path) -> None:
    """A record naming other bytes (a plan written by another compile since) is refused by the
    hash of the plan file itself."""
    script = _show(tmp_path)
    _compile(script, tmp_path / "out")
    other = tmp_path / "other"
    other.mkdir()
    _compile(_show(other, last=0.75), other / "out")
    # The other folder's plan, under this folder's name: the record's hash does not match it.
    (tmp_path / "out" / "plan.json").write_bytes((other / "out" / "plan.json").read_bytes())
    _show(tmp_path)
    written, text = _compile(script, tmp_path / "out")
    assert not written.reused and text == _fresh(script)


def test_verifying_compiles_the_plan_but_keeps_the_record(tmp_path: Path) -> None:
    script = _show(tmp_path)
    _, text = _compile(script, tmp_path / "out")
    written, again = _compile(script, tmp_path / "out", reuse=False)
    assert written.plan is not None and again == text
    assert _compile(script, tmp_path / "out")[0].reused


def test_a_failing_script_leaves_the_record_alone(tmp_path: Path) -> None:
    script = _show(tmp_path)
    _compile(script, tmp_path / "out")
    record = tmp_path / "out" / ".ccr-cache" / PLAN_RECORD
    before = record.read_bytes()
    good = script.read_text(encoding="utf-8")
    script.write_text(good + "circleLeft(b, 0.01, 90)\n", encoding="utf-8")  # tighter than it turns
    with pytest.raises(CCRError):
        _compile(script, tmp_path / "out")
    assert record.read_bytes() == before
    script.write_text(good, encoding="utf-8")
    assert _compile(script, tmp_path / "out")[0].reused


# --- the key sees everything --------------------------------------------------------------------


def _dataclasses_reachable(root: type) -> set[type]:
    """Every dataclass a value of ``root`` can hold, following the fields' declared types."""
    seen: set[type] = set()
    todo: list[object] = [root]
    while todo:
        hint = todo.pop()
        if isinstance(hint, type) and dataclasses.is_dataclass(hint):
            if hint in seen:
                continue
            seen.add(hint)
            todo.extend(typing.get_type_hints(hint).values())
        else:
            todo.extend(typing.get_args(hint))
    return seen


#: Fields the key may leave out: the chain of calls to a place is compared by nothing and never
#: reaches the plan file or a diagnostic's text (only ``ccr annotate``, which compiles, reads it).
UNKEYED = {("SrcLoc", "callers")}


def test_the_key_spells_every_field_of_a_recorded_script() -> None:
    """``plan_key`` hashes ``repr(script)``: each field must be in the dataclass's own repr."""
    types = _dataclasses_reachable(Script)
    assert {"Instruction", "RobotType", "Footprint", "ControlPlan", "Diagnostic", "SrcLoc"} <= {
        t.__name__ for t in types
    }
    for cls in types:
        assert cls.__dataclass_params__.repr, cls  # type: ignore[attr-defined]
        # The repr dataclasses generate (wrapped in dataclasses.py), not a hand-written one.
        made_in = Path(cls.__repr__.__code__.co_filename)
        assert made_in == Path(dataclasses.__file__), f"{cls.__name__} has its own __repr__ ({made_in})"
        hidden = {(cls.__name__, f.name) for f in dataclasses.fields(cls) if not f.repr}
        assert hidden <= UNKEYED, f"{cls.__name__} leaves {hidden - UNKEYED} out of its repr"


def test_a_compile_loads_only_code_the_fingerprint_covers(tmp_path: Path) -> None:
    """Every CCR module a compile (and its fits) runs is in :data:`PLAN_SOURCES`."""
    script = _show(tmp_path)
    code = (
        "import sys; from ccr.compile import compile_file; "
        f"compile_file({str(script)!r}, cache_dir={str(tmp_path / 'cache')!r}); "
        "print('\\n'.join(sorted(m.__file__ for n, m in list(sys.modules.items()) "
        "if n == 'ccr' or n.startswith('ccr.'))))"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, env=env, cwd=tmp_path)
    package = Path(ccr.compile.__file__).resolve().parent
    folders = {Path(file).resolve().parent.relative_to(package).as_posix() for file in out.stdout.split()}
    assert {"optimize", "schedule"} <= folders  # the fits and the plan did run
    covered = {folder or "." for folder in PLAN_SOURCES}
    assert folders <= covered, f"a compile runs code the key does not cover: {folders - covered}"


# --- whatever was compiled before, the file is what a fresh compile writes -------------------------


@pytest.mark.slow
@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(shows(max_robots=2, max_phases=2, max_moves=2), shows(max_robots=2, max_phases=2, max_moves=2), st.data())
def test_the_written_plan_is_always_a_fresh_compile(tmp_path: Path, a: typing.Any, b: typing.Any, data: st.DataObject) -> None:
    """Compiles of two shows into one folder, in any order: each writes the plan a compile without
    any cache writes, and copies only when the show is the one compiled last."""
    folder = tmp_path / f"case{len(list(tmp_path.iterdir()))}"
    folder.mkdir()
    script = folder / "show.py"
    texts = [render(a), render(b)]
    fresh: list[bytes | None] = []
    for text in texts:
        script.write_text(text, encoding="utf-8")
        try:
            fresh.append(_fresh(script))
        except CCRError:
            fresh.append(None)
    last: int | None = None
    for which in data.draw(st.lists(st.integers(0, 1), min_size=2, max_size=4)):
        script.write_text(texts[which], encoding="utf-8")
        try:
            written, plan_text = _compile(script, folder / "out")
        except CCRError:
            assert fresh[which] is None
            continue
        assert plan_text == fresh[which]
        assert written.reused == (last is not None and texts[last] == texts[which])
        last = which


# --- --jobs N: robots sampled and rendered in the pool ---------------------------------------------

#: Five robots: the pool renders a group of MIN_PARALLEL (4) robots, this process the last one.
CROWD = "from ccr import *\nscene(width=12, depth=6)\n" + "".join(
    f'r{i} = robot("R{i}", color(1, 2, {i}))\ninitialPose(r{i}, {2 * i - 4}, 1, north)\n'
    f"moveTo(r{i}, {2 * i - 4 + 0.5}, 2, east)\ncircleLeft(r{i}, 0.5, 90)\n"
    for i in range(5)
) + "synchronize()\n" + "".join(f"moveTo(r{i}, {2 * i - 4}, 3, west, smart)\n" for i in range(5))


@pytest.mark.parametrize("jobs", [2, 3])
def test_the_pool_writes_the_plan_one_process_writes(tmp_path: Path, jobs: int) -> None:
    from ccr.optimize.parallel import MIN_PARALLEL

    script = tmp_path / "show.py"
    script.write_text(CROWD, encoding="utf-8")
    one = compile_file(script, jobs=1).plan
    assert len(one.robots) == MIN_PARALLEL + 1
    written = compile_to_file(script, tmp_path / "plan.json", jobs=jobs)
    text = (tmp_path / "plan.json").read_bytes()
    assert text == one.dumps().encode("utf-8")
    assert written.plan is not None and written.plan.dumps() == one.dumps()  # the samples came back
    assert written.plan_bytes == len(text)
