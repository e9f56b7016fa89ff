"""The pruning of the candidate search (``ccr/verify/timing/windows.py``) is sound: a piece pair it
leaves out cannot overlap under any admissible timing (the exact decision of the temporal
network says so), and a robot pair it leaves out has no piece pair that passes the tests.

Random shows of 2-3 robots with barriers over everyone or a subset (the replay property's
layouts), so that epochs (cut at all-robot barriers), pairwise barriers inside them (timed from
their releases, :func:`~ccr.verify.timing.windows.partner_ranges`) and the final rest all occur.
"""

from __future__ import annotations

import itertools
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ccr.verify.timing.windows as windows_module
from ccr.compile import compile_source
from ccr.verify.timing import analyze_timing, build_network
from ccr.verify.timing.pieces import robot_pieces
from ccr.verify.timing.windows import KEY_MARGIN, Windows, epochs_of, meeting_pairs, partner_ranges, piece_windows
from tests.scripts_gen import examples
from tests.verify.test_timing_replay import Layout, build, layouts

# The show generators of the benchmarks (benchmarks/ is a folder of scripts, not a package).
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

from bench_barriers import pairwise_source


def _key_meet(wa: Windows, i: int, wb: Windows, j: int) -> bool:
    """Whether the epoch keys keep piece ``i`` of A with piece ``j`` of B (as ``_candidates``)."""
    return bool(wa.key_lo[i] < wb.key_hi[j] + KEY_MARGIN and wb.key_lo[j] < wa.key_hi[i] + KEY_MARGIN)


@settings(max_examples=examples(25), deadline=None)
@given(layout=layouts(max_robots=3, max_phases=4), clearance=st.sampled_from([0.0, 0.1]))
def test_pruned_pairs_cannot_overlap(layout: Layout, clearance: float) -> None:
    plan = build(layout).plan
    net, chains = build_network(plan, layout.drift)
    robots = {r: robot_pieces(c, net, plan.dt, clearance) for r, c in chains.items()}
    epochs = epochs_of(net)
    windows = {r: piece_windows(m, net, epochs) for r, m in robots.items()}
    names = [rp.name for rp in plan.robots]
    for r, w in windows.items():
        # Non-decreasing along the chain: the candidate search's range search relies on it.
        for arr in (w.early, w.late, w.key_lo, w.key_hi):
            assert bool(np.all(np.diff(arr[np.isfinite(arr)]) >= 0.0)), r
        for k in w.references:
            for row in range(len(k.refs.nodes)):
                for arr in k.row(row):
                    assert bool(np.all(np.diff(arr[np.isfinite(arr)]) >= 0.0)), (r, row)
    meeting = set(meeting_pairs(robots, windows, epochs, names))
    for a, b in itertools.combinations(names, 2):
        ma, mb, wa, wb = robots[a], robots[b], windows[a], windows[b]
        jlo, jhi = partner_ranges(a, wa, b, wb)
        for i, j in itertools.product(range(len(ma.pieces)), range(len(mb.pieces))):
            if jlo[i] <= j < jhi[i]:
                assert _key_meet(wa, i, wb, j)  # the references only narrow the epoch keys' range
                if (a, b) not in meeting:
                    # Left out in space: their boxes do not even meet as axis-aligned boxes.
                    lo_a, hi_a = ma.boxes[i].min(axis=0), ma.boxes[i].max(axis=0)
                    lo_b, hi_b = mb.boxes[j].min(axis=0), mb.boxes[j].max(axis=0)
                    assert bool(np.any(lo_a > hi_b) or np.any(lo_b > hi_a)), (a, b, i, j)
                continue
            assert net.can_overlap(a, ma.pieces[i].span, b, mb.pieces[j].span) is None, (a, b, i, j)


def test_an_all_robot_synchronize_separates_the_epochs() -> None:
    """Two robots crossing the same place, one before and one after a full barrier: the show-time
    windows overlap under 10 % drift, but the epochs keep them apart."""
    a_moves = (("move", 4.0, 0.25), ("wait", 1.0))
    b_moves = (("wait", 2.0),)
    after = ((("wait", 0.5),), (("move", 4.0, 0.25),))
    layout = Layout(
        starts=((1.0, 2.0, 90.0), (3.0, 0.0, 0.0)),
        phases=(((a_moves, b_moves), (0, 1)), (after, ())),
        accel=None,
        drift=0.1,
        clearance=0.0,
    )
    plan = build(layout).plan
    net, chains = build_network(plan, layout.drift)
    robots = {r: robot_pieces(c, net, plan.dt, 0.0) for r, c in chains.items()}
    epochs = epochs_of(net)
    assert epochs.count == 2
    wa, wb = (piece_windows(robots[r], net, epochs) for r in ("A", "B"))
    pruned = [
        (i, j)
        for i in range(len(wa.early))
        for j in range(len(wb.early))
        if wa.early[i] < wb.late[j] and wb.early[j] < wa.late[i] and not _key_meet(wa, i, wb, j)
    ]
    assert pruned  # the drift since the show began widens the windows across the barrier
    for i, j in pruned:
        assert net.can_overlap("A", robots["A"].pieces[i].span, "B", robots["B"].pieces[j].span) is None


def test_a_pairwise_synchronize_separates_its_robots() -> None:
    """No all-robot barrier: A and B cross the same place 3 s apart after their pairwise
    synchronize, which C never joins.  Counted from the show's start (20 s of drift at 10 %) the
    windows overlap; counted from the release of A and B's barrier they do not, and the pairs
    pruned that way cannot overlap."""
    a_before = (("wait", 20.0),)
    b_before = (("move", 0.5, 0.25), ("wait", 19.0))
    c_moves = (("move", 2.0, 0.25), ("wait", 30.0))
    after = ((("move", 4.0, 0.25),), (("wait", 3.0), ("move", 4.0, 0.25)), ())
    layout = Layout(
        starts=((1.0, 2.0, 0.0), (1.0, 2.0, 0.0), (1.0, 9.0, 0.0)),
        phases=(((a_before, b_before, c_moves), (0, 1)), (after, ())),
        accel=None,
        drift=0.1,
        clearance=0.0,
    )
    plan = build(layout).plan
    net, chains = build_network(plan, layout.drift)
    robots = {r: robot_pieces(c, net, plan.dt, 0.0) for r, c in chains.items()}
    epochs = epochs_of(net)
    assert epochs.count == 1 and len(epochs.references) == 1
    wa, wb = (piece_windows(robots[r], net, epochs) for r in ("A", "B"))
    jlo, jhi = partner_ranges("A", wa, "B", wb)
    pruned = [
        (i, j)
        for i in range(len(wa.early))
        for j in range(len(wb.early))
        if _key_meet(wa, i, wb, j) and wa.early[i] < wb.late[j] and not jlo[i] <= j < jhi[i]
    ]
    assert pruned  # 2 s of drift either way before the barrier, 0.4 s after it
    for i, j in pruned:
        assert net.can_overlap("A", robots["A"].pieces[i].span, "B", robots["B"].pieces[j].span) is None


@pytest.mark.parametrize(("robots", "instructions", "barriers"), [(4, 40, 5)])
def test_references_change_no_finding(monkeypatch: pytest.MonkeyPatch, robots: int, instructions: int, barriers: int) -> None:
    """A crowded show with pairwise barriers only: the same diagnostics and summary with and
    without the reference keys, from fewer candidates."""
    plan = compile_source(pairwise_source(robots, instructions, barriers), "pairwise.py").plan
    assert plan is not None
    with_refs = analyze_timing(plan)
    monkeypatch.setattr(windows_module, "_references", lambda *_: None)
    without = analyze_timing(plan)
    assert repr(with_refs.diagnostics) == repr(without.diagnostics)
    assert with_refs.summary_lines() == without.summary_lines()
    assert with_refs.stats["candidates"] < without.stats["candidates"]
