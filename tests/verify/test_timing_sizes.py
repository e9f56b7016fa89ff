"""The drift analysis on the benchmark's generated shows of every size class: it never crashes and
gives the same answer every time.

Issue 13 found ``ccr compile --verify`` ending in an ``IndexError`` inside the candidate search on
the sparse 8 x 800 show and the crowded 32 x 200 one.  Here every size class of both generators
runs: sparse shows (``bench_compile.generate_show``: each robot in its own cell, nothing meets)
and crowded ones (``bench_timing.show_source``: neighbouring loops, many drift collisions), with
full ``synchronize()`` calls often, rarely or never; the large ones are marked slow.  Each show is
analysed twice (the second time on a fresh copy of the plan) and must give byte-identical
diagnostics, summary lines and conflicts, and findings that make sense: two distinct robots, a
window that does not run backwards, a closing drift no larger than the allowed one.
"""

from __future__ import annotations

import copy
import json
import math
import sys
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ccr.compile import compile_source
from ccr.schedule import Plan
from ccr.verify.stn import PosSpan, TimingNetwork, Witness
from ccr.verify.timing import TimingReport, analyze_timing
from tests.scripts_gen import examples

# The show generators of the benchmarks (benchmarks/ is a folder of scripts, not a package).
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

from bench_compile import generate_show
from bench_timing import show_source

DRIFT = 0.05


def verdict(rep: TimingReport) -> str:
    """Everything the analysis tells the user, as one text."""
    return json.dumps(
        {
            "diagnostics": [d.to_json() for d in rep.diagnostics],
            "summary": rep.summary_lines(),
            "conflicts": [repr(c) for c in rep.conflicts],
        },
        sort_keys=True,
    )


def check_show(plan: Plan) -> TimingReport:
    """Analyse ``plan`` twice; the two answers agree and every finding is well formed."""
    first = analyze_timing(plan, drift=DRIFT)
    again = analyze_timing(copy.deepcopy(plan), drift=DRIFT)
    assert verdict(first) == verdict(again)
    names = {rp.name for rp in plan.robots}
    for c in first.conflicts:
        assert c.first != c.second and {c.first, c.second} <= names
        assert c.t_start <= c.t_end and math.isfinite(c.t_end)
        assert 0.0 < c.min_drift <= DRIFT + 1e-12
        assert c.gap >= 0.0
    for d in first.diagnostics:
        assert d.code == "drift-collision" and d.severity == "error" and len(d.robots) == 2
    net = first.network
    assert net.earliest.finish <= net.nominal.finish <= net.latest.finish
    return first


SPARSE = [
    pytest.param(1, 10, 1, id="sparse-1x10"),
    pytest.param(2, 20, 1, id="sparse-2x20"),
    pytest.param(4, 30, 2, id="sparse-4x30"),
    pytest.param(8, 200, 1, id="sparse-8x200", marks=pytest.mark.slow),
    pytest.param(8, 800, 1, id="sparse-8x800", marks=pytest.mark.slow),
    pytest.param(32, 200, 1, id="sparse-32x200", marks=pytest.mark.slow),
]

CROWDED = [
    pytest.param(1, 20, 1, 25, id="crowded-1x20"),
    pytest.param(2, 50, 1, 25, id="crowded-2x50"),
    pytest.param(4, 40, 2, 10, id="crowded-4x40-sync10"),
    pytest.param(3, 40, 3, 1000, id="crowded-3x40-nosync"),
    pytest.param(8, 200, 1, 25, id="crowded-8x200", marks=pytest.mark.slow),
    pytest.param(32, 200, 1, 25, id="crowded-32x200", marks=pytest.mark.slow),
    pytest.param(8, 800, 1, 25, id="crowded-8x800", marks=pytest.mark.slow),
]


@pytest.mark.parametrize(("robots", "instructions", "seed"), SPARSE)
def test_sparse_shows(robots: int, instructions: int, seed: int) -> None:
    text, _ = generate_show(robots, instructions, seed)
    rep = check_show(compile_source(text, f"sparse_{robots}x{instructions}.py").plan)
    assert rep.conflicts == ()  # every robot keeps to its own cell


@pytest.mark.parametrize(("robots", "instructions", "seed", "sync_every"), CROWDED)
def test_crowded_shows(robots: int, instructions: int, seed: int, sync_every: int) -> None:
    source = show_source(robots, instructions, seed, sync_every)
    rep = check_show(compile_source(source, f"crowded_{robots}x{instructions}.py").plan)
    if robots >= 2 and instructions >= 40:
        assert rep.conflicts  # neighbouring loops: drift brings them together somewhere


@settings(max_examples=examples(8), deadline=None)
@given(
    robots=st.integers(1, 4),
    instructions=st.integers(1, 40),
    seed=st.integers(0, 2**16),
    sync_every=st.integers(1, 30),
)
def test_small_crowded_shows_of_any_shape(robots: int, instructions: int, seed: int, sync_every: int) -> None:
    source = show_source(robots, instructions, seed, sync_every)
    check_show(compile_source(source, "crowded.py").plan)


@pytest.mark.parametrize(("robots", "instructions", "seed", "sync_every"), [(4, 40, 2, 10), (3, 40, 3, 1000)])
def test_yes_or_no_without_the_prefilter_gives_the_same_report(
    monkeypatch: pytest.MonkeyPatch, robots: int, instructions: int, seed: int, sync_every: int
) -> None:
    """The candidate search and the drift bisection ask the exact search alone and find a witness
    only for each episode's closest pair: the report is the one of asking every question with the
    cheap tests in front, each witness found where its pair is confirmed."""
    plan = compile_source(show_source(robots, instructions, seed, sync_every), "crowded.py").plan
    fast = analyze_timing(plan, drift=DRIFT)
    assert fast.conflicts
    original = TimingNetwork.can_overlap_at

    def always_prefiltered(
        self: TimingNetwork, a: str, span_a: PosSpan, b: str, span_b: PosSpan, *, prefilter: bool = True
    ) -> Witness | None:
        del prefilter
        return original(self, a, span_a, b, span_b, prefilter=True)

    monkeypatch.setattr(TimingNetwork, "can_overlap_at", always_prefiltered)
    assert verdict(analyze_timing(plan, drift=DRIFT)) == verdict(fast)
