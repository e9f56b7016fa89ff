"""Step 3a of the timing analysis: when each piece can be occupied, and which robots can meet.

A piece's *window* is ``[earliest entry, latest exit]`` over every admissible timing.  Counted
from the start of the show, windows widen with the drift accumulated since then (5 % of a
20-minute show is a minute), so the number of piece pairs whose windows overlap grew with the
square of the show's length.  But a ``synchronize()`` of *every* robot cuts the show into
*epochs*: after its release every event depends on the past only through that release, so

- two occupancies in different epochs never overlap (the earlier one ends at or before its
  robot's arrival at the barrier, the later one starts at or after the release); and
- within one epoch, an event's time is the epoch's release plus an offset whose earliest and
  latest values are the earliest and latest schedules' times minus their own releases (the
  max-plus simulation is shift-invariant), so windows counted from the release widen only with
  the drift accumulated since it.

Both become one sortable key per event (epoch, then offset), non-decreasing along each chain like
the old windows, so the partners of a piece are still a range: :class:`Windows` holds both the
show-time windows and these keys, and a piece pair is a candidate only if it passes both.  The
epoch keys prune with a margin of :data:`KEY_MARGIN`, far above the temporal network's
tolerances, so that no pair an exact query could accept is ever left out: the verdicts are the
same as with show-time windows alone, only the work follows the pairs that can really meet.

:func:`meeting_pairs` prunes in space before any of that: per epoch, the bounding box of each
robot's pieces; two robots whose boxes never meet in a common epoch have no candidate at all.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ccr.verify.footprint import FloatArray
from ccr.verify.stn import TimingNetwork
from ccr.verify.timing.pieces import RobotPieces

__all__ = [
    "KEY_MARGIN",
    "Epochs",
    "ReferenceKeys",
    "References",
    "Windows",
    "epochs_of",
    "meeting_pairs",
    "partner_ranges",
    "piece_windows",
]

IntArray = npt.NDArray[np.int64]

#: Epoch keys prune a pair only when it misses by more than this (s): witnesses of the exact
#: search may place a release up to 1e-7 s after its last arrival per barrier, and float sums
#: differ by far less; a millisecond keeps every pair an exact query could accept.
KEY_MARGIN = 1e-3


@dataclass(frozen=True)
class References:
    """The reference events of one epoch that holds barriers of some robots only, with the bound
    table of the epoch's precedence graph (:func:`~ccr.verify.precedence.gap_bounds`):
    ``table[u, v] >= t_v - t_u`` under every admissible timing."""

    epoch: int
    table: FloatArray
    #: The graph's nodes in each robot's chain, in chain order: positions and node numbers.
    chain_pos: dict[str, IntArray]
    chain_node: dict[str, IntArray]
    #: The reference events (the epoch's start and every release in it), as graph nodes, and
    #: the robots whose chain holds each (the start: everyone).
    nodes: IntArray
    owners: tuple[frozenset[str], ...]


@dataclass(frozen=True)
class Epochs:
    """The show cut at every all-robot ``synchronize()``: epoch ``e`` starts at the release of the
    ``e``-th such barrier (epoch 0 at the show's start)."""

    #: Per robot, the chain boundary at which each epoch after the first starts (the release).
    starts: dict[str, IntArray]
    #: Earliest and latest release of each epoch's barrier (0 for epoch 0).
    release_lo: FloatArray
    release_hi: FloatArray
    #: Key spacing between epochs: more than any offset within an epoch, plus the margin.
    width: float
    #: The epochs with barriers of some robots only: their reference events.
    references: tuple[References, ...] = ()

    @property
    def count(self) -> int:
        """How many epochs the show has."""
        return len(self.release_lo)

    def of(self, robot: str, boundaries: IntArray) -> IntArray:
        """The epoch of each chain boundary of ``robot``."""
        out: IntArray = np.searchsorted(self.starts[robot], boundaries, side="right").astype(np.int64)
        return out


def epochs_of(net: TimingNetwork) -> Epochs:
    """The epochs of ``net``: cut at each barrier that every robot takes part in."""
    full = net.full_barriers
    starts = {r: np.array([net.barpos[b][r] + 1 for b in full], dtype=np.int64) for r in net.robots}
    rel_lo = np.array([0.0, *(net.earliest.release[b] for b in full)])
    rel_hi = np.array([0.0, *(net.latest.release[b] for b in full)])
    span = 0.0
    for r in net.robots:
        late = net.latest.boundary[r]
        ep = np.searchsorted(starts[r], np.arange(len(late)), side="right")
        if len(late):
            span = max(span, float((late - rel_hi[ep]).max()))
    refs = tuple(
        ref for e in range(len(full) + 1) if (ref := _references(net, e)) is not None
    )
    return Epochs(starts, rel_lo, rel_hi, span + 1.0 + KEY_MARGIN, refs)


def _references(net: TimingNetwork, epoch: int) -> References | None:
    """The reference events of ``epoch`` and its bound table; ``None`` when the epoch holds no
    barrier but the all-robot ones at its ends (its start alone is then the epoch key)."""
    full = net.full_barriers
    origin = None if epoch == 0 else full[epoch - 1]
    nxt = full[epoch] if epoch < len(full) else None
    start = {r: 0 if origin is None else net.barpos[origin][r] + 1 for r in net.robots}
    top = {r: len(net.chains[r]) if nxt is None else net.barpos[nxt][r] + 1 for r in net.robots}
    inner = [
        b for b in net.order
        if b != nxt and all(start[r] <= s < top[r] for r, s in net.barpos[b].items())
    ]
    if not inner:
        return None
    g, nodes = net._epoch_graph(origin, start)
    chain_pos: dict[str, IntArray] = {}
    chain_node: dict[str, IntArray] = {}
    for r in net.robots:
        steps = [int(s) for s in net._bar_steps[r] if start[r] <= s < top[r]]
        pts = sorted({start[r], top[r], *steps, *(s + 1 for s in steps)})
        found = [nodes.find(r, float(p)) for p in pts]
        # The graph has a node at every stand's two ends and at the stretch's ends: a position
        # between two neighbours lies on one chain edge, whose band the prefix sums give.
        if any(v is None for v in found):
            raise AssertionError(f"drift analysis: {r}'s chain is not in the epoch's graph")
        chain_pos[r] = np.array(pts, dtype=np.int64)
        chain_node[r] = np.array(found, dtype=np.int64)
    ref_nodes = [0, *(nodes.release[b] for b in inner)]
    owners = (frozenset(net.robots), *(frozenset(net.participants[b]) for b in inner))
    return References(epoch, g.bounds, chain_pos, chain_node, np.array(ref_nodes, dtype=np.int64), owners)


@dataclass(frozen=True)
class ReferenceKeys:
    """One robot's pieces that touch epoch :attr:`References.epoch`, ``first`` to ``first + n``,
    ready to be timed from each reference event of it (:meth:`row`): for the entry of each piece
    and for its exit, the graph nodes ``a`` and ``b`` around it and the bands from ``a`` to it
    and from it to ``b``.  ``entry_in``: the entry lies in the epoch (else it lies before);
    ``exit_in``: the exit lies in the graph (else the piece is the rest); ``inside``: the piece
    lies within the epoch (only those are pruned).  Rows are computed when a pair asks, one at
    a time: a table of every reference against every piece would grow with their product."""

    refs: References
    first: int
    inside: npt.NDArray[np.bool_]
    entry_in: npt.NDArray[np.bool_]
    exit_in: npt.NDArray[np.bool_]
    #: Entries: nodes a, b and the bands lo(a..p), hi(p..b); exits: nodes a, b, hi(a..p), lo(p..b).
    entry: tuple[IntArray, IntArray, FloatArray, FloatArray]
    exit: tuple[IntArray, IntArray, FloatArray, FloatArray]

    def row(self, k: int) -> tuple[FloatArray, FloatArray]:
        """``(lo, hi)`` for reference ``k``: ``lo`` bounds ``t(entry) - t(R)`` from below
        (``-inf``: an entry in an earlier epoch), ``hi`` bounds ``t(exit) - t(R)`` from above
        (``inf``: the rest), both non-decreasing along the chain (:func:`_reference_keys`)."""
        table, r = self.refs.table, int(self.refs.nodes[k])
        n = len(self.inside)
        lo = np.full(n, -np.inf)
        hi = np.full(n, np.inf)
        a, b, lo1, hi2 = self.entry
        lo[self.entry_in] = np.maximum(lo1 - table[a, r], -hi2 - table[b, r])
        a, b, hi1, lo2 = self.exit
        hi[self.exit_in] = np.minimum(table[r, a] + hi1, table[r, b] - lo2)
        lo = np.minimum.accumulate(lo[::-1])[::-1]
        hi = np.maximum.accumulate(hi)
        return lo, hi


@dataclass(frozen=True)
class Windows:
    """The occupancy windows of one robot's pieces, in chain order (each array non-decreasing).

    ``early``/``late``: earliest entry and latest exit in show time (``inf``: the rest lasts for
    ever); ``key_lo``/``key_hi``: the same events as epoch keys (epoch times
    :attr:`Epochs.width`, plus the offset from the epoch's release); ``epoch_lo``/``epoch_hi``:
    the epochs of entry and exit (the rest: the last epoch); ``references``: the pieces' times
    from the reference events of each epoch that has some (:class:`ReferenceKeys`).
    """

    early: FloatArray
    late: FloatArray
    key_lo: FloatArray
    key_hi: FloatArray
    epoch_lo: IntArray
    epoch_hi: IntArray
    references: tuple[ReferenceKeys, ...] = ()


def piece_windows(m: RobotPieces, net: TimingNetwork, epochs: Epochs) -> Windows:
    """The windows of ``m``'s pieces on ``net``."""
    name = m.name
    p1 = np.array([p.span[0] for p in m.pieces], dtype=np.int64)
    forever = np.array([p.span[1] is None for p in m.pieces], dtype=np.bool_)
    p2 = np.array([p.span[1] if p.span[1] is not None else p.span[0] for p in m.pieces], dtype=np.int64)
    early_b, late_b = net.earliest.boundary[name], net.latest.boundary[name]
    early = early_b[p1].astype(np.float64)
    late = np.where(forever, np.inf, late_b[p2])
    e1, e2 = epochs.of(name, p1), epochs.of(name, p2)
    key_lo = e1 * epochs.width + (early - epochs.release_lo[e1])
    key_hi = np.where(forever, np.inf, e2 * epochs.width + (late_b[p2] - epochs.release_hi[e2]))
    e2 = np.where(forever, epochs.count - 1, e2)
    refs = tuple(
        _reference_keys(name, net, ref, p1, p2, forever, e1, e2) for ref in epochs.references
    )
    return Windows(early, late, key_lo, key_hi, e1, e2, tuple(k for k in refs if k is not None))


def _reference_keys(
    robot: str, net: TimingNetwork, ref: References,
    p1: IntArray, p2: IntArray, forever: npt.NDArray[np.bool_], e1: IntArray, e2: IntArray,
) -> ReferenceKeys | None:
    """``robot``'s pieces touching ``ref``'s epoch, to be timed from its reference events.

    A chain position ``p`` between two graph nodes ``a`` (at or before it) and ``b`` (at or
    after it) happens at ``t_a + d(a..p) = t_b - d(p..b)``, both stretches within their bands
    and ``table[u, v] >= t_v - t_u``, so for a reference ``R``

        t_p - t_R <= min(table[R, a] + hi(a..p), table[R, b] - lo(p..b))
        t_p - t_R >= max(lo(a..p) - table[a, R], -hi(p..b) - table[b, R]).

    The exact bounds grow along the chain; the table's, summed in another order, only up to
    rounding, so :meth:`ReferenceKeys.row` makes them monotone by a running maximum (upper
    bounds, from the left) and minimum (lower bounds, from the right): both only widen them.
    """
    e = ref.epoch
    touch = np.flatnonzero((e1 <= e) & (e2 >= e))
    if touch.size == 0:
        return None
    i0, i1 = int(touch[0]), int(touch[-1]) + 1
    pos, node = ref.chain_pos[robot], ref.chain_node[robot]
    plo, phi = net._plo[robot], net._phi[robot]

    def around(p: IntArray) -> tuple[IntArray, IntArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        k = np.searchsorted(pos, p, side="right") - 1
        kk = np.where(pos[k] == p, k, k + 1)
        pa, pb = pos[k], pos[kk]
        return node[k], node[kk], plo[p] - plo[pa], phi[p] - phi[pa], plo[pb] - plo[p], phi[pb] - phi[p]

    q1, q2 = p1[i0:i1], p2[i0:i1]
    entry_in = e1[i0:i1] == e
    # The exit of a stand at the epoch's closing barrier is its release, a node of the graph.
    exit_in = ~forever[i0:i1] & ((e2[i0:i1] == e) | (q2 <= pos[-1]))
    ea, eb, lo1, _, _, hi2 = around(q1[entry_in])
    xa, xb, _, hi1, lo2, _ = around(q2[exit_in])
    inside = entry_in & (e2[i0:i1] == e) & ~forever[i0:i1]
    return ReferenceKeys(ref, i0, inside, entry_in, exit_in, (ea, eb, lo1, hi2), (xa, xb, hi1, lo2))


def partner_ranges(a: str, wa: Windows, b: str, wb: Windows) -> tuple[IntArray, IntArray]:
    """For each piece of ``a``, the range ``[lo, hi)`` of ``b``'s pieces it may overlap: those
    whose show-time windows, epoch keys and times from every reference event on ``a``'s or
    ``b``'s chain (of the epoch both lie in) leave room for an overlap, by more than
    :data:`KEY_MARGIN` for the keys.  Each test keeps a range (windows and keys grow along the
    chain), so together they keep one."""
    jlo = np.maximum(
        np.searchsorted(wb.late, wa.early, side="right"),
        np.searchsorted(wb.key_hi, wa.key_lo - KEY_MARGIN, side="right"),
    )
    jhi = np.minimum(
        np.searchsorted(wb.early, wa.late, side="left"),
        np.searchsorted(wb.key_lo, wa.key_hi + KEY_MARGIN, side="left"),
    )
    by_epoch = {k.refs.epoch: k for k in wb.references}
    for ka in wa.references:
        kb = by_epoch.get(ka.refs.epoch)
        if kb is None or not ka.inside.any():
            continue
        rows = [i for i, owners in enumerate(ka.refs.owners) if a in owners or b in owners]
        ia = np.flatnonzero(ka.inside)
        lo_e = np.zeros(len(ia), dtype=np.int64)
        hi_e = np.full(len(ia), len(kb.inside), dtype=np.int64)
        for r in rows:
            lo_a, hi_a = ka.row(r)
            lo_b, hi_b = kb.row(r)
            lo_e = np.maximum(lo_e, np.searchsorted(hi_b, lo_a[ia] - KEY_MARGIN, side="right"))
            hi_e = np.minimum(hi_e, np.searchsorted(lo_b, hi_a[ia] + KEY_MARGIN, side="left"))
        at = ka.first + ia
        jlo[at] = np.maximum(jlo[at], kb.first + lo_e)
        jhi[at] = np.minimum(jhi[at], kb.first + hi_e)
    return jlo, jhi


def meeting_pairs(
    robots: Mapping[str, RobotPieces], windows: Mapping[str, Windows], epochs: Epochs, names: list[str]
) -> list[tuple[str, str]]:
    """Robot pairs (in the order of ``names``) that share some place in some epoch.

    Per epoch each robot's pieces (those whose window touches the epoch) have a bounding box;
    two robots can have a candidate only where the boxes of a common epoch meet.
    """
    n, k = len(names), epochs.count
    lo = np.full((n, k, 2), np.inf)
    hi = np.full((n, k, 2), -np.inf)
    for i, r in enumerate(names):
        boxes, w = robots[r].boxes, windows[r]
        if len(boxes) == 0:
            continue
        bmin, bmax = boxes.min(axis=1), boxes.max(axis=1)
        # A piece spans epochs epoch_lo..epoch_hi: a barrier stand crosses into the next one,
        # the rest lasts to the end.  Spread each piece over its epochs (few pieces span more
        # than one, apart from the rest).
        span = w.epoch_hi - w.epoch_lo + 1
        idx = np.repeat(np.arange(len(boxes)), span)
        ep = np.repeat(w.epoch_lo, span) + (np.arange(int(span.sum())) - np.repeat(np.cumsum(span) - span, span))
        for d in range(2):
            np.minimum.at(lo[i, :, d], ep, bmin[idx, d])
            np.maximum.at(hi[i, :, d], ep, bmax[idx, d])
    out: list[tuple[str, str]] = []
    for i in range(n - 1):
        meet = (
            (lo[i, None, :, 0] <= hi[i + 1 :, :, 0])
            & (lo[i + 1 :, :, 0] <= hi[i, None, :, 0])
            & (lo[i, None, :, 1] <= hi[i + 1 :, :, 1])
            & (lo[i + 1 :, :, 1] <= hi[i, None, :, 1])
        ).any(axis=1)
        out.extend((names[i], names[i + 1 + int(j)]) for j in np.flatnonzero(meet))
    return out
