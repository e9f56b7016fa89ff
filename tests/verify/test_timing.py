"""Planted drift collisions on compiled scripts: found at 5 %, not at 1 %, not after a sync."""

from __future__ import annotations

from pathlib import Path

import pytest

from ccr.compile import CompileResult, compile_file
from ccr.verify.timing import analyze_timing

SCRIPTS = Path(__file__).parent / "scripts"


@pytest.fixture(scope="module")
def cross() -> CompileResult:
    # A drives east along y = 6 and leaves the crossing at ~21.4 s; B drives north along x = 0
    # and enters it ~1.5 s later.
    return compile_file(str(SCRIPTS / "cross.py"))


@pytest.fixture(scope="module")
def cross_sync() -> CompileResult:
    return compile_file(str(SCRIPTS / "cross_sync.py"))


def test_drift_collision_at_five_percent(cross: CompileResult) -> None:
    rep = analyze_timing(cross.plan, drift=0.05)
    assert len(rep.diagnostics) == 1
    d = rep.diagnostics[0]
    assert d.code == "drift-collision" and d.severity == "error"
    assert d.robots == ("A", "B")
    assert [loc.line for loc in d.src] == [8, 9]
    c = rep.conflicts[0]
    # Planned gap ~1.5 s (cells of 0.1 s and the boxes' margins make it a little smaller).
    assert 1.3 <= c.gap <= 1.55
    # Closed form at the cell level: 21.37 (1 + e) = 22.87 (1 - e) gives e = 3.4 %.
    assert 0.028 <= c.min_drift <= 0.036
    assert "add synchronize(A, B) after line 8" in d.message
    assert c.witness.times  # an admissible timing that makes them meet


def test_no_drift_collision_at_one_percent(cross: CompileResult) -> None:
    assert analyze_timing(cross.plan, drift=0.01).diagnostics == []


def test_synchronize_before_the_crossing_rules_it_out(cross_sync: CompileResult) -> None:
    rep = analyze_timing(cross_sync.plan, drift=0.05)
    assert rep.diagnostics == []
    lines = rep.summary_lines()
    assert lines[0].startswith("timing (drift 5.0%): the show ends between")
    assert "longest wait" in lines[1] and "cross_sync.py:10" in lines[1]


def test_nominal_times_match_the_plan(cross_sync: CompileResult) -> None:
    rep = analyze_timing(cross_sync.plan, drift=0.05)
    net = rep.network
    for pb in cross_sync.plan.barriers:
        assert net.nominal.release[pb.barrier.index] == pytest.approx(pb.t, abs=1e-6)
    assert net.nominal.finish == pytest.approx(
        max(ps.t_end for rp in cross_sync.plan.robots for ps in rp.segments), abs=1e-6
    )
    assert net.earliest.finish < net.nominal.finish < net.latest.finish
