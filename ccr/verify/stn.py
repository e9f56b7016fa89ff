"""The simple temporal network of a show under timing drift, and exact questions about it.

The model (DESIGN.md, "Verification"; ``docs/verification.md``, "Timing"): every robot is a chain
of *steps*.  A timed step of nominal duration ``d`` takes any time in ``[d(1-e), d(1+e)]`` (``e``
is the robot's drift), independently of every other step; a ``wait`` is timed by the robot's own
clock (a crystal, good to 1e-4) and is exact unless the caller says otherwise.  A barrier step is
an AND-join: the robots named by the barrier stand still from their arrival until the release,
which is the latest arrival.  The show starts for every robot at time 0.

Every event time is a max-plus expression of the step durations, monotone in each, so the earliest
and latest times of every event are single simulations with all durations at their minimum or
maximum (:meth:`TimingNetwork.earliest`, :meth:`TimingNetwork.latest`).

Questions that relate two robots ("can robot A be inside interval a while robot B is inside
interval b?", "how long can a robot wait at a barrier?") are decided exactly on the *distance
graph* of Dechter, Meiri & Pearl (1991), restricted to the events the question depends on:

- A release ``r = max(a_i)`` is not a simple temporal constraint; the relaxation keeps ``r >= a_i``
  only.  If the relaxation is inconsistent (a negative cycle, found by Floyd-Warshall closure), so
  is the real network.
- A consistent relaxation yields a solution (the earliest one, variable by variable).  If every
  release in it equals its latest arrival, durations that produce exactly those times exist
  (clamp each arrival's slack into its band), so the answer is a real timing: a witness.
- Otherwise the first barrier whose release lies above all its arrivals is split on who arrives
  last: one child per participant ``k`` adding ``r <= a_k``.  The children cover the real
  semantics exactly, so depth-first search over them is a decision procedure.

Only the events that can influence the question enter the network: the chains back to the latest
``synchronize()`` of *all* robots before it (everything after such a barrier depends on the past
only through its release time) and the barriers reachable backwards from the question.

The longest gap between two events (:meth:`TimingNetwork.max_wait`, the summary's longest waits)
is not searched that way: it comes from the precedence graph of the stretch between two all-robot
barriers (:mod:`ccr.verify.precedence`: a bound table for every pair of events, by dynamic
programming, and a branch and bound over paths), built once per stretch and drift.  The same
bounds, and timings that shift one robot against the others, settle most overlap questions before
the search above: a sound "no", or a real timing as the witness.  Between the two, an overlap of
two intervals that each lie inside one stretch of their chain, neither waiting for the other's
robot, is decided exactly from two longest gaps of that graph
(:meth:`TimingNetwork._overlap_from_gaps`): no search, whatever the number of pairwise barriers.
"""

from __future__ import annotations

import bisect
import copy
import enum
import itertools
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Final, Literal

import networkx as nx
import numpy as np
import numpy.typing as npt

from ccr.defaults import DEFAULT_DRIFT
from ccr.verify.dbm import DBM, EPS, INF
from ccr.verify.precedence import PrecedenceGraph, check_graph, max_gap, max_gap_timing, node_times

FloatArray = npt.NDArray[np.float64]

__all__ = [
    "Event",
    "Schedule",
    "Step",
    "TimingNetwork",
    "Witness",
]

#: Grid and bisection steps of :meth:`TimingNetwork._overlap_when_shifted`.
_SHIFTS = 32
_BISECTIONS = 10

#: :meth:`TimingNetwork._overlap_from_gaps` decides only when the answer clears its conditions by
#: this much (s); closer calls go to the search, whose tolerances (1e-7 s per release, 1e-6 s at
#: a strict bound) are below it, so both decide every question they both decide alike.
_GAP_MARGIN = 1e-5
#: Interpolation steps of the witness between the two extreme timings of a stretch pair.
_WITNESS_STEPS = 60

#: Questions of one origin that a network without its epoch graph answers on their own causal
#: pasts before it builds the epoch graph (:meth:`TimingNetwork._gaps_locally`).  A past's graph
#: and its bound table cost a few milliseconds per question, the epoch graph's once 15-60 ms for
#: the benchmark's crowded 8 x 200 shows, after which a question is a look-up of its cached gap
#: range: a network of the drift bisection asks one or a few questions, the show's own network
#: tens of thousands.
_LOCAL_QUESTIONS = 4

#: Graph shapes a network family keeps (:class:`_Shape`): one bisection asks its question at up
#: to a dozen drifts in a row, and a shape of a few hundred nodes holds a few MB of indices.
_SHAPES = 16

#: An event: a robot and a boundary index in its chain (0 = show start, k = after its k-th step).
Event = tuple[str, int]
#: An occupancy interval of a robot: boundaries ``(p1, p2)``; ``p2 = None`` is "for ever".
Span = tuple[int, int | None]
#: A point inside a robot's chain: ``k + f`` is the fraction ``f`` of timed step ``k`` done.
#: Every stretch of a timed step drifts like the whole step (its share of the band), so an
#: interior point splits the step into two independent steps with proportional bands.
Position = float
#: An occupancy interval between two positions (``None``: for ever).
PosSpan = tuple[float, float | None]
#: An event at a position (integral positions are the chain's boundaries).
PosEvent = tuple[str, float]


def _interp(arr: FloatArray, x: float) -> float:
    """``arr`` (boundary values along a chain) at position ``x``, linear inside a step.

    Valid for prefix sums of durations and for the boundary times of a schedule: inside a timed
    step both grow linearly with the fraction done.
    """
    k = int(x)
    f = x - k
    if f <= 0.0:
        return float(arr[k])
    return float(arr[k] + f * (arr[k + 1] - arr[k]))


def _lower_at(nom: list[float], band: list[float], e: float, x: float) -> float:
    """``_interp(nom - e * band, x)`` from the two entries it reads: the same operations on each
    entry as the array (``TimingNetwork._plo``), so the same bits."""
    k = int(x)
    f = x - k
    v = nom[k] - e * band[k]
    return v if f <= 0.0 else v + f * ((nom[k + 1] - e * band[k + 1]) - v)


def _upper_at(nom: list[float], band: list[float], e: float, x: float) -> float:
    """``_interp(nom + e * band, x)`` (``TimingNetwork._phi``), as :func:`_lower_at`."""
    k = int(x)
    f = x - k
    v = nom[k] + e * band[k]
    return v if f <= 0.0 else v + f * ((nom[k + 1] + e * band[k + 1]) - v)


@dataclass(frozen=True, slots=True)
class Step:
    """One step of a robot's chain: timed (``nominal`` seconds, drifting or not) or a barrier.

    ``tag`` is the caller's label (which segment or trajectory piece the step is).
    """

    nominal: float = 0.0
    drifts: bool = True
    barrier: int | None = None
    tag: object = None

    @property
    def is_barrier(self) -> bool:
        """True for a barrier step."""
        return self.barrier is not None


@dataclass(frozen=True)
class Schedule:
    """Times of every event of one timing: ``boundary[r][k]`` and ``release[b]`` (s)."""

    boundary: dict[str, FloatArray]
    release: dict[int, float]
    arrivals: dict[int, dict[str, float]]

    @property
    def finish(self) -> float:
        """When the last robot finishes its chain."""
        return max((float(t[-1]) for t in self.boundary.values()), default=0.0)

    def time(self, ev: Event) -> float:
        """The time of event ``ev``."""
        return float(self.boundary[ev[0]][ev[1]])


@dataclass(frozen=True)
class Witness:
    """An admissible timing that answers a question: the times (s) of the queried events.

    The keys are the queried positions (:data:`PosEvent`; integral positions are chain
    boundaries, so a boundary :data:`Event` looks its time up directly)."""

    times: dict[PosEvent, float]
    splits: int = 0  # how many branch-and-bound nodes it took


@dataclass
class _Reduced:
    """The distance graph of the events a question depends on (node 0 is the origin)."""

    dbm: DBM
    node: dict[PosEvent, int]
    barriers: list[tuple[int, list[int]]]  # (release node, arrival nodes), in topological order
    origin_barrier: int | None = None
    stats: dict[str, int] = field(default_factory=dict)


class _Nodes:
    """Node numbers of the reduced distance graph: 0 is the origin, a barrier's release is one
    node for all its participants, any other position its own; numbered in order of asking."""

    def __init__(self, chains: dict[str, tuple[Step, ...]], start: dict[str, int]) -> None:
        self.chains = chains
        self.start = start
        self.node: dict[PosEvent, int] = {}
        self.release: dict[int, int] = {}
        self.count = 1

    def _new(self) -> int:
        self.count += 1
        return self.count - 1

    def of(self, r: str, p: float) -> int:
        """The node of position ``p`` of robot ``r``."""
        if p == self.start[r]:
            return 0
        # The step that ends at (or contains) position p; a fraction lies in a timed step.
        prev = self.chains[r][math.ceil(p) - 1]
        if prev.barrier is not None:
            b = prev.barrier
            if b not in self.release:
                self.release[b] = self._new()
            return self.release[b]
        key = (r, p)
        if key not in self.node:
            self.node[key] = self._new()
        return self.node[key]

    def find(self, r: str, p: float) -> int | None:
        """The node of position ``p`` of robot ``r`` if the graph has one (creates none)."""
        if p == self.start[r]:
            return 0
        if p < self.start[r]:
            return None
        prev = self.chains[r][math.ceil(p) - 1]
        if prev.barrier is not None:
            return self.release.get(prev.barrier)
        return self.node.get((r, p))


@dataclass
class _GapPair:
    """What the precedence graph says about ``t_y - t_x`` for two of its nodes: its range
    ``[low, high]`` (exact, :func:`~ccr.verify.precedence.max_gap`), the raised edges of a timing
    at either end, and the timings between them already simulated: ``(mix, gap, t_x, t_y)``
    with the durations ``mix`` of the way from the ``low`` timing to the ``high`` one."""

    low: float
    high: float
    to_low: dict[tuple[int, int], float]
    to_high: dict[tuple[int, int], float]
    bands: dict[tuple[int, int], tuple[float, float]]
    samples: list[tuple[float, float, float, float]] = field(default_factory=list)


def _gap_pair(g: PrecedenceGraph, x: int, y: int) -> _GapPair:
    """The range of ``t_y - t_x`` on ``g``, with a timing at either end."""
    high, to_high = max_gap_timing(g, x, y)
    neg_low, to_low = max_gap_timing(g, y, x)
    bands = {(p, v): (lo, hi) for v in range(g.n) for p, lo, hi in g.preds[v] if (p, v) in to_high or (p, v) in to_low}
    return _GapPair(-neg_low, high, to_low, to_high, bands)


class _BoundSweep:
    """:func:`~ccr.verify.precedence.gap_bounds` of every graph of one shape, vectorised.

    The table's recurrences (``U(u, u) = 0``; ``U(u, v) = min over q -> u of U(q, v) - lo_qu``
    where ``v`` is a proper ancestor of ``u``; ``U(u, v) = max over p -> v of U(u, p) + hi_pv``
    elsewhere) read, for the entry ``(u, v)``, entries one edge back in ``u`` or in ``v``.  So
    every entry has a *depth*, the longest chain of such reads down to the diagonal, and all
    the entries of one depth are computed at once: per depth and direction one gather, add and
    reduction instead of a Python step per entry (a graph of ``L`` levels has about ``L``
    depths).  Each entry is the same sum or difference of the same two floats and a min or max
    over the same terms as in ``gap_bounds`` (a node's inputs are padded by repeating its first
    one, which changes neither), so the table is the same to the bit
    (``tests/verify/test_stn_shapes.py``).  The index arrays depend on the structure alone and
    are built once per shape; each drift only gathers its bands.
    """

    def __init__(self, g: PrecedenceGraph) -> None:
        n = self.n = g.n
        level = np.zeros(n, dtype=np.intp)
        for v in g.order:
            for p, _, _ in g.preds[v]:
                level[v] = max(level[v], level[p] + 1)
        width = self.width = max((len(e) for e in g.preds), default=0)
        inputs = np.zeros((n, max(width, 1)), dtype=np.intp)
        slot = np.zeros((n, max(width, 1)), dtype=np.intp)  # where each input's band is in the edge list
        k = 0
        for v, edges in enumerate(g.preds):
            if edges:
                m = len(edges)
                inputs[v] = [p for p, _, _ in edges] + [edges[0][0]] * (width - m)
                slot[v] = list(range(k, k + m)) + [k] * (width - m)
                k += m
        anc = g.anc
        fwd = ~anc
        np.fill_diagonal(fwd, False)
        fu, fv = np.nonzero(fwd)
        bu, bv = np.nonzero(anc)
        f_dst, f_src = fu * n + fv, fu[:, None] * n + inputs[fv]
        b_dst, b_src = bu * n + bv, inputs[bu] * n + bv[:, None]
        # Depths, in order of level sums (an entry reads only entries of smaller sums).
        step_f, step_b = level[fu] + level[fv], level[bu] + level[bv]
        depth = np.zeros(n * n, dtype=np.intp)
        of, ob = np.argsort(step_f, kind="stable"), np.argsort(step_b, kind="stable")
        top = int(max(step_f.max(initial=0), step_b.max(initial=0))) + 2
        at_f = np.searchsorted(step_f[of], np.arange(top)).tolist()
        at_b = np.searchsorted(step_b[ob], np.arange(top)).tolist()
        for (fa, fb), (ba, bb) in zip(itertools.pairwise(at_f), itertools.pairwise(at_b), strict=True):
            if fb > fa:
                i = of[fa:fb]
                depth[f_dst[i]] = np.maximum.reduce(depth[f_src[i]], axis=1) + 1
            if bb > ba:
                i = ob[ba:bb]
                depth[b_dst[i]] = np.maximum.reduce(depth[b_src[i]], axis=1) + 1
        d_f, d_b = depth[f_dst], depth[b_dst]
        of, ob = np.argsort(d_f, kind="stable"), np.argsort(d_b, kind="stable")
        self.f_dst, self.f_src, self.f_w = f_dst[of], f_src[of], slot[fv[of]]
        self.b_dst, self.b_src, self.b_w = b_dst[ob], b_src[ob], slot[bu[ob]]
        top = int(depth.max(initial=0)) + 2
        self.f_at = np.searchsorted(d_f[of], np.arange(1, top)).tolist()
        self.b_at = np.searchsorted(d_b[ob], np.arange(1, top)).tolist()

    def table(self, g: PrecedenceGraph) -> FloatArray:
        """The bound table of ``g`` (a graph of this shape)."""
        n = self.n
        flat = np.full(n * n, -np.inf)
        flat[:: n + 1] = 0.0
        if self.width == 0:
            return flat.reshape(n, n)
        lo = np.array([e[1] for edges in g.preds for e in edges])
        hi = np.array([e[2] for edges in g.preds for e in edges])
        f_w, b_w = hi[self.f_w], lo[self.b_w]
        f_dst, f_src, b_dst, b_src = self.f_dst, self.f_src, self.b_dst, self.b_src
        # The ufuncs' own reductions: ``ndarray.max`` adds a Python wrapper per call.
        most, least = np.maximum.reduce, np.minimum.reduce
        for (fa, fb), (ba, bb) in zip(itertools.pairwise(self.f_at), itertools.pairwise(self.b_at), strict=True):
            if fb > fa:
                flat[f_dst[fa:fb]] = most(flat[f_src[fa:fb]] + f_w[fa:fb], axis=1)
            if bb > ba:
                flat[b_dst[ba:bb]] = least(flat[b_src[ba:bb]] - b_w[ba:bb], axis=1)
        return flat.reshape(n, n)


class _SweptGraph(PrecedenceGraph):
    """A precedence graph of a :class:`_Shape`: its order and ancestors are the shape's, its
    bound table comes from the shape's :class:`_BoundSweep` (the same table)."""

    shape: _Shape

    @property
    def bounds(self) -> FloatArray:
        """The table ``U`` of :func:`~ccr.verify.precedence.gap_bounds`, computed once."""
        if self._bounds is None:
            self._bounds = self.shape.sweep.table(self)
        return self._bounds


class _Shape:
    """The structure of one precedence graph of a network: its nodes, chain edges (the robot and
    the two positions each spans), barrier edges and, once known, its topological order,
    ancestor table and bound sweep.  None of it depends on the drift (the nodes are events, an
    edge joins two events whatever its band), so every network of the family (``with_drift``)
    that builds the same graph shares it and computes only the bands."""

    def __init__(
        self, nodes: _Nodes, chain_edges: list[tuple[int, int, str, float, float]],
        bar_edges: list[tuple[int, list[int]]],
    ) -> None:
        self.nodes = nodes
        self.chain_edges = chain_edges
        self.bar_edges = bar_edges
        self._order: list[int] | None = None
        self._anc: npt.NDArray[np.bool_] | None = None
        self._sweep: _BoundSweep | None = None
        self._first: PrecedenceGraph | None = None

    def graph(self, bands: Sequence[tuple[float, float]]) -> PrecedenceGraph:
        """The graph with chain edge ``k`` in band ``bands[k]``: built as ``_precedence_graph``
        always built it (chain edges first, then each barrier's arrivals; parallel edges merged
        by :func:`check_graph`), so its edge lists are in the same order."""
        preds: list[list[tuple[int, float, float]]] = [[] for _ in range(self.nodes.count)]
        for (a, b_, _, _, _), (lo, hi) in zip(self.chain_edges, bands, strict=True):
            preds[b_].append((a, lo, hi))
        for rn, arrivals in self.bar_edges:
            preds[rn].extend((an, 0.0, 0.0) for an in arrivals)
        g = _SweptGraph(check_graph(preds).preds)
        g.shape = self
        if self._first is None:
            self._first = g
            self._order, self._anc = g.order, g.anc
        else:
            g._order, g._anc = self._order, self._anc
        return g

    @property
    def sweep(self) -> _BoundSweep:
        """The bound sweep of this shape (built on first use)."""
        if self._sweep is None:
            assert self._first is not None
            self._sweep = _BoundSweep(self._first)
        return self._sweep


def _events(a: str, span_a: PosSpan, b: str, span_b: PosSpan) -> list[PosEvent]:
    """The events of an overlap question: both starts, then the ends that exist."""
    (p1, p2), (q1, q2) = span_a, span_b
    events: list[PosEvent] = [(a, p1), (b, q1)]
    if p2 is not None:
        events.append((a, p2))
    if q2 is not None:
        events.append((b, q2))
    return events


class _Verdict(enum.Enum):
    UNDECIDED = "undecided"


#: :meth:`TimingNetwork._overlap_from_gaps` does not decide the question.
_UNDECIDED: Final = _Verdict.UNDECIDED


class _PerRobot(dict[str, FloatArray]):
    """A robot's array computed on first access (``make(robot)``), then kept."""

    def __init__(self, make: Callable[[str], FloatArray]) -> None:
        super().__init__()
        self._make = make

    def __missing__(self, robot: str) -> FloatArray:
        value = self[robot] = self._make(robot)
        return value


class TimingNetwork:
    """Robot chains of steps joined by barriers, each robot with its drift ``e``.

    ``barriers`` maps each barrier id to its participants; each participant's chain holds exactly
    one step for it.  Raises ``ValueError`` if the barriers cannot be ordered (a deadlock).
    """

    def __init__(
        self,
        chains: Mapping[str, Sequence[Step]],
        barriers: Mapping[int, Sequence[str]],
        drift: Mapping[str, float] | float = DEFAULT_DRIFT,
        wait_drift: bool = False,
    ) -> None:
        self.robots: tuple[str, ...] = tuple(chains)
        self.chains: dict[str, tuple[Step, ...]] = {r: tuple(c) for r, c in chains.items()}
        self.participants: dict[int, tuple[str, ...]] = {b: tuple(p) for b, p in barriers.items()}
        if isinstance(drift, Mapping):
            self.drift: dict[str, float] = {r: float(drift.get(r, DEFAULT_DRIFT)) for r in self.robots}
        else:
            self.drift = dict.fromkeys(self.robots, float(drift))
        self.wait_drift = wait_drift
        self.barpos: dict[int, dict[str, int]] = {b: {} for b in self.participants}
        for r, chain in self.chains.items():
            for i, st in enumerate(chain):
                if st.barrier is not None:
                    if st.barrier not in self.barpos:
                        raise ValueError(f"{r}: step {i} names unknown barrier {st.barrier}")
                    self.barpos[st.barrier][r] = i
        for b, parts in self.participants.items():
            if set(parts) != set(self.barpos[b]):
                raise ValueError(f"barrier {b}: participants {parts} disagree with the chains")
        g = nx.DiGraph()
        g.add_nodes_from(self.participants)
        for chain in self.chains.values():
            bs = [st.barrier for st in chain if st.barrier is not None]
            g.add_edges_from(itertools.pairwise(bs))
        try:
            self.order: tuple[int, ...] = tuple(nx.lexicographical_topological_sort(g))
        except nx.NetworkXUnfeasible as exc:
            raise ValueError("the barriers cannot be ordered: the show would deadlock") from exc
        self._rank = {b: k for k, b in enumerate(self.order)}
        everyone = set(self.robots)
        self.full_barriers: tuple[int, ...] = tuple(b for b in self.order if set(self.participants[b]) == everyone)
        self._bar_steps: dict[str, npt.NDArray[np.int64]] = {
            r: np.array([i for i, st in enumerate(c) if st.is_barrier], dtype=np.int64) for r, c in self.chains.items()
        }
        self._bar_list: dict[str, list[int]] = {r: steps.tolist() for r, steps in self._bar_steps.items()}
        #: Per robot, the boundary just after each all-robot barrier, in their order (:meth:`_origin`).
        self._full_after: dict[str, list[int]] = {
            r: [self.barpos[b][r] + 1 for b in self.full_barriers] for r in self.robots
        }
        # Structure only, so shared with every network of another drift (with_drift).
        self._origin_starts: dict[int, tuple[dict[str, int], int | None]] = {}
        #: The shapes of the precedence graphs built lately (:class:`_Shape`), shared the same way:
        #: the drift bisection asks one question at a dozen drifts, each a network of its own.
        self._shapes: dict[tuple[object, ...], _Shape] = {}
        self._prefix_cache: dict[str, tuple[list[float], list[float]]] = {}
        self.nominal_d: dict[str, FloatArray] = {
            r: np.array([0.0 if st.is_barrier else st.nominal for st in c], dtype=np.float64)
            for r, c in self.chains.items()
        }
        # Which steps drift: timed steps, and waits only when asked (they run on the robot's clock).
        self._band_mask: dict[str, FloatArray] = {
            r: np.array(
                [0.0 if st.is_barrier or (not st.drifts and not wait_drift) else 1.0 for st in c],
                dtype=np.float64,
            )
            for r, c in self.chains.items()
        }
        self._set_bands()

    def _set_bands(self) -> None:
        """Derive the duration bands and their prefix sums from ``drift``.

        Per robot on first use (:class:`_PerRobot`): a network of the drift bisection answers a
        question or two about two robots, and computing every robot's arrays made each such
        network cost as much as the whole show.
        """
        drift, nominal, mask = self.drift, self.nominal_d, self._band_mask
        self.lo: dict[str, FloatArray] = _PerRobot(lambda r: nominal[r] * (1.0 - mask[r] * drift[r]))
        self.hi: dict[str, FloatArray] = _PerRobot(lambda r: nominal[r] * (1.0 + mask[r] * drift[r]))
        if not hasattr(self, "_pnom"):
            self._pnom = {r: np.concatenate([[0.0], np.cumsum(self.nominal_d[r])]) for r in self.robots}
            self._pband = {
                r: np.concatenate([[0.0], np.cumsum(self.nominal_d[r] * self._band_mask[r])]) for r in self.robots
            }
        # Prefix sums of the bounds from those of the plan and of the drifting part: no cumulative
        # sum per derived network (the drift bisection builds many).
        pnom, pband = self._pnom, self._pband
        self._plo: dict[str, FloatArray] = _PerRobot(lambda r: pnom[r] - drift[r] * pband[r])
        self._phi: dict[str, FloatArray] = _PerRobot(lambda r: pnom[r] + drift[r] * pband[r])
        # The plan itself does not depend on the drift: only the bounds are recomputed.
        for name in ("earliest", "latest"):
            self.__dict__.pop(name, None)
        self._shift_cache: dict[str, list[Schedule]] = {}
        # A new dict, not cleared: a network from with_drift shares its parent's __dict__ values.
        self._gap_graphs: dict[int, tuple[PrecedenceGraph, _Nodes]] = {}
        self._gap_pairs: dict[tuple[int, int, int], _GapPair] = {}
        self._local_asked: dict[int, int] = {}

    def _prefix_lists(self, r: str) -> tuple[list[float], list[float]]:
        """The plan's prefix sums of ``r``'s durations and of their drifting part, as lists (for
        the closed form's few entries; the bounds' arrays are ``nominal -/+ drift * band``)."""
        got = self._prefix_cache.get(r)
        if got is None:
            got = self._prefix_cache[r] = (self._pnom[r].tolist(), self._pband[r].tolist())
        return got

    # --- derived networks ---------------------------------------------------------------------

    def with_drift(self, drift: Mapping[str, float] | float) -> TimingNetwork:
        """The same chains and barriers under another drift (shares the structure: cheap)."""
        self.nominal  # noqa: B018 - computed once here, shared by every derived network
        other = copy.copy(self)
        other.__dict__ = dict(self.__dict__)
        if isinstance(drift, Mapping):
            other.drift = {r: float(drift.get(r, self.drift[r])) for r in self.robots}
        else:
            other.drift = dict.fromkeys(self.robots, float(drift))
        other._set_bands()
        return other

    # --- simulation (max-plus) ----------------------------------------------------------------

    def simulate(self, durations: Mapping[str, FloatArray]) -> Schedule:
        """Event times when step ``i`` of robot ``r`` takes ``durations[r][i]`` (barriers: max)."""
        prefix = {r: np.concatenate([[0.0], np.cumsum(np.asarray(durations[r], dtype=np.float64))])
                  for r in self.robots}
        return self._simulate_prefix(prefix)

    def _simulate_prefix(self, prefix: Mapping[str, FloatArray]) -> Schedule:
        """:meth:`simulate` from prefix sums of the durations (``prefix[r][k]``: first ``k`` steps).

        Between two barriers a robot's times are its last release plus a difference of prefix
        sums: one vector operation per stretch instead of a cumulative sum per call, which is
        what made the many drift-scaled networks of the bisection expensive.
        """
        times = {r: np.zeros(len(c) + 1) for r, c in self.chains.items()}
        pos = dict.fromkeys(self.robots, 0)
        release: dict[int, float] = {}
        arrivals: dict[int, dict[str, float]] = {}

        def advance(r: str, upto: int) -> None:
            p = pos[r]
            if upto > p:
                pr = prefix[r]
                times[r][p + 1 : upto + 1] = times[r][p] + (pr[p + 1 : upto + 1] - pr[p])
            pos[r] = upto

        for b in self.order:
            arr: dict[str, float] = {}
            for r, s in self.barpos[b].items():
                advance(r, s)
                arr[r] = float(times[r][s])
            rel = max(arr.values())
            for r, s in self.barpos[b].items():
                times[r][s + 1] = rel
                pos[r] = s + 1
            release[b] = rel
            arrivals[b] = arr
        for r, c in self.chains.items():
            advance(r, len(c))
        return Schedule(times, release, arrivals)

    @cached_property
    def nominal(self) -> Schedule:
        """Every step at its nominal duration (the plan)."""
        return self.simulate(self.nominal_d)

    @cached_property
    def earliest(self) -> Schedule:
        """Every step at its shortest: the earliest time of every event (monotonicity)."""
        return self._simulate_prefix(self._plo)

    @cached_property
    def latest(self) -> Schedule:
        """Every step at its longest: the latest time of every event."""
        return self._simulate_prefix(self._phi)

    # --- the reduced distance graph -----------------------------------------------------------

    def _origin(self, events: Iterable[PosEvent]) -> tuple[dict[str, int], int | None]:
        """Start boundary of each robot: after the latest all-robot barrier before ``events``.

        The start dict is shared between questions of the same origin (built once): callers
        read it and must not change it.
        """
        first: dict[str, float] = {}
        for r, p in events:
            first[r] = min(first.get(r, p), p)
        # A robot's boundaries after the all-robot barriers grow along the barriers' order, so
        # the barriers that every event comes after are a prefix of that order: per robot a
        # bisection, the origin the last barrier of the shortest prefix.
        after = self._full_after
        k = min((bisect.bisect_right(after[r], p) for r, p in first.items()), default=len(self.full_barriers))
        got = self._origin_starts.get(k)
        if got is None:
            if k == 0:
                got = (dict.fromkeys(self.robots, 0), None)
            else:
                b = self.full_barriers[k - 1]
                got = ({r: self.barpos[b][r] + 1 for r in self.robots}, b)
            self._origin_starts[k] = got
        return got

    def _needed(self, events: Sequence[PosEvent], start: dict[str, int]) -> dict[str, float]:
        """How far each robot's chain matters: up to ``events`` and, backwards, every barrier
        that one of them depends on (with all its participants up to it)."""
        need: dict[str, float] = {}
        for r, p in events:
            need[r] = max(need.get(r, p), p)
        done: dict[str, float] = {r: float(start[r]) for r in self.robots}
        work = list(need)
        while work:
            r = work.pop()
            steps = self._bar_steps[r]
            lo_i = int(np.searchsorted(steps, done[r]))
            hi_i = int(np.searchsorted(steps, need[r]))
            done[r] = max(done[r], need[r])
            for s in steps[lo_i:hi_i]:
                b = self.chains[r][int(s)].barrier
                assert b is not None
                for c, sc in self.barpos[b].items():
                    if need.get(c, -1) < sc + 1:
                        need[c] = sc + 1
                        work.append(c)
        return need

    def _edge_shape(
        self, events: Sequence[PosEvent], start: dict[str, int], need: dict[str, float], nodes: _Nodes
    ) -> tuple[list[tuple[int, int, str, float, float]], dict[int, list[int]]]:
        """The chain edges ``(from, to, robot, p, q)`` of the needed stretches (the stretch of
        ``robot``'s chain between positions ``p`` and ``q``) and, per barrier, its arrival nodes:
        the structure of the graph, the same under every drift."""
        chain_edges: list[tuple[int, int, str, float, float]] = []
        bar_edges: dict[int, list[int]] = {}
        for r, top in need.items():
            if top < start[r]:
                continue
            steps = self._bar_steps[r]
            bs = steps[(steps >= start[r]) & (steps < top)]
            pts: set[float] = {start[r], top}
            pts.update(int(s) for s in bs)
            pts.update(int(s) + 1 for s in bs)
            pts.update(p for rr, p in events if rr == r)
            ordered = sorted(pts)
            for p, q in itertools.pairwise(ordered):
                np_, nq = nodes.of(r, p), nodes.of(r, q)
                st = self.chains[r][int(p)]
                if q == p + 1 and st.barrier is not None:
                    bar_edges.setdefault(st.barrier, []).append(np_)
                else:
                    chain_edges.append((np_, nq, r, p, q))
        return chain_edges, bar_edges

    def _chain_bands(self, chain_edges: Sequence[tuple[int, int, str, float, float]]) -> list[tuple[float, float]]:
        """The band ``(lo, hi)`` of each chain edge under this network's drift: the differences of
        the bounds' prefix sums at its ends, each entry as ``_plo``/``_phi`` hold it
        (:func:`_lower_at`), so the same bits as ``_interp`` on those arrays."""
        out: list[tuple[float, float]] = []
        drift = self.drift
        for _, _, r, p, q in chain_edges:
            nom, band = self._prefix_lists(r)
            e = drift[r]
            out.append((_lower_at(nom, band, e, q) - _lower_at(nom, band, e, p),
                        _upper_at(nom, band, e, q) - _upper_at(nom, band, e, p)))
        return out

    def _edges(
        self, events: Sequence[PosEvent], start: dict[str, int], need: dict[str, float], nodes: _Nodes
    ) -> tuple[list[tuple[int, int, float, float]], dict[int, list[int]]]:
        """The chain edges ``(from, to, lo, hi)`` of the needed stretches and, per barrier, its
        arrival nodes."""
        shape, bar_edges = self._edge_shape(events, start, need, nodes)
        bands = self._chain_bands(shape)
        return [(a, b_, lo, hi) for (a, b_, _, _, _), (lo, hi) in zip(shape, bands, strict=True)], bar_edges

    def _reduce(self, events: Sequence[PosEvent]) -> _Reduced:
        """The distance graph over the origin, the needed barriers and ``events``."""
        start, origin = self._origin(events)
        need = self._needed(events, start)
        nodes = _Nodes(self.chains, start)
        chain_edges, bar_edges = self._edges(events, start, need, nodes)
        for ev in events:
            nodes.node[ev] = nodes.of(*ev)
        n = nodes.count
        v = np.full((n, n), INF)
        s = np.zeros((n, n), dtype=np.bool_)
        np.fill_diagonal(v, 0.0)
        for a, b_, lo, hi in chain_edges:
            # t_b - t_a in [lo, hi]
            v[b_, a] = min(v[b_, a], hi)
            v[a, b_] = min(v[a, b_], -lo)
        barriers: list[tuple[int, list[int]]] = []
        for b in sorted(bar_edges, key=self._rank.__getitem__):
            rn = nodes.release[b]
            for an in bar_edges[b]:
                v[an, rn] = min(v[an, rn], 0.0)  # arrival <= release
            barriers.append((rn, bar_edges[b]))
        # Every event happens at or after the origin (chains have non-negative durations).
        v[0, :] = np.minimum(v[0, :], 0.0)
        dbm = DBM(v, s).canonicalize()
        return _Reduced(dbm, nodes.node, barriers, origin, stats={"nodes": n, "barriers": len(barriers)})

    # --- exact questions ----------------------------------------------------------------------

    def can_overlap(self, a: str, span_a: Span, b: str, span_b: Span, *, prefilter: bool = True) -> Witness | None:
        """Can ``a`` be strictly inside ``span_a`` while ``b`` is strictly inside ``span_b``?

        Spans are boundary indices ``(p1, p2)`` of the robots' chains (``p2 = None``: for ever);
        the occupancy is the open interval between the two events, so two intervals that only
        touch do not overlap.  Returns a :class:`Witness` (the times of the four events in an
        admissible timing where the intervals overlap) or ``None`` when no timing does.
        ``prefilter=False`` skips the necessary conditions from the earliest and latest schedules
        (same answer; for a network built for a few questions, where two simulations of the whole
        show would cost more than the questions).
        """
        return self.can_overlap_at(a, span_a, b, span_b, prefilter=prefilter)

    def can_overlap_at(
        self, a: str, span_a: PosSpan, b: str, span_b: PosSpan, *, prefilter: bool = True
    ) -> Witness | None:
        """:meth:`can_overlap` between positions (:data:`Position`) inside the chains.

        The answer is exact for the model in which every stretch of a timed step, not only the
        whole step, takes between ``(1 - e)`` and ``(1 + e)`` of its planned time; at integral
        positions it is :meth:`can_overlap`.  The witness's keys are the queried positions.
        """
        events = _events(a, span_a, b, span_b)
        if prefilter:
            cheap = self._prefiltered(events, a, span_a, b, span_b)
        else:
            # Yes or no for the candidate search, the near misses and the drift bisection.  With
            # no barrier between the last all-robot one and the events (nearly every question
            # of a show synchronized by all robots) the closed form is exact and costs a few
            # look-ups; the gap decision would first build the question's precedence graph.
            # Its witness differs from the gap decision's, but callers of this path keep none.
            fast = self._overlap_without_barriers(a, span_a, b, span_b, events)
            if fast is None or isinstance(fast, Witness):
                return fast
            # A network of the drift bisection: the gap decision's bound table costs far less
            # than one search (its whole-show simulations are what the flag avoids).
            cheap = self._overlap_from_gaps(a, span_a, b, span_b, local=None)
            if cheap is _UNDECIDED:
                return self._overlap_by_search(a, span_a, b, span_b, closed_form=False)
        if cheap is not _UNDECIDED:
            return cheap
        return self._overlap_by_search(a, span_a, b, span_b)

    def _gaps_locally(self, origin: int | None) -> bool:
        """Whether the gap decision of a question without the prefilter should build the graph of
        the question's own past (``True``) or use its stretch's epoch graph: the first
        :data:`_LOCAL_QUESTIONS` of an origin go to their pasts unless the epoch graph exists
        already.  Both give the same gap ranges (:meth:`_overlap_from_gaps`), so the choice only
        moves the cost."""
        key = -1 if origin is None else origin
        if key in self._gap_graphs:
            return False
        asked = self._local_asked.get(key, 0)
        self._local_asked[key] = asked + 1
        return asked < _LOCAL_QUESTIONS

    def _overlap_by_search(
        self, a: str, span_a: PosSpan, b: str, span_b: PosSpan, *, closed_form: bool = True
    ) -> Witness | None:
        """The exact answer without the shortcuts in front of it: the closed form when no barrier
        lies between, else the depth-first search on the distance graph (the reference the
        shortcuts are tested against).  ``closed_form=False``: the caller knows it does not
        apply."""
        (p1, p2), (q1, q2) = span_a, span_b
        events = _events(a, span_a, b, span_b)
        fast = self._overlap_without_barriers(a, span_a, b, span_b, events) if closed_form else False
        if fast is None or isinstance(fast, Witness):
            return fast
        red = self._reduce(events)
        dbm = red.dbm.copy()
        u1, v1 = red.node[(a, p1)], red.node[(b, q1)]
        # Open intervals meet iff each starts before the other ends and neither is empty.
        if q2 is not None:
            dbm.constrain(u1, red.node[(b, q2)], 0.0, strict=True)
            dbm.constrain(v1, red.node[(b, q2)], 0.0, strict=True)
        if p2 is not None:
            dbm.constrain(v1, red.node[(a, p2)], 0.0, strict=True)
            dbm.constrain(u1, red.node[(a, p2)], 0.0, strict=True)
        found = _search_feasible(dbm, red.barriers)
        if found is None:
            return None
        sol, splits = found
        # Times in the reduced graph count from the origin barrier; any admissible release of it
        # will do for the witness, so report them from its nominal release.
        base = 0.0 if red.origin_barrier is None else self.nominal.release[red.origin_barrier]
        return Witness({ev: base + float(sol[red.node[ev]]) for ev in events}, splits)

    def _prefiltered(
        self, events: Sequence[PosEvent], a: str, span_a: PosSpan, b: str, span_b: PosSpan
    ) -> Witness | Literal[_Verdict.UNDECIDED] | None:
        """The cheap answers before the search, each exact where it answers: a sound "no" from
        the gap bounds, the decision from two longest gaps, a timing that shifts one robot."""
        (p1, p2), (q1, q2) = span_a, span_b
        if self._ruled_out(events, (a, p1), (a, p2), (b, q1), (b, q2)):
            return None
        decided = self._overlap_from_gaps(a, span_a, b, span_b)
        if decided is not _UNDECIDED:
            return decided
        seen = self._overlap_when_shifted(events, span_a, span_b)
        return _UNDECIDED if seen is None else seen

    def _shifted(self, a: str, f: float) -> Schedule:
        """The admissible timing with ``a``'s steps at fraction ``f`` of their band and every
        other robot's at ``1 - f``: from ``a`` earliest against everyone (``f = 0``) to ``a``
        latest (``f = 1``), continuously."""
        prefix = {r: self._phi[r] - f * (self._phi[r] - self._plo[r]) for r in self.robots}
        prefix[a] = self._plo[a] + f * (self._phi[a] - self._plo[a])
        return self._simulate_prefix(prefix)

    def _shifts(self, a: str) -> list[Schedule]:
        """:meth:`_shifted` at ``f = k / _SHIFTS`` (built once per robot and drift)."""
        if a not in self._shift_cache:
            self._shift_cache[a] = [self._shifted(a, k / _SHIFTS) for k in range(_SHIFTS + 1)]
        return self._shift_cache[a]

    def _overlap_when_shifted(self, events: Sequence[PosEvent], span_a: PosSpan, span_b: PosSpan) -> Witness | None:
        """A witness among the timings that shift ``a`` against everyone else (:meth:`_shifted`).

        Along the shift the gap between the two intervals' midpoints changes continuously, so
        where it changes sign the intervals overlap unless they are very short next to how fast
        the shift moves them: the grid is checked, then a sign change is bisected.  Cheap
        witnesses before any search; ``None`` says nothing."""
        a, b = events[0][0], events[1][0]
        (p1, p2), (q1, q2) = span_a, span_b
        if a == b or p2 is None or q2 is None:
            return None

        def meet(sched: Schedule) -> tuple[bool, float]:
            u1, u2 = _interp(sched.boundary[a], p1), _interp(sched.boundary[a], p2)
            v1, v2 = _interp(sched.boundary[b], q1), _interp(sched.boundary[b], q2)
            ok = u1 < v2 - EPS and v1 < u2 - EPS and u1 < u2 - EPS and v1 < v2 - EPS
            return ok, (u1 + u2) - (v1 + v2)

        def witness(sched: Schedule) -> Witness:
            return Witness({ev: _interp(sched.boundary[ev[0]], ev[1]) for ev in events}, 0)

        grid = self._shifts(a)
        prev: tuple[float, float] | None = None
        for k, sched in enumerate(grid):
            ok, mid = meet(sched)
            if ok:
                return witness(sched)
            f = k / _SHIFTS
            if prev is not None and (prev[1] > 0.0) != (mid > 0.0):
                lo, hi, s_lo = prev[0], f, prev[1]
                for _ in range(_BISECTIONS):
                    m = (lo + hi) / 2.0
                    sched_m = self._shifted(a, m)
                    ok, mid_m = meet(sched_m)
                    if ok:
                        return witness(sched_m)
                    if (mid_m > 0.0) == (s_lo > 0.0):
                        lo, s_lo = m, mid_m
                    else:
                        hi = m
                return None
            prev = (f, mid)
        return None

    def _ruled_out(
        self, events: Sequence[PosEvent], u1: PosEvent, u2: tuple[str, float | None],
        v1: PosEvent, v2: tuple[str, float | None],
    ) -> bool:
        """Necessary conditions for ``(u1, u2)`` and ``(v1, v2)`` to overlap, cheap and usually
        decisive: ``v1`` can come before ``u2`` and ``u1`` before ``v2``, judged from the event
        bounds of the whole show and then from the gap bounds of the stretch's precedence graph
        (O(1) per question once its bound table exists).  ``True`` is a sound "no"."""
        early, late = self.earliest, self.latest
        for x, y in ((v1, u2), (u1, v2)):
            if y[1] is not None and _interp(early.boundary[x[0]], x[1]) >= _interp(late.boundary[y[0]], y[1]) - EPS:
                return True
        start, origin = self._origin(events)
        g, nodes = self._epoch_graph(origin, start)
        for x, y in ((v1, u2), (u1, v2)):
            if y[1] is None:
                continue
            gap = self._gap_bound(g, nodes, x, (y[0], y[1]))
            if gap is not None and gap <= EPS:
                return True
        return False

    def _gap_bound(self, g: PrecedenceGraph, nodes: _Nodes, x: PosEvent, y: PosEvent) -> float | None:
        """An upper bound on ``t(y) - t(x)`` from the bound table: each event lies on a chain
        edge between two graph nodes, ``t = t_a + d(a..event) = t_b - d(event..b)`` with both
        parts in their bands, so four combinations of the ends bound the gap (``None`` if an
        event lies outside the graph)."""
        ex, ey = self._bracket(nodes, x), self._bracket(nodes, y)
        if ex is None or ey is None:
            return None
        u = g.bounds
        (xa, xb, lx1, hx2), (ya, yb, hy1, ly2) = (ex[0], ex[1], ex[2], ex[5]), (ey[0], ey[1], ey[3], ey[4])
        return float(min(
            u[xa, ya] + hy1 - lx1,
            u[xa, yb] - ly2 - lx1,
            u[xb, ya] + hy1 + hx2,
            u[xb, yb] - ly2 + hx2,
        ))

    def _bracket(self, nodes: _Nodes, ev: PosEvent) -> tuple[int, int, float, float, float, float] | None:
        """The graph nodes before and after position ``ev`` on its robot's chain, and the bands
        ``(lo, hi)`` of the stretches from the first to ``ev`` and from ``ev`` to the second."""
        r, p = ev
        exact = nodes.find(r, p)
        if exact is not None:
            return exact, exact, 0.0, 0.0, 0.0, 0.0
        steps = self._bar_steps[r]
        k = int(np.searchsorted(steps, p))  # the next barrier step at or after p
        before = max(float(nodes.start[r]), float(steps[k - 1] + 1) if k > 0 else 0.0)
        after = float(steps[k]) if k < len(steps) else float(len(self.chains[r]))
        na, nb = nodes.find(r, before), nodes.find(r, after)
        if na is None or nb is None:
            return None
        plo, phi = self._plo[r], self._phi[r]
        return (
            na, nb,
            _interp(plo, p) - _interp(plo, before), _interp(phi, p) - _interp(phi, before),
            _interp(plo, after) - _interp(plo, p), _interp(phi, after) - _interp(phi, p),
        )

    def _overlap_without_barriers(
        self, a: str, span_a: PosSpan, b: str, span_b: PosSpan, events: list[PosEvent]
    ) -> Witness | bool | None:
        """The closed form when no barrier lies between the origin and the events.

        Then ``u1 = X``, ``u2 = X + p``, ``v1 = Y``, ``v2 = Y + q`` with independent interval
        sums, and the open intervals meet iff ``p, q > 0`` (at their largest) and
        ``[xl - yh, xh - yl]`` meets ``(-p_max, q_max)``.  Returns ``False`` when it does not apply.
        """
        start, origin = self._origin(events)
        (p1, p2), (q1, q2) = span_a, span_b
        bar_list = self._bar_list
        for r, top in ((a, p1 if p2 is None else p2), (b, q1 if q2 is None else q2)):
            steps = bar_list[r]
            k = bisect.bisect_left(steps, start[r])
            if k < len(steps) and steps[k] < top:
                return False
        # The bounds' prefix sums at the few entries needed, each as the network's arrays
        # (``_plo``/``_phi``) hold it (the same two operations per entry, so the same bits):
        # no array over the whole chain per question of a drift-scaled network.
        ea, eb = self.drift[a], self.drift[b]
        na, ba = self._prefix_lists(a)
        nb, bb = self._prefix_lists(b)
        sa, sb = start[a], start[b]
        xl = _lower_at(na, ba, ea, p1) - _lower_at(na, ba, ea, sa)
        xh = _upper_at(na, ba, ea, p1) - _upper_at(na, ba, ea, sa)
        yl = _lower_at(nb, bb, eb, q1) - _lower_at(nb, bb, eb, sb)
        yh = _upper_at(nb, bb, eb, q1) - _upper_at(nb, bb, eb, sb)
        ph = INF if p2 is None else _upper_at(na, ba, ea, p2) - _upper_at(na, ba, ea, p1)
        qh = INF if q2 is None else _upper_at(nb, bb, eb, q2) - _upper_at(nb, bb, eb, q1)
        if ph <= EPS or qh <= EPS:
            return None
        lo_d, hi_d = max(xl - yh, -ph), min(xh - yl, qh)
        # Closed at the interval-sum ends, open at -p and q.
        if lo_d > hi_d + EPS or (xl - yh >= qh - EPS) or (xh - yl <= -ph + EPS):
            return None
        d = (lo_d + hi_d) / 2.0 if math.isfinite(lo_d + hi_d) else (
            lo_d + 1.0 if math.isfinite(lo_d) else hi_d - 1.0
        )
        x = min(max(xl, yl + d), xh)
        y = x - d
        base = 0.0 if origin is None else self.nominal.release[origin]
        times: dict[PosEvent, float] = {(a, p1): base + x, (b, q1): base + y}
        if p2 is not None:
            times[(a, p2)] = base + x + ph
        if q2 is not None:
            times[(b, q2)] = base + y + qh
        return Witness(times, 0)

    def _overlap_from_gaps(
        self, a: str, span_a: PosSpan, b: str, span_b: PosSpan, *, local: bool | None = False
    ) -> Witness | Literal[_Verdict.UNDECIDED] | None:
        """The exact answer from two longest gaps of the stretch's precedence graph, when each
        interval lies inside one stretch of its chain and neither robot's stretch feeds the
        other's start; :data:`_UNDECIDED` otherwise or on a close call.

        Let ``x`` and ``y`` be the graph nodes that start the stretches holding ``p1`` and
        ``q1`` (a release or the origin), ``s_x`` and ``s_y`` the durations from them to ``p1``
        and ``q1``, ``L_a`` and ``L_b`` those of the two intervals.  When ``y`` does not descend
        from the end of ``x``'s stretch (nor ``x`` from the end of ``y``'s), the four are free
        in their bands and feed neither ``t_x`` nor ``t_y``, and the intervals overlap iff
        ``-L_b < (t_y + s_y) - (t_x + s_x) < L_a`` (and ``L_a, L_b > 0``).  ``t_y - t_x`` takes
        every value of ``[-max_gap(y, x), max_gap(x, y)]`` (a continuous function on the box of
        durations), so the question is whether ``(A, B) = (-L_b - s_y^hi + s_x^lo,
        L_a - s_y^lo + s_x^hi)`` meets that range.  A "yes" comes with a real timing: on the
        straight line between the two extreme timings ``t_y - t_x`` passes continuously through
        ``(A, B)``, where a bisection finds it.

        ``local``: on the precedence graph of the question's causal past only, built for it (a
        network of the drift bisection asks one question; the graph's structure is shared by
        the bisection's networks, :class:`_Shape`); ``False``: on the stretch's whole
        (epoch) graph, kept with its gap ranges for every question of the network; ``None``: the
        questions without the prefilter, on the past for the first few of an origin and on the
        epoch graph after them (:meth:`_gaps_locally`).  Both graphs give the same ranges
        (docs/verification.md, "One epoch graph for every question"): the past holds every
        ancestor of ``x`` and ``y`` with the same edges and ``t_x``, ``t_y`` depend on nothing
        else; a stretch end it lacks is no ancestor of either start.
        """
        (p1, p2), (q1, q2) = span_a, span_b
        if a == b or p2 is None or q2 is None:
            return _UNDECIDED
        events = [(a, p1), (b, q1), (a, p2), (b, q2)]
        start, origin = self._origin(events)
        if local is None:
            local = self._gaps_locally(origin)
        if local:
            g, nodes = self._precedence_graph(
                events, start, lambda: self._needed(events, start), ("past", *events)
            )
        else:
            g, nodes = self._epoch_graph(origin, start)
        sa, sb = self._stretch(nodes, a, p1, p2, local), self._stretch(nodes, b, q1, q2, local)
        if sa is None or sb is None:
            return _UNDECIDED
        (xa, xb, lx, hx), (ya, yb, ly, hy) = sa, sb
        anc = g.anc
        if (xb is not None and (xb == ya or anc[ya, xb])) or (yb is not None and (yb == xa or anc[xa, yb])):
            return _UNDECIDED  # one interval's start waits for the other's robot
        pairs: list[_GapPair] = []

        def gap_range() -> tuple[float, float]:
            pairs.append(_gap_pair(g, xa, ya) if local else self._gap_pair(origin, g, xa, ya))
            return pairs[0].low, pairs[0].high

        return self._decide_on_gap(
            a, span_a, b, span_b, origin, (lx, hx), (ly, hy), gap_range,
            lambda lo, hi: self._gap_between(g, pairs[0], xa, ya, lo, hi),
        )

    def _decide_on_gap(
        self, a: str, span_a: PosSpan, b: str, span_b: PosSpan, origin: int | None,
        band_a: tuple[float, float], band_b: tuple[float, float],
        gap_range: Callable[[], tuple[float, float]],
        gap_between: Callable[[float, float], tuple[float, float, float] | None],
    ) -> Witness | Literal[_Verdict.UNDECIDED] | None:
        """The end of :meth:`_overlap_from_gaps`: the decision from the range ``(low, high)`` of
        ``t_y - t_x`` (``gap_range``, asked only when both intervals are long enough) and, for a
        "yes", a timing ``(t_y - t_x, t_x, t_y)`` with a gap in ``[lo, hi]`` (``gap_between``).
        ``band_a``, ``band_b``: the bands ``(lo, hi)`` from ``x`` to ``p1`` and ``y`` to ``q1``."""
        (p1, p2), (q1, q2) = span_a, span_b
        assert p2 is not None and q2 is not None
        (lx, hx), (ly, hy) = band_a, band_b
        len_a = _interp(self._phi[a], p2) - _interp(self._phi[a], p1)
        len_b = _interp(self._phi[b], q2) - _interp(self._phi[b], q1)
        if len_a <= _GAP_MARGIN or len_b <= _GAP_MARGIN:
            return _UNDECIDED
        low, high = gap_range()
        lo_gap, hi_gap = -len_b - hy + lx, len_a - ly + hx
        if high <= lo_gap - _GAP_MARGIN or low >= hi_gap + _GAP_MARGIN:
            return None
        if high < lo_gap + _GAP_MARGIN or low > hi_gap - _GAP_MARGIN:
            return _UNDECIDED
        found = gap_between(lo_gap + _GAP_MARGIN, hi_gap - _GAP_MARGIN)
        if found is None:
            return _UNDECIDED
        gap, tx, ty = found
        # Split the rest of the difference between s_x and s_y inside their bands: any
        # d = gap + s_y - s_x in (-L_b, L_a) is a meeting, take the middle of what is reachable.
        d_lo, d_hi = max(gap + ly - hx, -len_b), min(gap + hy - lx, len_a)
        shift = (d_lo + d_hi) / 2.0 - gap
        s_x = min(max(lx, ly - shift), hx)
        s_y = s_x + shift
        base = 0.0 if origin is None else self.nominal.release[origin]
        u1, v1 = base + tx + s_x, base + ty + s_y
        u2, v2 = u1 + len_a, v1 + len_b
        if not (u1 < v2 - EPS and v1 < u2 - EPS and ly - EPS <= s_y <= hy + EPS):
            return _UNDECIDED
        return Witness({(a, p1): u1, (b, q1): v1, (a, p2): u2, (b, q2): v2}, 0)

    def _stretch(
        self, nodes: _Nodes, r: str, p: float, end: float, open_end: bool = False
    ) -> tuple[int, int | None, float, float] | None:
        """The graph nodes that start and end the stretch of ``r``'s chain holding ``[p, end]``
        (none if a barrier stand lies inside) and the band ``(lo, hi)`` from its start to ``p``.
        ``open_end``: a graph without the stretch's end will do (its end is then ``None``)."""
        steps = self._bar_steps[r]
        k = int(np.searchsorted(steps, p - 1.0, side="right"))  # first stand (s, s + 1) after p - 1
        if k < len(steps) and steps[k] < end:
            return None
        before = max(float(nodes.start[r]), float(steps[k - 1] + 1) if k > 0 else 0.0)
        after = float(steps[k]) if k < len(steps) else float(len(self.chains[r]))
        if not before <= p <= end <= after:
            return None
        na, nb = nodes.find(r, before), nodes.find(r, after)
        if na is None or (nb is None and not open_end):
            return None
        plo, phi = self._plo[r], self._phi[r]
        return na, nb, _interp(plo, p) - _interp(plo, before), _interp(phi, p) - _interp(phi, before)

    def _gap_pair(self, origin: int | None, g: PrecedenceGraph, x: int, y: int) -> _GapPair:
        """The range of ``t_y - t_x`` on ``g`` with its extreme timings (kept per drift)."""
        key = (-1 if origin is None else origin, x, y)
        if key not in self._gap_pairs:
            self._gap_pairs[key] = _gap_pair(g, x, y)
        return self._gap_pairs[key]

    def _gap_between(
        self, g: PrecedenceGraph, pair: _GapPair, x: int, y: int, lo: float, hi: float
    ) -> tuple[float, float, float] | None:
        """A timing with ``lo <= t_y - t_x <= hi``: ``(t_y - t_x, t_x, t_y)``, from the timings
        between the two extremes (simulated ones first, then a bisection between two that fall
        either side)."""

        def at(mix: float) -> tuple[float, float, float, float]:
            # An edge raised in both extremes stays at its hi; one raised in one moves with mix.
            weight = {e: (mix if e in pair.to_high else 0.0) + (1.0 - mix if e in pair.to_low else 0.0)
                      for e in pair.bands}
            durations = {
                e: lo_e + (hi_e - lo_e) * weight[e]
                for e, (lo_e, hi_e) in pair.bands.items()
            }
            t = node_times(g, durations, (x, y))
            sample = (mix, t[y] - t[x], t[x], t[y])
            pair.samples.append(sample)
            pair.samples.sort()
            return sample

        if not pair.samples:
            at(0.0)
            at(1.0)
            tol = 1e-9 * (1.0 + abs(pair.low) + abs(pair.high))
            if abs(pair.samples[0][1] - pair.low) > tol or abs(pair.samples[-1][1] - pair.high) > tol:
                pair.samples.clear()  # the extremes are not what the search claimed: decide nothing
                return None
        samples = pair.samples
        for _, gap, tx, ty in samples:
            if lo <= gap <= hi:
                return gap, tx, ty
        below = [gap < lo for _, gap, _, _ in samples]
        k = next((i for i in range(len(samples) - 1) if below[i] != below[i + 1]), None)
        if k is None:
            return None
        m_lo, m_hi, low_side = samples[k][0], samples[k + 1][0], below[k]
        for _ in range(_WITNESS_STEPS):
            _, gap, tx, ty = at((m_lo + m_hi) / 2.0)
            if lo <= gap <= hi:
                return gap, tx, ty
            if (gap < lo) == low_side:
                m_lo = (m_lo + m_hi) / 2.0
            else:
                m_hi = (m_lo + m_hi) / 2.0
        return None

    def max_difference(self, x: Event, y: Event) -> float:
        """The largest ``t(y) - t(x)`` over all admissible timings (exact, see
        :mod:`ccr.verify.precedence`)."""
        start, origin = self._origin([x, y])
        g, nodes = self._epoch_graph(origin, start)
        ix, iy = nodes.find(*x), nodes.find(*y)
        if ix is None or iy is None:
            # An event inside a stretch between two barriers: a graph of its own that has it.
            g, nodes = self._precedence_graph([x, y], start, self._needed([x, y], start))
            ix, iy = nodes.find(*x), nodes.find(*y)
            assert ix is not None and iy is not None
        return max_gap(g, ix, iy)

    def max_wait(self, barrier: int, robot: str) -> float:
        """The longest ``robot`` can stand at ``barrier`` (release minus its arrival)."""
        s = self.barpos[barrier][robot]
        if self.chains[robot][s].barrier != barrier:
            raise ValueError("robot does not take part in the barrier")
        return self.max_difference((robot, s), (robot, s + 1))

    def _precedence_graph(
        self, events: Sequence[PosEvent], start: dict[str, int],
        need: dict[str, float] | Callable[[], dict[str, float]], key: tuple[object, ...] | None = None,
    ) -> tuple[PrecedenceGraph, _Nodes]:
        """The precedence DAG of the stretches ``start .. need`` (node 0: the origin).

        ``key`` names the graph's structure (its events, start and needs): a network of another
        drift that asks for the same key reuses the structure, its topological order, ancestor
        table and bound-table sweep (:class:`_Shape`), and only computes the bands."""
        shape = None if key is None else self._shapes.get(key)
        if shape is None:
            nodes = _Nodes(self.chains, start)
            chain_edges, bar_edges = self._edge_shape(events, start, need() if callable(need) else need, nodes)
            shape = _Shape(nodes, chain_edges, [(nodes.release[b], arrivals) for b, arrivals in bar_edges.items()])
            if key is not None:
                if len(self._shapes) >= _SHAPES:
                    del self._shapes[next(iter(self._shapes))]  # the oldest: questions come in runs
                self._shapes[key] = shape
        return shape.graph(self._chain_bands(shape.chain_edges)), shape.nodes

    def _epoch_graph(self, origin: int | None, start: dict[str, int]) -> tuple[PrecedenceGraph, _Nodes]:
        """The precedence DAG from the all-robot barrier ``origin`` (or the show start) to the
        next one's release (or the chains' ends), built once per drift: its bound table serves
        every question about that stretch of the show."""
        key = -1 if origin is None else origin
        if key not in self._gap_graphs:
            k = 0 if origin is None else self.full_barriers.index(origin) + 1
            nxt = self.full_barriers[k] if k < len(self.full_barriers) else None
            need: dict[str, float] = {
                r: float(len(self.chains[r]) if nxt is None else self.barpos[nxt][r] + 1) for r in self.robots
            }
            self._gap_graphs[key] = self._precedence_graph(list(need.items()), start, need, ("epoch", key))
        return self._gap_graphs[key]


# --- search ------------------------------------------------------------------------------------



def _solution(dbm: DBM) -> FloatArray:
    """A point of a consistent canonical zone, each variable as early as it may be.

    Variables are fixed one by one in order of their lower bounds (re-closing after each), which
    keeps releases at their arrivals whenever nothing pushes them later.  A strict lower bound
    is met a hair above it.
    """
    work = dbm.copy()
    n = work.dim
    sol = np.zeros(n)
    order = np.argsort(-work.v[0, :], kind="stable")
    for i in order:
        if i == 0:
            continue
        lo = -work.v[0, i]
        if work.s[0, i]:
            hi = work.v[i, 0]
            step = 1e-6 if np.isinf(hi) else min(1e-6, (hi - lo) / 2.0)
            lo = lo + step
        sol[i] = lo
        work.constrain(int(i), 0, float(lo)).constrain(0, int(i), float(-lo))
        if work.empty:  # rounding at a razor-thin strict bound; callers treat it as no witness
            return sol
    return sol


def _violated(sol: FloatArray, barriers: Sequence[tuple[int, list[int]]]) -> int | None:
    """Index of the first barrier released later than all its arrivals in ``sol``."""
    for k, (rn, arrs) in enumerate(barriers):
        if sol[rn] > max(sol[a] for a in arrs) + 1e-7:
            return k
    return None


def _children(dbm: DBM, barrier: tuple[int, list[int]], sol: FloatArray | None) -> list[DBM]:
    """One child per participant arriving last (``release <= its arrival``), best first."""
    rn, arrs = barrier
    order = sorted(arrs, key=lambda a: -sol[a]) if sol is not None else list(arrs)
    out = []
    for an in order:
        child = dbm.copy().constrain(rn, an, 0.0)
        if not child.empty:
            out.append(child)
    return out


def _search_feasible(root: DBM, barriers: Sequence[tuple[int, list[int]]]) -> tuple[FloatArray, int] | None:
    """Depth-first split on last arrivals until a realizable solution or exhaustion."""
    stack = [root]
    nodes = 0
    while stack:
        dbm = stack.pop()
        nodes += 1
        if dbm.empty:
            continue
        sol = _solution(dbm)
        k = _violated(sol, barriers)
        if k is None:
            return sol, nodes
        stack.extend(reversed(_children(dbm, barriers[k], sol)))
    return None
