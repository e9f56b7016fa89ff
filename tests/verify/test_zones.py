"""The zone-graph checker and the temporal-network analysis agree on random small shows."""

from __future__ import annotations

import os

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ccr.verify.stn import Step, TimingNetwork
from tests.verify.zones import explore


@st.composite
def networks(draw: st.DrawFn) -> TimingNetwork:
    """2-3 robots, up to 4 timed steps each, barriers over random subsets in script order."""
    n = draw(st.integers(2, 3))
    robots = ["A", "B", "C"][:n]
    chains: dict[str, list[Step]] = {r: [] for r in robots}
    barriers: dict[int, tuple[str, ...]] = {}
    for _ in range(draw(st.integers(2, 6))):
        if draw(st.booleans()) and len(barriers) < 3:
            parts = draw(st.lists(st.sampled_from(robots), min_size=2, max_size=n, unique=True))
            k = len(barriers)
            barriers[k] = tuple(parts)
            for r in parts:
                chains[r].append(Step(barrier=k))
        else:
            r = draw(st.sampled_from(robots))
            if sum(not s.is_barrier for s in chains[r]) < 4:
                chains[r].append(Step(float(draw(st.integers(0, 6))), drifts=draw(st.booleans())))
    drift = draw(st.sampled_from([0.0, 0.25, 0.5]))
    return TimingNetwork(chains, barriers, drift)


def _span(net: TimingNetwork, r: str, loc: int) -> tuple[int, int | None]:
    return (loc, loc + 1) if loc < len(net.chains[r]) else (loc, None)


#: CCR_ZONE_EXAMPLES=400 for a thorough run (the default keeps the suite fast).
EXAMPLES = int(os.environ.get("CCR_ZONE_EXAMPLES", "100"))


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(networks())
def test_zones_and_stn_agree(net: TimingNetwork) -> None:
    z = explore(net)
    for i, a in enumerate(net.robots):
        for b in net.robots[i + 1 :]:
            for la in range(len(net.chains[a]) + 1):
                for lb in range(len(net.chains[b]) + 1):
                    stn = net.can_overlap(a, _span(net, a, la), b, _span(net, b, lb)) is not None
                    assert stn == z.can_overlap(a, la, b, lb), (a, la, b, lb, _show(net))
    for bar, (lo, hi) in z.release.items():
        assert lo == pytest.approx(net.earliest.release[bar])
        assert hi == pytest.approx(net.latest.release[bar])
    for r, (lo, hi) in z.finish.items():
        assert lo == pytest.approx(float(net.earliest.boundary[r][-1]))
        assert hi == pytest.approx(float(net.latest.boundary[r][-1]))
    for (bar, r), w in z.max_wait.items():
        assert w == pytest.approx(net.max_wait(bar, r), abs=1e-9)


def _split_step(net: TimingNetwork, robot: str, k: int, f: float) -> TimingNetwork:
    """``net`` with step ``k`` of ``robot`` cut at fraction ``f`` into two independent steps."""
    chains = {r: list(c) for r, c in net.chains.items()}
    st = chains[robot][k]
    chains[robot][k : k + 1] = [Step(st.nominal * f, st.drifts), Step(st.nominal * (1 - f), st.drifts)]
    return TimingNetwork(chains, net.participants, net.drift)


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(networks(), st.data())
def test_positions_inside_a_step_are_split_steps(net: TimingNetwork, data: st.DataObject) -> None:
    """A query at a position inside a step is the query on the network with that step cut there."""
    a, b = net.robots[0], net.robots[1]
    timed = [k for k, s in enumerate(net.chains[a]) if not s.is_barrier and s.nominal > 0]
    if not timed:
        return
    k = data.draw(st.sampled_from(timed))
    f = data.draw(st.sampled_from([0.25, 0.5, 0.75]))
    split = _split_step(net, a, k, f)
    end_a = data.draw(st.sampled_from([k + 1, len(net.chains[a])]))
    for lb in range(len(net.chains[b]) + 1):
        span_b = _span(net, b, lb)
        for pos_a, cut in (((k + f, float(end_a)), (k + 1, end_a + 1)), ((float(k), k + f), (k, k + 1))):
            got = net.can_overlap_at(a, pos_a, b, span_b) is not None
            want = split.can_overlap(a, cut, b, span_b) is not None
            assert got == want, (pos_a, span_b, _show(net))


def test_guard_extrapolation_keeps_reachability() -> None:
    chains = {
        "A": [Step(5.0), Step(barrier=0), Step(2.0)],
        "B": [Step(9.0), Step(barrier=0), Step(1.0)],
    }
    net = TimingNetwork(chains, {0: ("A", "B")}, 0.2)
    exact = explore(net, extrapolation="none")
    coarse = explore(net, extrapolation="guards")
    assert exact.overlaps == coarse.overlaps
    assert exact.states >= coarse.states


def _show(net: TimingNetwork) -> str:
    return repr({r: [(s.nominal, s.drifts, s.barrier) for s in c] for r, c in net.chains.items()}) + repr(net.drift)
