"""Overlap questions decided from two longest gaps of the precedence graph
(``TimingNetwork._overlap_from_gaps``), against the distance-graph search
(``TimingNetwork._overlap_by_search``, what answered every question before), the oracle."""

from __future__ import annotations

from unittest.mock import patch

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ccr.verify.precedence import max_gap, max_gap_timing, node_times
from ccr.verify.stn import _UNDECIDED, PosSpan, Step, TimingNetwork, Witness
from tests.verify.test_precedence import EXAMPLES, pairwise_networks


def _span(net: TimingNetwork, data: st.DataObject, r: str) -> PosSpan:
    """A span of ``r``'s chain between two positions (inside timed steps too)."""
    n = len(net.chains[r])

    def position(lo: float) -> float:
        k = data.draw(st.integers(int(lo), n))
        timed = k < n and not net.chains[r][k].is_barrier
        p = k + (data.draw(st.sampled_from([0.0, 0.25, 0.5])) if timed else 0.0)
        return max(p, lo)

    p1 = position(0.0)
    return (p1, position(p1))


def _admissible(net: TimingNetwork, w: Witness) -> None:
    """Each witnessed time lies between its event's earliest and latest time, and the two
    intervals overlap (open intervals, each non-empty)."""
    for (r, p), t in w.times.items():
        k, f = int(p), p - int(p)
        lo = net.earliest.boundary[r][k] + (f * (net.earliest.boundary[r][k + 1] - net.earliest.boundary[r][k]) if f else 0.0)
        hi = net.latest.boundary[r][k] + (f * (net.latest.boundary[r][k + 1] - net.latest.boundary[r][k]) if f else 0.0)
        assert lo - 1e-6 <= t <= hi + 1e-6, (r, p, t, lo, hi)


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(pairwise_networks(), st.data())
def test_gap_decisions_equal_the_search(net: TimingNetwork, data: st.DataObject) -> None:
    for _ in range(4):
        a = data.draw(st.sampled_from(net.robots))
        b = data.draw(st.sampled_from([r for r in net.robots if r != a]))  # the analysis asks two robots
        sa, sb = _span(net, data, a), _span(net, data, b)
        slow = net._overlap_by_search(a, sa, b, sb)
        # On the stretch's whole graph (kept per network) and on the question's past alone.
        for fast in (net._overlap_from_gaps(a, sa, b, sb), net._overlap_from_gaps(a, sa, b, sb, local=True)):
            if fast is not _UNDECIDED:
                assert (fast is None) == (slow is None), (a, sa, b, sb, fast, slow)
            if isinstance(fast, Witness):
                _admissible(net, fast)
                (p1, p2), (q1, q2) = sa, sb
                assert p2 is not None and q2 is not None
                t = fast.times
                assert t[(a, p1)] < t[(b, q2)] and t[(b, q1)] < t[(a, p2)]
                assert t[(a, p1)] < t[(a, p2)] and t[(b, q1)] < t[(b, q2)]
        # The whole question, with and without the prefilter, answers as the search does.
        assert (net.can_overlap_at(a, sa, b, sb) is None) == (slow is None)
        assert (net.can_overlap_at(a, sa, b, sb, prefilter=False) is None) == (slow is None)


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(pairwise_networks(), st.data())
def test_the_timing_of_a_longest_gap_attains_it(net: TimingNetwork, data: st.DataObject) -> None:
    g, _ = net._epoch_graph(None, dict.fromkeys(net.robots, 0)) if not net.full_barriers else (None, None)
    if g is None:
        return
    for _ in range(4):
        x, y = data.draw(st.integers(0, g.n - 1)), data.draw(st.integers(0, g.n - 1))
        value, raised = max_gap_timing(g, x, y)
        assert value == max_gap(g, x, y)
        t = node_times(g, raised, (x, y))
        assert t[y] - t[x] == pytest.approx(value, abs=1e-9)


def _behind_a_pairwise_barrier(drift: float) -> TimingNetwork:
    # A and C meet at 10 s; after it A crosses 20 s to 21 s while B (never synchronized) crosses
    # from 22.5 s: the closed form holds past the barrier, which the old shortcut did not cover.
    chains = {
        "A": [Step(10.0), Step(barrier=0), Step(10.0), Step(1.0)],
        "B": [Step(22.5), Step(1.0)],
        "C": [Step(9.0), Step(barrier=0), Step(5.0)],
    }
    return TimingNetwork(chains, {0: ("A", "C")}, drift)


def test_gaps_decide_yes_and_no_past_a_pairwise_barrier() -> None:
    for local in (False, True):
        yes = _behind_a_pairwise_barrier(0.05)._overlap_from_gaps("A", (3, 4), "B", (1, 2), local=local)
        assert isinstance(yes, Witness)
        no = _behind_a_pairwise_barrier(0.01)._overlap_from_gaps("A", (3, 4), "B", (1, 2), local=local)
        assert no is None
    # A synchronized start of B's interval waits for A: left to the search.
    chains = {"A": [Step(5.0), Step(barrier=0), Step(1.0)], "B": [Step(barrier=0), Step(1.0)]}
    net = TimingNetwork(chains, {0: ("A", "B")}, 0.05)
    assert net._overlap_from_gaps("A", (0, 1), "B", (1, 2)) is _UNDECIDED
    assert net._overlap_from_gaps("A", (0, 1), "B", (1, 2), local=True) is _UNDECIDED


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(pairwise_networks(), st.data())
def test_questions_in_the_origins_stretch_skip_the_graph_alike(net: TimingNetwork, data: st.DataObject) -> None:
    """Two intervals in the stretch that starts at the origin are decided without a graph
    (``_barrier_free``): the same answer, and the same witness to the bit, as on the graph of
    the question's past that was built for them before."""
    for _ in range(6):
        a = data.draw(st.sampled_from(net.robots))
        b = data.draw(st.sampled_from([r for r in net.robots if r != a]))
        sa, sb = _span(net, data, a), _span(net, data, b)
        with patch.object(TimingNetwork, "_barrier_free", lambda *_: False):  # the graph, always
            on_graph = net._overlap_from_gaps(a, sa, b, sb, local=True)
        assert net._overlap_from_gaps(a, sa, b, sb, local=True) == on_graph, (a, sa, b, sb)


def test_a_question_in_the_origins_stretch_builds_no_graph(monkeypatch: pytest.MonkeyPatch) -> None:
    # After the all-robot barrier, A's (3, 4) and B's (2, 3) lie in the stretches that start at
    # its release: decided ("yes" at 30 %, with a witness; "no" at 1 %) with no graph built.
    chains = {"A": [Step(4.0), Step(barrier=0), Step(10.0), Step(1.0)], "B": [Step(3.0), Step(barrier=0), Step(11.5), Step(1.0)]}

    def no_graph(*_: object) -> None:
        raise AssertionError("a graph was built")

    monkeypatch.setattr(TimingNetwork, "_precedence_graph", no_graph)
    yes = TimingNetwork(chains, {0: ("A", "B")}, 0.3)._overlap_from_gaps("A", (3, 4), "B", (3, 4), local=True)
    assert isinstance(yes, Witness)
    assert yes.times[("A", 3)] < yes.times[("B", 4)] and yes.times[("B", 3)] < yes.times[("A", 4)]
    assert TimingNetwork(chains, {0: ("A", "B")}, 0.01)._overlap_from_gaps("A", (3, 4), "B", (3, 4), local=True) is None
