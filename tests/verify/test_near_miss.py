"""Near misses inside one cell: robots that pass the same spot a few hundredths of a second apart.

Both checkers run through ``ccr.verify.verify``: the geometric one reports contacts at equal
planned times (``collision``), the timing one what drift can bring about (``drift-collision``),
and neither reports what the other does.
"""

from __future__ import annotations

import re

import pytest

from ccr.compile import CompileResult, compile_source
from ccr.verify import verify
from ccr.verify.timing import analyze_timing


def crossing(b_start_y: float) -> str:
    """A drives east along y = 6 (line 8), B north along x = 0 (line 9), both from the start."""
    return f"""from ccr import *

scene(width=12, depth=12)
a = robot("A", color(255, 0, 0))
b = robot("B", color(0, 0, 255))
initialPose(a, -5, 6, east)
initialPose(b, 0, {b_start_y}, north)
move(a, 10)
move(b, 11)
"""


#: B starts here: it enters the crossing 0.05 s after A has left it (A leaves at 21.37 s, B
#: enters at 21.42 s; measured on the footprints every 0.5 ms).  Both overlap in one 0.1 s cell.
NEAR_Y = 0.4675
#: B starts 0.5 m further on: it is in the crossing while A still is (a contact of the plan).
HIT_Y = 0.9675


@pytest.fixture(scope="module")
def near() -> CompileResult:
    return compile_source(crossing(NEAR_Y), "near.py")


def codes(result: CompileResult, drift: float = 0.05) -> list[str]:
    return [d.code for d in verify(result.plan, drift=drift).diagnostics]


def test_near_miss_is_a_drift_collision_at_five_percent(near: CompileResult) -> None:
    rep = analyze_timing(near.plan, drift=0.05)
    assert [d.code for d in rep.diagnostics] == ["drift-collision"]
    c = rep.conflicts[0]
    assert (c.first, c.second) == ("A", "B")
    # Planned gap 0.05 s, found at a resolution of a few milliseconds.
    assert 0.03 <= c.gap <= 0.0505
    # 21.374 (1 + e) = 21.4245 (1 - e): e = 0.118 %; the sub-cell resolution makes it a bit less.
    assert 0.0008 <= c.min_drift <= 0.0013
    assert "add synchronize(A, B) after line 8" in rep.diagnostics[0].message
    assert rep.stats["near_misses"] >= 1


def test_near_miss_reported_by_verify_and_not_by_geometry(near: CompileResult) -> None:
    assert codes(near) == ["drift-collision"]


def test_no_drift_collision_without_drift(near: CompileResult) -> None:
    assert analyze_timing(near.plan, drift=0.0).diagnostics == []
    assert codes(near, drift=0.0) == []


def test_nominal_collision_is_only_a_collision() -> None:
    hit = compile_source(crossing(HIT_Y), "hit.py")
    found = codes(hit)
    assert "collision" in found
    assert "drift-collision" not in found


def test_suggested_synchronize_removes_the_finding(near: CompileResult) -> None:
    rep = analyze_timing(near.plan, drift=0.05)
    m = re.search(r"add synchronize\(A, B\) after line (\d+)", rep.diagnostics[0].message)
    assert m is not None and "move" not in rep.diagnostics[0].message[m.end() :]
    line = int(m.group(1))
    lines = crossing(NEAR_Y).splitlines()
    lines.insert(line, "synchronize(a, b)")
    fixed = compile_source("\n".join(lines) + "\n", "near_fixed.py")
    assert "drift-collision" not in codes(fixed)
    assert codes(fixed) == []
