"""The precedence graphs a network family shares across drifts (``stn._Shape``) and their
vectorised bound table (``stn._BoundSweep``), against the graphs and tables built from scratch:
the same edges, order, ancestors and table to the bit, so the same decisions."""

from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ccr.verify.precedence import PrecedenceGraph, check_graph, gap_bounds
from ccr.verify.stn import _UNDECIDED, PosEvent, TimingNetwork, _BoundSweep, _events, _Shape
from tests.verify.test_overlap_gaps import _span
from tests.verify.test_precedence import EXAMPLES, pairwise_networks, random_dags

SCALES = st.sampled_from([1.0, 0.5, 0.3125, 0.0732421875, 1e-3])


def _reweighted(g: PrecedenceGraph, data: st.DataObject) -> PrecedenceGraph:
    """The same structure with other bands (what another drift does to a graph)."""
    preds = []
    for edges in g.preds:
        out = []
        for p, _, _ in edges:
            lo = float(data.draw(st.integers(0, 9))) * data.draw(st.sampled_from([1.0, 0.1, 0.37, 1e-7]))
            out.append((p, lo, lo + float(data.draw(st.integers(0, 5))) * data.draw(st.sampled_from([0.0, 0.3, 2.1]))))
        preds.append(out)
    return check_graph(preds)


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_dags(), st.data())
def test_the_sweep_is_gap_bounds_to_the_bit(g: PrecedenceGraph, data: st.DataObject) -> None:
    """Built on one graph, the sweep tables every graph of its structure as ``gap_bounds``."""
    sweep = _BoundSweep(g)
    for h in (g, _reweighted(g, data), _reweighted(g, data)):
        assert sweep.table(h).tobytes() == gap_bounds(h).tobytes()


class _Forgetful(dict[tuple[object, ...], _Shape]):
    """A shape cache that keeps nothing: every graph built from scratch."""

    def __setitem__(self, key: tuple[object, ...], value: _Shape) -> None:
        pass


def _unshared(net: TimingNetwork) -> TimingNetwork:
    fresh = TimingNetwork(net.chains, net.participants, net.drift)
    fresh._shapes = _Forgetful()
    return fresh


def _same_graph(g: PrecedenceGraph, h: PrecedenceGraph) -> None:
    assert repr(g.preds) == repr(h.preds)  # the same edges in the same order, the same floats
    assert g.order == h.order
    assert np.array_equal(g.anc, h.anc)
    assert g.bounds.tobytes() == gap_bounds(h).tobytes()


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(pairwise_networks(), st.data(), st.lists(SCALES, min_size=2, max_size=4))
def test_a_bisections_networks_share_the_graph_of_a_question(
    net: TimingNetwork, data: st.DataObject, scales: list[float]
) -> None:
    """A question asked at several drifts of one family (the drift bisection) builds its past's
    graph once; at every drift the shared graph is the one a network without shapes builds, and
    the gap decision is the same."""
    a = data.draw(st.sampled_from(net.robots))
    b = data.draw(st.sampled_from([r for r in net.robots if r != a]))
    sa, sb = _span(net, data, a), _span(net, data, b)
    (p1, p2), (q1, q2) = sa, sb
    if p2 is None or q2 is None:
        return
    events: list[PosEvent] = [(a, p1), (b, q1), (a, p2), (b, q2)]
    for scale in scales:
        scaled = net.with_drift({r: e * scale for r, e in net.drift.items()})
        alone = _unshared(scaled)
        start, origin = scaled._origin(events)
        need = scaled._needed(events, start)
        g, nodes = scaled._precedence_graph(events, start, need, ("past", *events))
        h, other = alone._precedence_graph(events, start, alone._needed(events, start))
        assert nodes.node == other.node and nodes.release == other.release
        _same_graph(g, h)
        # The epoch graph of the question's origin too.
        ge, _ = scaled._epoch_graph(origin, start)
        he, _ = alone._epoch_graph(origin, start)
        _same_graph(ge, he)
        got = scaled.with_drift(scaled.drift)._overlap_from_gaps(a, sa, b, sb, local=True)
        want = alone._overlap_from_gaps(a, sa, b, sb, local=True)
        assert (got is _UNDECIDED) == (want is _UNDECIDED) and (got is None) == (want is None)
        assert repr(got) == repr(want)
    # One shape per question and origin for the whole family, whatever the number of drifts.
    assert sum(key[0] == "past" for key in net._shapes) <= 1


def test_the_shape_cache_stays_small() -> None:
    """The family keeps its latest shapes only (each holds index arrays of its graph's size)."""
    from ccr.verify.stn import _SHAPES, Step

    net = TimingNetwork({"A": [Step(1.0)] * 40, "B": [Step(1.0)] * 40}, {}, 0.1)
    for k in range(_SHAPES + 5):
        events = [("A", float(k)), ("B", 0.0), ("A", float(k + 1)), ("B", 1.0)]
        start, _ = net._origin(events)
        net._precedence_graph(events, start, net._needed(events, start), ("past", *events))
    assert len(net._shapes) == _SHAPES
    assert ("past", ("A", float(_SHAPES + 4)), ("B", 0.0), ("A", float(_SHAPES + 5)), ("B", 1.0)) in net._shapes
    assert ("past", ("A", 0.0), ("B", 0.0), ("A", 1.0), ("B", 1.0)) not in net._shapes
    assert _events("A", (0.0, 1.0), "B", (0.0, 1.0))  # the question's events, as the key lists them
