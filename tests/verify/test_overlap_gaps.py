"""Overlap questions decided from two longest gaps of the precedence graph
(``TimingNetwork._overlap_from_gaps``), against the distance-graph search
(``TimingNetwork._overlap_by_search``, what answered every question before), the oracle."""

from __future__ import annotations

from unittest.mock import patch

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ccr.verify.precedence import PrecedenceGraph, max_gap, max_gap_timing, node_times
from ccr.verify.stn import _UNDECIDED, PosSpan, Step, TimingNetwork, Witness, _events, _GapPair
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
def test_questions_in_the_origins_stretch_the_closed_form_decides_alike(net: TimingNetwork, data: st.DataObject) -> None:
    """Two intervals with no barrier since the origin are answered by the closed form
    (``_overlap_without_barriers``), which the path without the prefilter tries first: wherever
    the gap decision on the graph of the question's past decides too, it says the same."""
    for _ in range(6):
        a = data.draw(st.sampled_from(net.robots))
        b = data.draw(st.sampled_from([r for r in net.robots if r != a]))
        sa, sb = _span(net, data, a), _span(net, data, b)
        closed = net._overlap_without_barriers(a, sa, b, sb, _events(a, sa, b, sb))
        if closed is False:
            continue
        assert (closed is None) == (net.can_overlap_at(a, sa, b, sb, prefilter=False) is None)
        on_graph = net._overlap_from_gaps(a, sa, b, sb, local=True)
        if on_graph is not _UNDECIDED:
            assert (on_graph is None) == (closed is None), (a, sa, b, sb)


def test_a_question_in_the_origins_stretch_builds_no_graph(monkeypatch: pytest.MonkeyPatch) -> None:
    # After the all-robot barrier, A's (3, 4) and B's (3, 4) lie in the stretches that start at
    # its release: decided ("yes" at 30 %, with a witness; "no" at 1 %) by the closed form, with
    # no graph built.
    chains = {"A": [Step(4.0), Step(barrier=0), Step(10.0), Step(1.0)], "B": [Step(3.0), Step(barrier=0), Step(11.5), Step(1.0)]}

    def no_graph(*_: object) -> None:
        raise AssertionError("a graph was built")

    monkeypatch.setattr(TimingNetwork, "_precedence_graph", no_graph)
    yes = TimingNetwork(chains, {0: ("A", "B")}, 0.3).can_overlap_at("A", (3, 4), "B", (3, 4), prefilter=False)
    assert isinstance(yes, Witness)
    assert yes.times[("A", 3)] < yes.times[("B", 4)] and yes.times[("B", 3)] < yes.times[("A", 4)]
    no = TimingNetwork(chains, {0: ("A", "B")}, 0.01).can_overlap_at("A", (3, 4), "B", (3, 4), prefilter=False)
    assert no is None


def _closed_form_on_arrays(
    net: TimingNetwork, a: str, sa: PosSpan, b: str, sb: PosSpan
) -> tuple[float, ...] | bool | None:
    """The closed form as it read the bound arrays ``_plo``/``_phi`` (before it read the prefix
    sums' entries): ``False`` if a barrier lies between, ``None`` for "no", else the witness's
    times in the order of the events."""
    from ccr.verify.dbm import EPS, INF
    from ccr.verify.stn import _events, _interp

    events = _events(a, sa, b, sb)
    start, origin = net._origin(events)
    (p1, p2), (q1, q2) = sa, sb
    for r, top in ((a, p1 if p2 is None else p2), (b, q1 if q2 is None else q2)):
        steps = net._bar_steps[r]
        k = int(np.searchsorted(steps, start[r]))
        if k < len(steps) and steps[k] < top:
            return False
    plo_a, phi_a, plo_b, phi_b = net._plo[a], net._phi[a], net._plo[b], net._phi[b]
    xl = _interp(plo_a, p1) - float(plo_a[start[a]])
    xh = _interp(phi_a, p1) - float(phi_a[start[a]])
    yl = _interp(plo_b, q1) - float(plo_b[start[b]])
    yh = _interp(phi_b, q1) - float(phi_b[start[b]])
    ph = INF if p2 is None else _interp(phi_a, p2) - _interp(phi_a, p1)
    qh = INF if q2 is None else _interp(phi_b, q2) - _interp(phi_b, q1)
    if ph <= EPS or qh <= EPS:
        return None
    lo_d, hi_d = max(xl - yh, -ph), min(xh - yl, qh)
    if lo_d > hi_d + EPS or (xl - yh >= qh - EPS) or (xh - yl <= -ph + EPS):
        return None
    d = (lo_d + hi_d) / 2.0
    x = min(max(xl, yl + d), xh)
    y = x - d
    base = 0.0 if origin is None else net.nominal.release[origin]
    times = [base + x, base + y]
    if p2 is not None:
        times.append(base + x + ph)
    if q2 is not None:
        times.append(base + y + qh)
    return tuple(times)


@st.composite
def synchronized_networks(draw: st.DrawFn) -> TimingNetwork:
    """Two or three robots' chains of timed steps (some exact), with an all-robot barrier in the
    middle or none: the closed form answers most questions on them."""
    n = draw(st.integers(2, 3))
    robots = [f"R{i}" for i in range(n)]
    full = draw(st.booleans())
    chains: dict[str, list[Step]] = {}
    for r in robots:
        steps = [
            Step(draw(st.floats(0.1, 3.0)), drifts=draw(st.booleans())) for _ in range(draw(st.integers(2, 6)))
        ]
        if full:
            steps.insert(draw(st.integers(0, len(steps))), Step(barrier=0))
        chains[r] = steps
    return TimingNetwork(chains, {0: robots} if full else {}, draw(st.sampled_from([0.02, 0.1, 0.3])))


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(pairwise_networks(), synchronized_networks()), st.data(), st.sampled_from([1.0, 0.5, 0.375, 1.0 / 4096.0]))
def test_the_closed_form_is_the_one_on_the_bound_arrays(net: TimingNetwork, data: st.DataObject, scale: float) -> None:
    # The closed form reads the prefix sums' entries it needs instead of the bound arrays: the
    # same verdict and the same witness to the bit, on networks of the drift bisection too.
    from ccr.verify.stn import _events

    net = net.with_drift({r: e * scale for r, e in net.drift.items()}) if scale != 1.0 else net
    for _ in range(6):
        a = data.draw(st.sampled_from(net.robots))
        b = data.draw(st.sampled_from([r for r in net.robots if r != a]))
        sa, sb = _span(net, data, a), _span(net, data, b)
        want = _closed_form_on_arrays(net, a, sa, b, sb)
        found = net._overlap_without_barriers(a, sa, b, sb, _events(a, sa, b, sb))
        got = tuple(found.times[ev] for ev in _events(a, sa, b, sb)) if isinstance(found, Witness) else found
        assert got == want


def _recorded_ranges(
    net: TimingNetwork, a: str, sa: PosSpan, b: str, sb: PosSpan, local: bool
) -> tuple[list[tuple[float, float]], object]:
    """The gap ranges the gap decision computes (on the past's graph or the epoch graph) and
    its verdict, on a fresh network (no gap pair kept from another question)."""
    import ccr.verify.stn as stn_module

    real = stn_module._gap_pair
    seen: list[tuple[float, float]] = []

    def recorded(g: PrecedenceGraph, x: int, y: int) -> _GapPair:
        pair = real(g, x, y)
        seen.append((pair.low, pair.high))
        return pair

    fresh = net.with_drift(net.drift)
    with patch.object(stn_module, "_gap_pair", recorded):
        verdict = fresh._overlap_from_gaps(a, sa, b, sb, local=local)
    return seen, verdict


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(pairwise_networks(), st.data())
def test_the_epoch_graph_gives_the_pasts_gap_ranges(net: TimingNetwork, data: st.DataObject) -> None:
    """The range of ``t_y - t_x`` read off the stretch's epoch graph is the one of the graph of
    the question's own past (the oracle), and so is the decision; a question the past leaves to
    the search for its structure (one start waits for the other robot) is left to it on both."""
    for _ in range(4):
        a = data.draw(st.sampled_from(net.robots))
        b = data.draw(st.sampled_from([r for r in net.robots if r != a]))
        sa, sb = _span(net, data, a), _span(net, data, b)
        ranges: dict[bool, list[tuple[float, float]]] = {}
        verdicts = {}
        for local in (True, False):
            ranges[local], verdicts[local] = _recorded_ranges(net, a, sa, b, sb, local)
        # Both ask for a range or neither (the structural tests agree), and the ranges agree up
        # to the search's tolerance (docs/verification.md).
        assert len(ranges[True]) == len(ranges[False]), (a, sa, b, sb, ranges)
        past, epoch = [v for r in ranges[True] for v in r], [v for r in ranges[False] for v in r]
        assert past == pytest.approx(epoch, rel=1e-9, abs=1e-9), (a, sa, b, sb)
        if verdicts[True] is not _UNDECIDED and verdicts[False] is not _UNDECIDED:
            assert (verdicts[True] is None) == (verdicts[False] is None), (a, sa, b, sb)


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(pairwise_networks(), st.data())
def test_many_questions_without_the_prefilter_answer_as_the_search(net: TimingNetwork, data: st.DataObject) -> None:
    # More questions than go to their own pasts: the later ones use the epoch graph.
    from ccr.verify.stn import _LOCAL_QUESTIONS

    for _ in range(_LOCAL_QUESTIONS + 4):
        a = data.draw(st.sampled_from(net.robots))
        b = data.draw(st.sampled_from([r for r in net.robots if r != a]))
        sa, sb = _span(net, data, a), _span(net, data, b)
        slow = net._overlap_by_search(a, sa, b, sb)
        assert (net.can_overlap_at(a, sa, b, sb, prefilter=False) is None) == (slow is None), (a, sa, b, sb)


def test_a_network_asked_many_questions_builds_its_epoch_graph_once() -> None:
    from ccr.verify.stn import _LOCAL_QUESTIONS

    chains = {
        "A": [Step(10.0), Step(barrier=0), Step(10.0), Step(1.0), Step(2.0)],
        "B": [Step(22.5), Step(1.0), Step(3.0)],
        "C": [Step(9.0), Step(barrier=0), Step(5.0), Step(4.0)],
    }
    net = TimingNetwork(chains, {0: ("A", "C")}, 0.05)
    built: list[object] = []
    real = TimingNetwork._precedence_graph

    def counted(self: TimingNetwork, *args: object) -> object:
        built.append(args)
        return real(self, *args)  # type: ignore[arg-type]

    answers = []
    with patch.object(TimingNetwork, "_precedence_graph", counted):
        for _ in range(_LOCAL_QUESTIONS + 10):
            answers.append(net.can_overlap_at("A", (3, 4), "B", (1, 2), prefilter=False))
    # The first questions build their pasts' graphs, then one epoch graph serves all the others.
    assert len(built) == _LOCAL_QUESTIONS + 1
    assert -1 in net._gap_graphs
    assert all(isinstance(w, Witness) for w in answers)
