"""The timed script: what each line says, byte-for-byte preservation, idempotence, same plan."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ccr.compile import CompileResult, compile_script
from ccr.frontend.runner import run_source
from ccr.optimize import PathCache
from ccr.targets.annotate import MARK, annotate_source, strip_annotations

ROOT = Path(__file__).resolve().parents[3]

CHAIN = """\
from ccr import *
scene(width=10, depth=5)
nille = robot("Nille", color(255, 128, 128))
frederik = robot("Frederik", color(128, 128, 255))
initialPose(nille, 0, 1, north)
initialPose(frederik, 2, 1, north)

def step(r):
    move(r, 0.3)

def steps(r, n):
    for _ in range(n):
        step(r)
    synchronize()

steps(nille, 2)
for i in range(6):
    steps(nille, 1)
move(frederik, 0.2)
wait(frederik, 1)
synchronize()
"""


def compile_text(text: str, cache: PathCache | None = None, name: str = "show.py") -> CompileResult:
    """Compile CCRScript text as file ``name`` (a shared path cache keeps repeats quick)."""
    return compile_script(run_source(text, name), cache=cache)


def annotation(text: str, line: int) -> str | None:
    """The annotation on 1-based ``line`` of ``text``, without its mark."""
    found = re.search(re.escape(MARK) + r"(.*)$", text.splitlines()[line - 1])
    return found.group(1) if found else None


@pytest.fixture(scope="module")
def chain() -> tuple[CompileResult, str]:
    result = compile_text(CHAIN)
    return result, annotate_source(CHAIN, result.plan, "show.py")


def test_instruction_lines_list_their_runs(chain: tuple[CompileResult, str]) -> None:
    result, text = chain
    moves = [ps for ps in result.plan.robot("Nille").segments if ps.segment.src and ps.segment.src.line == 9]
    assert len(moves) == 8
    shown = [f"{ps.t_start:.2f}–{ps.t_end:.2f}" for ps in moves]
    # Eight runs: the first three, an ellipsis and the last.
    assert annotation(text, 9) == f"×8: {', '.join(shown[:3])}, …, {shown[-1]} s"
    (wait,) = [ps for ps in result.plan.robot("Frederik").segments if ps.segment.kind == "wait"]
    assert annotation(text, 20) == f"{wait.t_start:.2f}–{wait.t_end:.2f} s"


def test_calls_show_the_span_of_what_they_produced(chain: tuple[CompileResult, str]) -> None:
    result, text = chain
    nille = result.plan.robot("Nille").segments
    first_barrier = result.plan.barriers[0]
    assert annotation(text, 16) == f"{nille[0].t_start:.2f}–{first_barrier.t:.2f} s"
    loop = annotation(text, 18)
    assert loop is not None and loop.startswith("×6: ")
    assert loop.endswith(f"{nille[2 + 5].t_start:.2f}–{result.plan.barriers[6].t:.2f} s")


def test_synchronize_lines_say_when_they_release_and_who_waits(chain: tuple[CompileResult, str]) -> None:
    result, text = chain
    last = result.plan.barriers[-1]
    (waiter, arrival), *_ = sorted(last.arrivals, key=lambda a: a[1])
    assert [name for name, t in last.arrivals if last.t - t > 0.005] == [waiter]
    assert annotation(text, 21) == f"released {last.t:.2f} s; {waiter} waits {last.t - arrival:.2f} s"
    inner = annotation(text, 14)
    assert inner is not None and inner.startswith("released ×7: ")


def test_only_statement_lines_get_comments(chain: tuple[CompileResult, str]) -> None:
    _, text = chain
    annotated = {i + 1 for i, line in enumerate(text.splitlines()) if MARK in line}
    assert annotated == {9, 13, 14, 16, 18, 19, 20, 21}


TRICKY = (
    "from ccr import *\r\n"
    "# a comment that stays\r\n"
    "scene(width=10, depth=5)\r\n"
    "\r\n"
    'nille = robot("Nille", color(255, 128, 128))\r\n'
    "initialPose(nille, 0, 1, north)\r\n"
    "move(nille,\r\n"
    "     0.5)   # forward, with the user's own comment\r\n"
    "label = '''not code: move(nille, 1)  # ⏱ 1.00–2.00 s\r\n"
    "'''\r\n"
    "circleRight(nille, 0.5, \\\r\n"
    "            90)\r\n"
    "wait(nille, 1); move(nille, 0.1)\r\n"
    "\tmessage = 1 if False else 2  \r\n"
    "move(nille, 0.2)"
)


def test_everything_else_is_kept_byte_for_byte() -> None:
    text = TRICKY.replace("\tmessage", "message")
    result = compile_text(text)
    annotated = annotate_source(text, result.plan, "show.py")
    assert strip_annotations(annotated) == text
    lines = annotated.split("\r\n")
    # Multi-line statements carry their comment on their last line, after the user's comment.
    assert MARK not in lines[6] and lines[7].startswith("     0.5)   # forward, with the user's own comment  # ⏱ ")
    assert lines[8] == "label = '''not code: move(nille, 1)  # ⏱ 1.00–2.00 s"
    assert MARK not in lines[10] and MARK in lines[11]
    # Two instructions on one line: both runs on it.
    assert len(lines[12].split(MARK)[1].split(",")) == 2
    assert lines[-1].startswith("move(nille, 0.2)  # ⏱ ") and not annotated.endswith("\n")


def test_annotating_again_replaces_the_old_comments(chain: tuple[CompileResult, str]) -> None:
    result, text = chain
    again = annotate_source(text, result.plan, "show.py")
    assert again == text
    # Stale comments (from an older plan, or hand-moved to another line) go away too.
    stale = text.replace("step(r)  # ⏱", "step(r)  # ⏱ 0.00–0.01 s  # ⏱").replace("\n\ndef steps", f"  {MARK}9 s\n\ndef steps")
    assert annotate_source(stale, result.plan, "show.py") == text


def test_annotated_script_compiles_to_the_same_plan(chain: tuple[CompileResult, str]) -> None:
    result, text = chain
    assert compile_text(text).plan.dumps() == result.plan.dumps()


@pytest.fixture(scope="module")
def fit_cache(tmp_path_factory: pytest.TempPathFactory) -> PathCache:
    """Path fits shared by a test's compilations (the annotated script fits the same paths)."""
    return PathCache(tmp_path_factory.mktemp("fits"))


@pytest.mark.parametrize("example", sorted(p.name for p in (ROOT / "examples").glob("*.py")))
def test_examples_round_trip(example: str, fit_cache: PathCache) -> None:
    path = ROOT / "examples" / example
    source = path.read_text(encoding="utf-8")
    result = compile_text(source, fit_cache, name=str(path))
    annotated = annotate_source(source, result.plan, str(path))
    assert annotated != source
    assert strip_annotations(annotated) == source
    assert annotate_source(annotated, result.plan, str(path)) == annotated
    assert compile_text(annotated, fit_cache, name=str(path)).plan.dumps() == result.plan.dumps()


_DECORATIONS = st.lists(
    st.sampled_from(["", "# note", "   # indented note", "x = 1  # ⏱ looks like ours", "pass"]), max_size=3
)


@settings(max_examples=15)
@given(
    st.lists(
        st.tuples(st.sampled_from(["move(nille, 0.3)", "wait(nille, 0.5)", "moveBacking(nille, 0.2)"]), _DECORATIONS),
        min_size=1,
        max_size=6,
    ),
    st.sampled_from(["\n", "\r\n"]),
    st.booleans(),
)
def test_any_layout_round_trips(
    tmp_path_factory: pytest.TempPathFactory, body: list[tuple[str, list[str]]], newline: str, comment_after: bool
) -> None:
    """Whatever the script's comments, blank lines and line endings: the annotation comes off
    exactly, annotating twice is annotating once, and the plan stays the same."""
    lines = ["from ccr import *", "scene(width=10, depth=5)", 'nille = robot("Nille", color(1, 2, 3))']
    lines.append("initialPose(nille, 0, 1, north)")
    for instruction, extra in body:
        lines.append(instruction + ("  # mine" if comment_after else ""))
        lines.extend(extra)
    source = newline.join(lines) + newline
    cache = PathCache(tmp_path_factory.getbasetemp() / "annotate-cache")
    result = compile_text(source, cache)
    annotated = annotate_source(source, result.plan, "show.py")
    assert strip_annotations(annotated) == source.replace("x = 1  # ⏱ looks like ours", "x = 1")
    assert annotate_source(annotated, result.plan, "show.py") == annotated
    assert compile_text(annotated, cache).plan.dumps() == result.plan.dumps()
    assert annotated.count(MARK) == len(body)


EDGES = """\
from ccr import *
scene(width=10, depth=5)
nille = robot("Nille", color(255, 128, 128))
frederik = robot("Frederik", color(128, 128, 255))
initialPose(nille, 0, 1, north)
initialPose(frederik, 2, 1, north)

def spiral(r, n):
    if n:
        move(r, 0.1 * n)
        spiral(r, n - 1)

spiral(nille, 3)
[wait(r, 1) for r in (nille, frederik)]
"""


def test_recursive_calls_each_span_their_own_output() -> None:
    result = compile_text(EDGES)
    text = annotate_source(EDGES, result.plan, "show.py")
    moves = [ps for ps in result.plan.robot("Nille").segments if ps.segment.kind == "move"]
    end = moves[-1].t_end
    # spiral(r, 2) produced moves 2 and 3, spiral(r, 1) move 3: both end with the last move.
    assert annotation(text, 11) == f"{moves[1].t_start:.2f}–{end:.2f}, {moves[2].t_start:.2f}–{end:.2f} s"
    assert annotation(text, 13) == f"{moves[0].t_start:.2f}–{end:.2f} s"


def test_a_comprehension_lists_the_runs_of_its_own_line() -> None:
    result = compile_text(EDGES)
    text = annotate_source(EDGES, result.plan, "show.py")
    waits = sorted(
        (ps.t_start, rp.name, ps.t_end) for rp in result.plan.robots for ps in rp.segments if ps.segment.kind == "wait"
    )
    assert annotation(text, 14) == ", ".join(f"{name} {a:.2f}–{b:.2f}" for a, name, b in waits) + " s"
