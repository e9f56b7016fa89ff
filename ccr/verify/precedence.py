"""The precedence graph of a temporal network, and the largest gap between two of its events.

A show's events form a DAG: node 0 is the origin (time 0), every other node ``v`` happens at

    t_v = max over the edges (p -> v) of (t_p + d_pv),   d_pv in [lo_pv, hi_pv],

each duration chosen independently (a robot's chain edge carries the sum of the steps between two
of its events, a barrier's release has one edge of duration 0 from each arrival).  This is the
earliest-release semantics of the plan: a barrier releases at its latest arrival, never later.

:func:`max_gap` answers ``max over all durations of (t_y - t_x)`` (the longest a robot can wait at
a barrier is ``max_gap(arrival, release)``) exactly, and in practice in polynomial time:

1. **A path decides it.**  ``t_y`` is the longest path to ``y``, so the maximum is
   ``max over paths P to y of max_d (len_d(P) - t_x(d))``.  For a fixed ``P`` the inner maximum is
   at ``d^P``: every edge of ``P`` at its ``hi``, every other edge at its ``lo`` (``t_x`` does not
   grow with an edge off ``P`` and grows by at most ``delta`` when an edge of ``P`` grows by
   ``delta``, since a path holds each edge once).  So the value of ``P`` is
   ``hi(P) - t_x(d^P)``, one simulation.
2. **A bound for every pair, by dynamic programming** (:func:`gap_bounds`), with ``U(u, u) = 0``:

   - ``v`` not an ancestor of ``u``: ``U(u, v) = max over (p -> v) of U(u, p) + hi_pv``.  *Exact*
     given exact ``U(u, p)``: the edge ``p -> v`` feeds neither ``t_u`` nor ``t_p``, so it is at its
     ``hi``, and ``t_v`` is the largest of its inputs.
   - ``v`` an ancestor of ``u``: ``U(u, v) = min over (q -> u) of U(q, v) - lo_qu``.  An *upper
     bound*: the edges into ``u`` feed only ``t_u`` (at their ``lo``), and
     ``max_d min_q (t_v - t_q) <= min_q max_d (t_v - t_q)``.  It is exact where ``u`` has one
     input (every chain event); at a release it is exact unless the arrivals' worst cases need
     different timings (the disjunctive core: who arrives last).
3. **Branch and bound over paths** (:func:`max_gap`).  A path to ``y`` leaves ``x``'s ancestors
   for the last time at some node ``w``; its edges after ``w`` do not feed ``t_x``, so the answer
   is ``max over w of E(w) + tail(w)``, ``tail(w)`` the longest ``hi`` path from ``w`` to ``y``
   outside the ancestors (one backward pass) and ``E(w)`` the best value of a path to ``w``.
   Each ``E(w)`` is searched once, best bound first, backwards from ``w``: a partial path ``S``
   from ``v`` is worth at most ``hi(S) + U(x, v)`` and at most ``hi(S) + L(v) - t_x(d^S)``
   (``L(v)`` the longest ``hi`` path to ``v``; completing ``S`` can only raise ``t_x``), and
   branches that cannot beat the best complete path are cut.  The path the bounds point to is
   tried first; when its value reaches the bound nothing else is examined (in the benchmark's
   crowded shows with 100 pairwise barriers, 197 questions in 200).  The result is the exact maximum whatever the
   bounds' quality; only the time depends on it (exponential in the worst case: the exact
   problem is disjunctive).

The bound table costs O(n^2) for ``n`` events (a Python loop per pair on the exact side); a
question costs one simulation of ``x``'s ancestors per partial path the search examines.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

__all__ = ["PrecedenceGraph", "gap_bounds", "max_gap", "max_gap_timing", "node_times"]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

#: An edge into a node: (source node, shortest duration, longest duration) in seconds.
Edge = tuple[int, float, float]

#: A path's edges from its newest end: (from, to, the rest of the path towards ``y``).
_Suffix = tuple[int, int, "_Suffix"] | None

#: Gaps closer than this (s), relative to the times involved, count as equal.
_TOL = 1e-9


@dataclass
class PrecedenceGraph:
    """A DAG of events: ``preds[v]`` are the edges into ``v``; node 0 is the origin (time 0).

    ``order`` (a topological order), ``anc`` (``anc[u, v]``: ``v`` is a proper ancestor of ``u``)
    and the bound table are derived on demand and kept.
    """

    preds: list[list[Edge]]
    _order: list[int] | None = field(default=None, init=False, repr=False)
    _anc: BoolArray | None = field(default=None, init=False, repr=False)
    _bounds: FloatArray | None = field(default=None, init=False, repr=False)
    #: Complete paths the searches evaluated (for the benchmarks).
    evaluated: int = field(default=0, init=False)

    @property
    def n(self) -> int:
        """Number of nodes, the origin included."""
        return len(self.preds)

    @property
    def order(self) -> list[int]:
        """A topological order (the origin first); ``ValueError`` on a cycle."""
        if self._order is None:
            succ: list[list[int]] = [[] for _ in range(self.n)]
            indeg = [0] * self.n
            for v, edges in enumerate(self.preds):
                for p, _, _ in edges:
                    succ[p].append(v)
                    indeg[v] += 1
            ready = [v for v in range(self.n) if indeg[v] == 0]
            out: list[int] = []
            while ready:
                v = ready.pop()
                out.append(v)
                for w in succ[v]:
                    indeg[w] -= 1
                    if indeg[w] == 0:
                        ready.append(w)
            if len(out) != self.n:
                raise ValueError("the precedence graph has a cycle")
            self._order = out
        return self._order

    @property
    def anc(self) -> BoolArray:
        """``anc[u, v]``: ``v`` is a proper ancestor of ``u`` (some path leads from ``v`` to ``u``)."""
        if self._anc is None:
            anc = np.zeros((self.n, self.n), dtype=np.bool_)
            for v in self.order:
                for p, _, _ in self.preds[v]:
                    anc[v] |= anc[p]
                    anc[v, p] = True
            self._anc = anc
        return self._anc

    @property
    def bounds(self) -> FloatArray:
        """The table ``U`` of :func:`gap_bounds`, computed once."""
        if self._bounds is None:
            self._bounds = gap_bounds(self)
        return self._bounds

    def simulate(self, durations: dict[tuple[int, int], float], upto: int) -> float:
        """``t_upto`` when edge ``(p, v)`` lasts ``durations.get((p, v))``, else its ``lo``."""
        anc = self.anc[upto]
        t: dict[int, float] = {0: 0.0}
        for v in self.order:
            if v == 0 or not (anc[v] or v == upto):
                continue
            t[v] = max(t[p] + durations.get((p, v), lo) for p, lo, _ in self.preds[v])
        return t[upto]


def gap_bounds(g: PrecedenceGraph) -> FloatArray:
    """``U[u, v] >= max over all durations of (t_v - t_u)`` for every pair (module docstring, 2).

    Rows in topological order: the ancestors' entries of row ``u`` come from the rows of ``u``'s
    inputs (vectorised), the others by a longest-path pass along the row.  The pass is the
    table's cost (a network asks for a table per question of the drift bisection), so it runs
    over a list made once per graph, with the single input of a chain event written out (most
    events have one): each entry is still ``max over inputs of (row[p] + hi)``, the same floats.
    """
    n = g.n
    order = g.order
    anc = g.anc
    preds = g.preds
    table = np.full((n, n), -np.inf)
    along: list[tuple[int, int, float, list[tuple[int, float]] | None]] = []
    for v in order:
        edges = preds[v]
        if len(edges) == 1:
            along.append((v, edges[0][0], edges[0][2], None))
        else:
            along.append((v, -1, 0.0, [(p, hi) for p, _, hi in edges]))
    for u in order:
        edges = preds[u]
        # The origin has no inputs; its row is all exact (longest hi paths).
        if len(edges) == 1:
            row = (table[edges[0][0]] - edges[0][1]).tolist()
        elif edges:
            rows = table[[q for q, _, _ in edges]] - np.array([lo for _, lo, _ in edges])[:, None]
            row = rows.min(axis=0).tolist()
        else:
            row = [-np.inf] * n
        row[u] = 0.0
        skip = anc[u].tolist()
        skip[u] = True
        for v, p, hi, inputs in along:
            if skip[v]:
                continue
            if inputs is None:
                row[v] = row[p] + hi
            else:
                row[v] = max([row[q] + h for q, h in inputs])
        table[u] = row
    return table


def max_gap(g: PrecedenceGraph, x: int, y: int) -> float:
    """The largest ``t_y - t_x`` over all durations, exactly (module docstring, 1 and 3).

    A path to ``y`` leaves ``x``'s ancestors for the last time at some node ``w`` (``x`` itself
    included); after ``w`` its edges do not feed ``t_x``, so the best path is the best value
    ``E(w)`` of a path to ``w`` plus the longest ``hi`` path from ``w`` to ``y`` outside the
    ancestors (one backward pass).  Only the ``E(w)`` need a search, each once, best bound first.
    """
    return max_gap_timing(g, x, y)[0]


def max_gap_timing(g: PrecedenceGraph, x: int, y: int) -> tuple[float, dict[tuple[int, int], float]]:
    """:func:`max_gap` and a timing that attains it: the edges of the best path, each at its
    ``hi`` (every other edge at its ``lo``; module docstring, 1).  Same search, same value."""
    if x == y:
        return 0.0, {}
    inside = g.anc[x].copy()
    inside[x] = True
    if inside[y]:
        found = _best_path_value(g, x, y, -np.inf)
        assert found is not None
        return found[0], _raised(g, found[1])
    front, front_succ, succ = _tails(g, inside, y)
    bound = g.bounds[x]
    tol = _TOL * (1.0 + abs(float(bound[y])))
    best = -np.inf
    best_path: tuple[int, _Suffix] | None = None
    for w in sorted(front, key=lambda w: -(bound[w] + front[w])):
        if bound[w] + front[w] <= best + tol:
            break
        e = _best_path_value(g, x, w, best - front[w])
        if e is not None and e[0] + front[w] > best:
            best = e[0] + front[w]
            best_path = (w, e[1])
    if best_path is None:
        return float(best), {}
    w, head = best_path
    raised = _raised(g, head)
    raised.update(_raised(g, _tail_path(w, front_succ[w], succ, y)))
    return float(best), raised


def _tails(
    g: PrecedenceGraph, inside: BoolArray, y: int
) -> tuple[dict[int, float], dict[int, int], dict[int, int]]:
    """Longest hi paths back from ``y`` through nodes outside ``inside`` (``x``'s ancestors and
    ``x``), and into the frontier: the frontier's values, and each node's next node on its
    longest path to ``y`` (from the frontier, and outside)."""
    tail: dict[int, float] = {y: 0.0}
    front: dict[int, float] = {}
    succ: dict[int, int] = {}
    front_succ: dict[int, int] = {}
    for v in reversed(g.order):
        if v not in tail:
            continue
        for p, _, hi in g.preds[v]:
            into, nxt = (front, front_succ) if inside[p] else (tail, succ)
            cand = tail[v] + hi
            if cand > into.get(p, -np.inf):
                into[p] = cand
                nxt[p] = v
    return front, front_succ, succ


def _tail_path(w: int, first: int, succ: dict[int, int], y: int) -> _Suffix:
    """The path ``w -> first -> succ[first] -> ... -> y`` as a suffix."""
    nodes = [w, first]
    while nodes[-1] != y:
        nodes.append(succ[nodes[-1]])
    suffix: _Suffix = None
    for p, q in reversed(list(itertools.pairwise(nodes))):
        suffix = (p, q, suffix)
    return suffix


def _best_path_value(g: PrecedenceGraph, x: int, w: int, floor: float) -> tuple[float, _Suffix] | None:
    """``max over paths P from the origin to w of hi(P) - t_x(d^P)`` for an ancestor ``w`` of
    ``x`` (or ``x``), if it exceeds ``floor`` (else ``None``), with that path's edges: branch and
    bound backwards from ``w``.  A partial path ``S`` from ``v`` is worth at most ``hi(S) + U(x, v)`` and at most
    ``hi(S) + L(v) - t_x(d^S)`` (``L(v)``: the longest ``hi`` path to ``v``; completing ``S``
    only raises ``t_x``)."""
    if w == x:  # the longest hi path to x makes x exactly that late
        return (0.0, _path_along_bounds(g, g.bounds[0], x)[1]) if floor < 0.0 else None
    bound = g.bounds[x]
    longest = g.bounds[0]
    ub = float(bound[w])
    tol = _TOL * (1.0 + abs(ub))
    best = floor
    found: _Suffix | None = None
    have = False
    # The path the bounds point to first: where they are tight (nearly always) it is the answer,
    # and otherwise its value starts the search.
    hi_sum, suffix = _path_along_bounds(g, bound, w)
    g.evaluated += 1
    greedy = hi_sum - g.simulate(_raised(g, suffix), x)
    if greedy > floor:
        best, found, have = greedy, suffix, True
        if best >= ub - tol:
            return float(best), found
    stack: list[tuple[int, float, _Suffix]] = [(w, 0.0, None)]
    while stack:
        v, hi_sum, suffix = stack.pop()
        if hi_sum + bound[v] <= best + tol:
            continue
        g.evaluated += 1
        value_ub = hi_sum + float(longest[v]) - g.simulate(_raised(g, suffix), x)
        if value_ub <= best + tol:
            continue
        if v == 0:  # a complete path: the bound is its value
            best, found, have = value_ub, suffix, True
            if best >= ub - tol:
                break
            continue
        children = sorted(g.preds[v], key=lambda e: hi_sum + e[2] + bound[e[0]])
        for p, _, hi in children:
            stack.append((p, hi_sum + hi, (p, v, suffix)))
    return (float(best), found) if have else None


def _path_along_bounds(g: PrecedenceGraph, bound: FloatArray, w: int) -> tuple[float, _Suffix]:
    """The path to ``w`` that follows the best bound back from ``w``: its ``hi`` and its edges."""
    v, hi_sum = w, 0.0
    suffix: _Suffix = None
    while v != 0:
        p, _, hi = max(g.preds[v], key=lambda e: e[2] + bound[e[0]])
        v, hi_sum, suffix = p, hi_sum + hi, (p, v, suffix)
    return hi_sum, suffix


def _raised(g: PrecedenceGraph, suffix: _Suffix) -> dict[tuple[int, int], float]:
    """The edges of a partial path, each at its ``hi``."""
    out: dict[tuple[int, int], float] = {}
    while suffix is not None:
        p, q, suffix = suffix
        out[(p, q)] = next(h for pp, _, h in g.preds[q] if pp == p)
    return out


def check_graph(preds: Sequence[Sequence[Edge]]) -> PrecedenceGraph:
    """A :class:`PrecedenceGraph` from edge lists, parallel edges merged (``ValueError`` if two
    parallel edges differ: the networks never build them)."""
    out: list[list[Edge]] = []
    for v, edges in enumerate(preds):
        seen: dict[int, Edge] = {}
        for e in edges:
            if e[0] in seen and seen[e[0]] != e:
                raise ValueError(f"node {v}: two different edges from node {e[0]}")
            seen[e[0]] = e
        out.append(list(seen.values()))
    return PrecedenceGraph(out)


def node_times(g: PrecedenceGraph, durations: dict[tuple[int, int], float], targets: Sequence[int]) -> dict[int, float]:
    """The times of ``targets`` (and of their ancestors) when edge ``(p, v)`` lasts
    ``durations.get((p, v))``, else its ``lo``: one max-plus pass over their ancestors."""
    need = np.zeros(g.n, dtype=np.bool_)
    for x in targets:
        need |= g.anc[x]
        need[x] = True
    t: dict[int, float] = {0: 0.0}
    for v in g.order:
        if v == 0 or not need[v]:
            continue
        t[v] = max(t[p] + durations.get((p, v), lo) for p, lo, _ in g.preds[v])
    return t
