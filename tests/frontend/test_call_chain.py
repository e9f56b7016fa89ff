"""Each instruction's location carries the chain of user-function calls that produced it."""

from __future__ import annotations

from ccr.frontend import run_source
from ccr.ir import Instruction, Sync

SCRIPT = """\
from ccr import *
scene(width=10, depth=5)
nille = robot("Nille", color(255, 128, 128))
initialPose(nille, 0, 1, north)

def step(r):
    move(r, 0.3)

def steps(r, n):
    for _ in range(n):
        step(r)
    synchronize()

steps(nille, 2)
for i in range(2):
    steps(nille, 1)
move(nille, 0.2)
"""


def test_callers_name_each_call_site_innermost_first() -> None:
    events = run_source(SCRIPT, "show.py").events
    moves = [e for e in events if isinstance(e, Instruction)]
    assert [m.src.line for m in moves if m.src] == [7, 7, 7, 7, 17]
    chains = [[(c.file, c.line) for c in m.src.callers] for m in moves if m.src]
    assert chains[0] == [("show.py", 11), ("show.py", 14)]
    assert chains[2] == [("show.py", 11), ("show.py", 16)]
    assert chains[4] == []


def test_call_numbers_separate_calls_and_group_one_call() -> None:
    events = run_source(SCRIPT, "show.py").events
    srcs = [e.src for e in events if e.src is not None]
    # The first call of steps (line 14) produced two moves and a synchronize: one call number.
    first_call = {s.callers[-1].call for s in srcs[:3]}
    assert len(first_call) == 1
    # The loop at line 16 calls steps twice: two different numbers for the same line.
    loop_calls = [s.callers[-1] for s in srcs[3:7] if s.callers]
    assert {c.line for c in loop_calls} == {16}
    assert len({c.call for c in loop_calls}) == 2
    # Each call of step (line 11) is its own call, even from the same frame of steps.
    step_calls = [s.callers[0].call for s in srcs if s.callers and s.callers[0].line == 11]
    assert len(step_calls) == len(set(step_calls)) == 4


def test_callers_do_not_change_location_equality() -> None:
    events = run_source(SCRIPT, "show.py").events
    syncs = [e for e in events if isinstance(e, Sync)]
    assert syncs[1].src == syncs[2].src
    assert hash(syncs[1].src) == hash(syncs[2].src)
    assert syncs[1].src is not None and syncs[2].src is not None
    assert syncs[1].src.callers != syncs[2].src.callers
