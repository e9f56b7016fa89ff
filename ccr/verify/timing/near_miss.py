"""Near misses: two cells that overlap (or nearly) in planned time without touching in the plan.

Below the cell model's resolution the question is decided inside the cells: both moving robots'
planned intervals are bisected down to :data:`NEAR_RESOLUTION`, keeping sub-interval pairs whose
boxes meet and that some admissible timing overlaps (exact, on positions inside the cells: every
stretch of a cell drifts like the cell).  A pair that survives to the resolution is a conflict.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ccr.verify.stn import PosEvent, PosSpan, TimingNetwork, Witness
from ccr.verify.timing.nominal import NominalGeometry, separation
from ccr.verify.timing.pieces import Side

__all__ = ["NEAR_RESOLUTION", "NearHit", "near_miss"]

#: Stretch (s) at which a near miss is decided: both robots' sub-intervals at most this long.
#: At zero drift, planned time gaps of more than about twice this are told apart.
NEAR_RESOLUTION = 0.0025
#: Nodes of the near-miss search per cell pair; beyond it the pair is reported (conservative).
_NEAR_BUDGET = 4000

#: Planned sub-intervals of the two cells: ``(a0, a1, b0, b1)``.
_Node = tuple[float, float, float, float]


@dataclass(frozen=True)
class NearHit:
    """A near miss that some admissible timing turns into a contact: the planned sub-intervals
    of both robots and their chain positions; the timing when it is the plan's own (``None``:
    ask the network on the positions)."""

    ta: tuple[float, float]
    tb: tuple[float, float]
    pos_a: PosSpan
    pos_b: PosSpan
    witness: Witness | None


def _plan_witness(sa: Side, sb: Side, pa: PosSpan, pb: PosSpan, node: _Node) -> Witness:
    """The plan's own times as the witness of sub-intervals that overlap in the plan."""
    x0, x1, y0, y1 = node
    times: dict[PosEvent, float] = {(sa.robot, pa[0]): x0, (sb.robot, pb[0]): y0}
    if pa[1] is not None:
        times[(sa.robot, pa[1])] = x1
    if pb[1] is not None:
        times[(sb.robot, pb[1])] = y1
    return Witness(times)


def _halves(node: _Node, fine_a: bool, fine_b: bool) -> list[_Node]:
    """Split the longer side that is still coarse; closest in planned time last (searched first)."""
    x0, x1, y0, y1 = node
    if not fine_a and (fine_b or x1 - x0 >= y1 - y0):
        xm = 0.5 * (x0 + x1)
        kids = [(x0, xm, y0, y1), (xm, x1, y0, y1)]
    else:
        ym = 0.5 * (y0 + y1)
        kids = [(x0, x1, y0, ym), (x0, x1, ym, y1)]
    kids.sort(key=lambda k: -max(k[2] - k[1], k[0] - k[3]))
    return kids


def near_miss(
    net: TimingNetwork, geo: NominalGeometry, sa: Side, sb: Side, stats: dict[str, float]
) -> NearHit | None:
    """Can two cells that overlap in planned time, without touching in the plan, touch?"""
    a0, a1 = sa.times()
    b0, b1 = sb.times()
    if not math.isfinite(a1):
        a1 = max(a0, b1)
    if not math.isfinite(b1):
        b1 = max(b0, a1)
    boxes_a = geo.halving_boxes(sa.robot, a0, a1, sa.moving, NEAR_RESOLUTION)
    boxes_b = geo.halving_boxes(sb.robot, b0, b1, sb.moving, NEAR_RESOLUTION)
    stack: list[_Node] = [(a0, a1, b0, b1)]
    nodes = 0
    while stack:
        node = stack.pop()
        x0, x1, y0, y1 = node
        nodes += 1
        stats["near_nodes"] += 1
        if separation(boxes_a.box(x0, x1), boxes_b.box(y0, y1)) > 0.0:
            continue
        pa, pb = sa.positions(x0, x1), sb.positions(y0, y1)
        gap = max(y0 - x1, x0 - y1)
        fine_a = not sa.moving or x1 - x0 <= NEAR_RESOLUTION
        fine_b = not sb.moving or y1 - y0 <= NEAR_RESOLUTION
        last = (fine_a and fine_b) or nodes >= _NEAR_BUDGET
        if gap >= -1e-9:
            stats["queries"] += 1
            # Yes or no only: the exact search answers without the witness hunt along shifted
            # whole-show timings (the reported hit's witness is found later, on these positions).
            if net.can_overlap_at(sa.robot, pa, sb.robot, pb, prefilter=False) is None:
                continue
        if last:
            # Overlapping in the plan itself (no query asked): the plan's times are the witness.
            witness = None if gap >= -1e-9 else _plan_witness(sa, sb, pa, pb, node)
            return NearHit((x0, x1), (y0, y1), pa, pb, witness)
        stack.extend(_halves(node, fine_a, fine_b))
    return None
