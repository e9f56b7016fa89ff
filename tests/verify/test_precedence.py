"""Largest gaps between events (longest waits) on the precedence graph, against the old
exponential search on the distance graph, which is kept here as the reference."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ccr.verify.dbm import DBM, EPS, INF
from ccr.verify.precedence import PrecedenceGraph, check_graph, gap_bounds, max_gap
from ccr.verify.stn import Event, PosEvent, Step, TimingNetwork, _children, _solution, _violated


def _reference_search_max(root: DBM, barriers: Sequence[tuple[int, list[int]]], x: int, y: int) -> float:
    """The search ``TimingNetwork.max_difference`` used before the precedence graph: branch and
    bound on the relaxation ``release >= arrivals``, split on who arrives last (exponential in
    the barriers, exact)."""
    best = -INF
    stack = [root]
    while stack:
        dbm = stack.pop()
        if dbm.empty:
            continue
        ub = float(dbm.v[y, x])
        if ub <= best + EPS:
            continue
        if np.isinf(ub):
            k = next((j for j, (rn, _) in enumerate(barriers) if np.isinf(dbm.v[rn, 0])), None)
            if k is None:
                return INF
            stack.extend(reversed(_children(dbm, barriers[k], None)))
            continue
        fixed = dbm.copy().constrain(y, x, ub).constrain(x, y, -ub)
        if fixed.empty:
            continue
        sol = _solution(fixed)
        k = _violated(sol, barriers)
        if k is None:
            best = ub
            continue
        stack.extend(reversed(_children(dbm, barriers[k], sol)))
    return best


def reference_max_difference(net: TimingNetwork, x: PosEvent, y: PosEvent) -> float:
    """The old exact answer for ``max t(y) - t(x)``."""
    red = net._reduce([x, y])
    return _reference_search_max(red.dbm, red.barriers, red.node[x], red.node[y])


@st.composite
def pairwise_networks(draw: st.DrawFn) -> TimingNetwork:
    """3-4 robots, mostly pairwise barriers (sometimes a full one), up to 8 barriers; timed steps
    that drift, exact waits, zero-length steps and barriers back to back."""
    n = draw(st.integers(2, 4))
    robots = ["A", "B", "C", "D"][:n]
    chains: dict[str, list[Step]] = {r: [] for r in robots}
    barriers: dict[int, tuple[str, ...]] = {}
    for _ in range(draw(st.integers(1, 18))):
        kind = draw(st.integers(0, 9))
        if kind < 4 and len(barriers) < 8:
            size = 2 if kind < 3 else draw(st.integers(2, n))
            parts = tuple(draw(st.lists(st.sampled_from(robots), min_size=size, max_size=size, unique=True)))
            k = len(barriers)
            barriers[k] = parts
            for r in parts:
                chains[r].append(Step(barrier=k))
        else:
            r = draw(st.sampled_from(robots))
            chains[r].append(Step(float(draw(st.integers(0, 8))), drifts=draw(st.booleans())))
    drift = {r: draw(st.sampled_from([0.0, 0.1, 0.3, 0.6])) for r in robots}
    return TimingNetwork(chains, barriers, drift)


#: CCR_WAIT_EXAMPLES=2000 for a thorough run (the default keeps the suite fast).
EXAMPLES = int(os.environ.get("CCR_WAIT_EXAMPLES", "100"))


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(pairwise_networks())
def test_longest_waits_equal_the_exponential_search(net: TimingNetwork) -> None:
    for b, parts in net.participants.items():
        for r in parts:
            s = net.barpos[b][r]
            ref = reference_max_difference(net, (r, s), (r, s + 1))
            assert net.max_wait(b, r) == pytest.approx(ref, abs=1e-9), (b, r)


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(pairwise_networks(), st.data())
def test_any_gap_equals_the_exponential_search(net: TimingNetwork, data: st.DataObject) -> None:
    """Any two boundaries, inside stretches or at barriers, before or after one another."""
    def event() -> Event:
        r = data.draw(st.sampled_from(net.robots))
        return (r, data.draw(st.integers(0, len(net.chains[r]))))

    for _ in range(4):
        x, y = event(), event()
        assert net.max_difference(x, y) == pytest.approx(reference_max_difference(net, x, y), abs=1e-9)


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(pairwise_networks(), st.data())
def test_gap_bounds_between_positions_are_sound(net: TimingNetwork, data: st.DataObject) -> None:
    """The overlap questions' sound "no": the bound between two positions (inside steps too) is
    never below the exact largest gap."""
    def position() -> tuple[str, float]:
        r = data.draw(st.sampled_from(net.robots))
        k = data.draw(st.integers(0, len(net.chains[r])))
        timed = k < len(net.chains[r]) and not net.chains[r][k].is_barrier
        return (r, k + (data.draw(st.sampled_from([0.0, 0.25, 0.5])) if timed else 0.0))

    for _ in range(4):
        x, y = position(), position()
        start, origin = net._origin([x, y])
        g, nodes = net._epoch_graph(origin, start)
        bound = net._gap_bound(g, nodes, x, y)
        if bound is None:  # one event lies beyond the next all-robot barrier: no bound offered
            continue
        assert bound >= reference_max_difference(net, x, y) - 1e-9, (x, y)


def reference_gap_bounds(g: PrecedenceGraph) -> np.ndarray:
    """The bound table as ``gap_bounds`` computed it before its pass along the row was written
    out per input (the oracle of the faster table): row by row in topological order, the
    ancestors' entries from the rows of the inputs, the others by a longest-path pass."""
    n = g.n
    table = np.full((n, n), -np.inf)
    order = g.order
    anc = g.anc
    for u in order:
        edges = g.preds[u]
        row = np.min([table[q] - lo for q, lo, _ in edges], axis=0).tolist() if edges else [-np.inf] * n
        row[u] = 0.0
        is_anc = anc[u].tolist()
        for v in order:
            if v == u or is_anc[v]:
                continue
            row[v] = max(row[p] + hi for p, _, hi in g.preds[v])
        table[u] = row
    return table


@st.composite
def random_dags(draw: st.DrawFn) -> PrecedenceGraph:
    """DAGs with node 0 the only root: each node draws 1-3 inputs among the earlier ones (node
    numbers shuffled, so the topological order is not the numbering), bands with ``lo <= hi``,
    zero-length and exact edges among them."""
    n = draw(st.integers(1, 24))
    perm = [0, *draw(st.permutations(list(range(1, n))))]
    preds: list[list[tuple[int, float, float]]] = [[] for _ in range(n)]
    for k in range(1, n):
        ins = draw(st.lists(st.integers(0, k - 1), min_size=1, max_size=3, unique=True))
        for i in ins:
            lo = float(draw(st.integers(0, 6))) * draw(st.sampled_from([1.0, 0.1, 0.37]))
            hi = lo + float(draw(st.integers(0, 4))) * draw(st.sampled_from([0.0, 0.5, 1.3]))
            preds[perm[k]].append((perm[i], lo, hi))
    return check_graph(preds)


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_dags())
def test_gap_bounds_equal_the_old_table(g: PrecedenceGraph) -> None:
    """Bit for bit: each entry is the same float expression of the same operands."""
    assert np.array_equal(gap_bounds(g), reference_gap_bounds(g))


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(pairwise_networks(), st.data())
def test_gap_bounds_equal_the_old_table_on_the_networks_graphs(net: TimingNetwork, data: st.DataObject) -> None:
    """The graphs the network builds: a stretch's whole graph and a question's causal past."""
    r = data.draw(st.sampled_from(net.robots))
    x: PosEvent = (r, float(data.draw(st.integers(0, len(net.chains[r])))))
    start, origin = net._origin([x])
    g, _ = net._epoch_graph(origin, start)
    assert np.array_equal(gap_bounds(g), reference_gap_bounds(g))
    local, _ = net._precedence_graph([x], start, net._needed([x], start))
    assert np.array_equal(gap_bounds(local), reference_gap_bounds(local))


def test_wait_behind_a_late_partner_by_hand() -> None:
    # b0 = max(A 10, B 12) and b1 = max(b0 + A 5, C 30) with 10 % drift: A waits longest at b1
    # when C is at its latest (33) and A at its earliest (max(9, 10.8) + 4.5).
    chains = {
        "A": [Step(10.0), Step(barrier=0), Step(5.0), Step(barrier=1)],
        "B": [Step(12.0), Step(barrier=0)],
        "C": [Step(30.0), Step(barrier=1)],
    }
    net = TimingNetwork(chains, {0: ("A", "B"), 1: ("A", "C")}, 0.1)
    assert net.max_wait(1, "A") == pytest.approx(33.0 - 15.3)
    assert net.max_wait(0, "B") == pytest.approx(10.0 * 1.1 - 12.0 * 0.9)


def _two_input_graph() -> PrecedenceGraph:
    """x = max(w + a, z + c) with w = A in [0, 10], z = 20, a = c = 0; y = w + f, f = 15.

    The bound through x's inputs is min(U(w..), U(z..)) taken separately; the best timing must
    serve both at once."""
    # Nodes: 0 origin, 1 w, 2 z, 3 x's input from w, 4 x, 5 y.
    preds = [
        [],
        [(0, 0.0, 10.0)],  # w = A
        [(0, 20.0, 20.0)],  # z
        [(1, 0.0, 0.0)],  # a
        [(3, 0.0, 0.0), (2, 0.0, 0.0)],  # x = max(w + a, z + c)
        [(1, 15.0, 15.0)],  # y = w + f
    ]
    return check_graph(preds)


def test_max_gap_by_hand_and_the_bound_is_sound() -> None:
    g = _two_input_graph()
    # y - x = A + 15 - max(A, 20): largest at A = 10, 5 s.
    assert max_gap(g, 4, 5) == pytest.approx(5.0)
    u = gap_bounds(g)
    exact = np.array([[max_gap(g, a, b) for b in range(g.n)] for a in range(g.n)])
    assert (u >= exact - 1e-9).all()


def test_search_finds_the_maximum_where_the_bound_is_loose() -> None:
    """Two barriers feed X = max(q1, q2) with q1 = max(w + 1, M1 + 5), q2 = max(w + 1, M2 + 5)
    and w = max(M1, M2, 0): each of q1, q2 alone lets w come 1 s before it (the other of M1, M2
    late), both at once only 5 s (t_w - t_X <= -5).  R5 leaves w for Y 20 s later, so R1 waits at
    Y at most 15 s, while the bound (a minimum over X's inputs taken one by one) says 19 s."""
    def wait(d: float) -> Step:
        return Step(d, drifts=False)

    def bar(b: int) -> Step:
        return Step(barrier=b)

    m1, m2, w, q1, q2, x, y = range(7)
    chains = {
        "R1": [Step(5.0), bar(m1), bar(w), wait(1.0), bar(q1), bar(x), bar(y)],
        "R2": [bar(m1), wait(5.0), bar(q1)],
        "R3": [Step(5.0), bar(m2), bar(w), wait(1.0), bar(q2), bar(x)],
        "R4": [bar(m2), wait(5.0), bar(q2)],
        "R5": [bar(w), wait(20.0), bar(y)],
    }
    parts = {m1: ("R1", "R2"), m2: ("R3", "R4"), w: ("R1", "R3", "R5"), q1: ("R1", "R2"),
             q2: ("R3", "R4"), x: ("R1", "R3"), y: ("R1", "R5")}
    net = TimingNetwork(chains, parts, {"R1": 1.0, "R3": 1.0})  # R1, R3's first step: 0-10 s
    s = net.barpos[y]["R1"]
    g, nodes = net._epoch_graph(None, dict.fromkeys(net.robots, 0))
    ix, iy = nodes.find("R1", s), nodes.find("R1", s + 1)
    assert ix is not None and iy is not None
    assert g.bounds[ix, iy] == pytest.approx(19.0)
    assert net.max_wait(y, "R1") == pytest.approx(15.0)
    assert reference_max_difference(net, ("R1", s), ("R1", s + 1)) == pytest.approx(15.0)


def test_cycle_is_rejected() -> None:
    with pytest.raises(ValueError, match="cycle"):
        _ = check_graph([[], [(2, 0.0, 1.0)], [(1, 0.0, 1.0)]]).order
