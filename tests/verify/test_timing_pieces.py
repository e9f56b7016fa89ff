"""The vectorised chain, cut, leaves and boxes of the timing analysis (``ccr/verify/timing/network.py``,
``pieces.py``) against the step-by-step code they replaced, kept here as the oracle.

The cut is greedy (a piece ends at the first boundary where the distance, the rotation or the
time since its start reaches a limit), so every piece after the first wrong one moves: comparing
whole piece lists catches any difference.  Synthetic chains aim at the edges: steps of exactly
the limits' fractions (sums that land on a limit give ties), standing still (plateaus of the
distance travelled), zero-length steps, and moves of one cell.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any, cast

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ccr.compile import compile_source
from ccr.verify.stn import Step
from ccr.verify.timing import build_network
from ccr.verify.timing.network import RobotChain, StepTag
from ccr.verify.timing.pieces import (
    PIECE_ROTATION,
    PIECE_TIME,
    Leaves,
    Piece,
    PieceKind,
    Side,
    _boxes_of,
    _cut,
    _leaves,
    _sample,
    _Samples,
    robot_pieces,
)
from tests.scripts_gen import examples

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

from bench_timing import show_source

# --- the oracle: the step-by-step code of 776dec8 ------------------------------------------------


def oracle_cut(chain: RobotChain, smp: _Samples, net: Any) -> list[Piece]:
    """``pieces._cut`` before vectorising: one step at a time."""
    rtype = chain.plan.decl.type
    max_dist = 0.5 * min(rtype.footprint.length, rtype.footprint.width)
    tb = net.nominal.boundary[chain.name]
    step_len = np.zeros(len(smp.t))
    step_len[1:] = np.linalg.norm(np.diff(smp.xy, axis=0), axis=1)
    step_rot = np.zeros(len(smp.t))
    step_rot[1:] = np.abs(np.diff(smp.heading))
    cum_len = np.cumsum(step_len)
    cum_rot = np.cumsum(step_rot)
    pieces: list[Piece] = []
    bnd = smp.at_boundary

    def add(kind: PieceKind, p1: int, p2: int | None, seg: int) -> None:
        s1 = int(bnd[p1])
        s2 = int(bnd[p2]) if p2 is not None else s1
        pieces.append(Piece(chain.name, len(pieces), (p1, p2), (s1, s2), kind, seg))

    k = 0
    n = len(chain.steps)
    while k < n:
        kind, which = tag = chain.tags[k]
        if kind == "barrier":
            add("barrier", k, k + 1, chain.seg_of_step[k])
            k += 1
            continue
        if kind == "wait":
            add("wait", k, k + 1, which)
            k += 1
            continue
        start = k
        while k < n and chain.tags[k] == tag:
            k += 1
            s0, s1 = int(bnd[start]), int(bnd[k])
            last = k >= n or chain.tags[k] != tag
            if (
                last
                or cum_len[s1] - cum_len[s0] >= max_dist
                or cum_rot[s1] - cum_rot[s0] >= PIECE_ROTATION
                or tb[k] - tb[start] >= PIECE_TIME - 1e-9
            ):
                add("move", start, k, which)
                start = k
    add("rest", n, None, len(chain.plan.segments) - 1)
    return pieces


def oracle_boxes_of(corners: np.ndarray, heading: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``pieces._boxes_of`` before the shared motion array: each range's motion from its padded
    samples."""
    out = np.empty((len(a), 4, 2))
    if len(a) == 0:
        return out
    length = b - a + 1
    order = np.argsort(length, kind="stable")
    start = 0
    while start < len(order):
        width = int(length[order[min(len(order) - 1, start)]])
        take = max(1, 200_000 // max(width, 1))
        idx_rows = order[start : start + take]
        width = int(length[idx_rows].max())
        idx = np.minimum(a[idx_rows, None] + np.arange(width)[None, :], b[idx_rows, None])
        c = corners[idx]
        h = np.radians(heading[(a[idx_rows] + b[idx_rows]) // 2])
        u = np.stack([np.sin(h), np.cos(h)], -1)
        v = np.stack([np.cos(h), -np.sin(h)], -1)
        pu = np.einsum("kwcd,kd->kwc", c, u)
        pv = np.einsum("kwcd,kd->kwc", c, v)
        if width > 1:
            disp = np.linalg.norm(np.diff(c, axis=1), axis=-1).max(axis=(1, 2))
            margin = np.where(length[idx_rows] > 1, 0.5 * 1.05 * disp + 1e-6, 0.0)
        else:
            margin = np.zeros(len(idx_rows))
        u0 = pu.min(axis=(1, 2)) - margin
        u1 = pu.max(axis=(1, 2)) + margin
        v0 = pv.min(axis=(1, 2)) - margin
        v1 = pv.max(axis=(1, 2)) + margin
        cu = np.stack([u1, u0, u0, u1], -1)
        cv = np.stack([v0, v0, v1, v1], -1)
        out[idx_rows] = cu[..., None] * u[:, None, :] + cv[..., None] * v[:, None, :]
        start += take
    return out


def oracle_leaves(pieces: Sequence[Piece], smp: _Samples, tb: np.ndarray) -> Leaves:
    """``pieces._leaves`` before vectorising: lists grown piece by piece."""
    sp0: list[int] = []
    sp1: list[int] = []
    mv: list[bool] = []
    plo: list[int] = []
    phi: list[int] = []
    for p in pieces:
        plo.append(len(sp0))
        if p.kind in ("move", "wait"):
            assert p.span[1] is not None
            for k in range(p.span[0], p.span[1]):
                sp0.append(k)
                sp1.append(k + 1)
                mv.append(p.kind == "move")
        else:
            sp0.append(p.span[0])
            sp1.append(-1 if p.span[1] is None else p.span[1])
            mv.append(False)
        phi.append(len(sp0))
    span0 = np.array(sp0, dtype=np.int64)
    span1 = np.array(sp1, dtype=np.int64)
    s0 = smp.at_boundary[span0]
    s1 = np.where(span1 >= 0, smp.at_boundary[np.maximum(span1, 0)], s0)
    t0 = tb[span0]
    t1 = np.where(span1 >= 0, tb[np.maximum(span1, 0)], np.inf)
    boxes = oracle_boxes_of(smp.corners, smp.heading, s0, s1)
    return Leaves(
        span0, span1, t0, t1, np.array(mv, dtype=np.bool_), boxes, boxes.min(axis=1), boxes.max(axis=1),
        np.array(plo, dtype=np.int64), np.array(phi, dtype=np.int64),
    )


def _fields(p: Piece) -> tuple[object, ...]:
    return (p.robot, p.index, p.span, p.samples, p.kind, p.segment)


def assert_same_leaves(got: Leaves, want: Leaves) -> None:
    for name in ("span0", "span1", "t0", "t1", "move", "boxes", "lo", "hi", "piece_lo", "piece_hi"):
        g, w = getattr(got, name), getattr(want, name)
        assert g.dtype == w.dtype and g.shape == w.shape, name
        assert np.array_equal(g, w), name


# --- synthetic chains ------------------------------------------------------------------------------

#: Footprint 0.2 x 0.12 m: a piece ends after 0.06 m.
_FOOT = SimpleNamespace(length=0.2, width=0.12)
_MAX_DIST = 0.06

#: Step lengths (m) and turns (degrees) from fractions of the limits, so that sums hit them.
_lengths = st.sampled_from([0.0, 0.0, _MAX_DIST / 4, _MAX_DIST / 3, _MAX_DIST / 2, _MAX_DIST, 0.0137, 0.2])
_turns = st.sampled_from([0.0, 0.0, PIECE_ROTATION / 4, PIECE_ROTATION / 3, PIECE_ROTATION, 7.3, 45.0])
_durations = st.sampled_from([0.0, 0.1, PIECE_TIME / 3, PIECE_TIME / 10, 0.07, 0.25])


@st.composite
def chains(draw: st.DrawFn) -> tuple[RobotChain, _Samples, Any]:
    """A chain of runs (moves of several cells, waits, barriers) and samples along it."""
    tags: list[StepTag] = []
    seg_of: list[int] = []
    runs: list[int] = []
    seg = 0
    barrier = 0
    for kind in draw(st.lists(st.sampled_from(["move", "move", "move", "wait", "barrier"]), max_size=12)):
        if kind == "barrier":
            tags.append(("barrier", barrier))
            seg_of.append(seg - 1)
            runs.append(1)
            barrier += 1
            continue
        n = draw(st.integers(1, 25)) if kind == "move" else 1
        tags += [(kind, seg)] * n  # type: ignore[list-item]
        seg_of += [seg] * n
        runs.append(n)
        seg += 1
    n = len(tags)
    # Samples per step (a barrier or an instant step has none), each moving and turning a step.
    per_step = [0 if t[0] == "barrier" else draw(st.integers(0, 4)) for t in tags]
    at = np.concatenate([[0], np.cumsum(per_step)]).astype(np.int64)
    total = int(at[-1]) + 1
    steps = draw(st.lists(st.tuples(_lengths, _turns, st.floats(0.0, 2 * math.pi)), min_size=total, max_size=total))
    xy = np.zeros((total, 2))
    heading = np.zeros(total)
    for i in range(1, total):
        length, turn, direction = steps[i]
        xy[i] = xy[i - 1] + length * np.array([math.cos(direction), math.sin(direction)])
        heading[i] = heading[i - 1] + turn
    durations = [0.0 if t[0] == "barrier" else draw(_durations) for t in tags]
    tb = np.concatenate([[0.0], np.cumsum(durations)])
    corners = np.repeat(xy[:, None, :], 4, axis=1) + np.array([[0.1, 0.06], [-0.1, 0.06], [-0.1, -0.06], [0.1, -0.06]])
    plan = SimpleNamespace(decl=SimpleNamespace(type=SimpleNamespace(footprint=_FOOT)), segments=[None] * max(seg, 1))
    chain = RobotChain("R", cast(Any, plan), tuple(Step(0.1) for _ in range(n)), tuple(tags), tuple(seg_of), tuple(runs))
    smp = _Samples(np.arange(total, dtype=np.float64), at, corners, heading, xy)
    net = SimpleNamespace(nominal=SimpleNamespace(boundary={"R": tb}))
    return chain, smp, net


@settings(max_examples=examples(300), deadline=None)
@given(case=chains())
def test_cut_and_leaves_are_the_step_by_step_ones(case: tuple[RobotChain, _Samples, Any]) -> None:
    chain, smp, net = case
    got = _cut(chain, smp, net)
    want = oracle_cut(chain, smp, net)
    assert [_fields(p) for p in got] == [_fields(p) for p in want]
    tb = net.nominal.boundary["R"]
    assert_same_leaves(_leaves(got, smp, tb), oracle_leaves(want, smp, tb))


@settings(max_examples=examples(100), deadline=None)
@given(
    n=st.integers(1, 60),
    ranges=st.lists(st.tuples(st.integers(0, 59), st.integers(0, 30)), min_size=1, max_size=40),
    seed=st.integers(0, 2**32 - 1),
)
def test_boxes_are_the_padded_ones(n: int, ranges: list[tuple[int, int]], seed: int) -> None:
    """Ranges of one sample (no margin), of two, long ones in one chunk with short ones, standing
    still (repeated samples)."""
    rng = np.random.default_rng(seed)
    corners = rng.normal(size=(n, 4, 2))
    corners[rng.random(n) < 0.3] = corners[0]
    heading = rng.uniform(-400.0, 400.0, n)
    a = np.array([min(r[0], n - 1) for r in ranges], dtype=np.int64)
    b = np.minimum(a + np.array([r[1] for r in ranges], dtype=np.int64), n - 1)
    assert np.array_equal(_boxes_of(corners, heading, a, b), oracle_boxes_of(corners, heading, a, b))


# --- real shows ------------------------------------------------------------------------------------


def oracle_chain_steps(plan: Any, rp: Any) -> tuple[list[Step], list[StepTag], list[int]]:
    """``network._robot_chain`` before: one ``Step`` per cell."""
    bars: dict[int, list[int]] = {}
    for bar in (pb.barrier for pb in plan.barriers):
        if rp.name in bar.robots:
            bars.setdefault(bar.segments_before(rp.name), []).append(bar.index)
    steps: list[Step] = []
    tags: list[StepTag] = []
    seg_of: list[int] = []
    for i, ps in enumerate(rp.segments):
        for b in sorted(bars.get(i, ())):
            steps.append(Step(barrier=b, tag=("barrier", b)))
            tags.append(("barrier", b))
            seg_of.append(i - 1)
        d = max(0.0, ps.t_end - ps.t_start)
        if ps.segment.is_wait:
            steps.append(Step(d, drifts=False, tag=("wait", i)))
            tags.append(("wait", i))
            seg_of.append(i)
            continue
        n = max(1, math.ceil(d / 0.1 - 1e-9))
        for _ in range(n):
            steps.append(Step(d / n, tag=("move", i)))
            tags.append(("move", i))
            seg_of.append(i)
    for b in sorted(bars.get(len(rp.segments), ())):
        steps.append(Step(barrier=b, tag=("barrier", b)))
        tags.append(("barrier", b))
        seg_of.append(len(rp.segments) - 1)
    return steps, tags, seg_of


@pytest.mark.parametrize("robots, instructions", [(3, 40), (2, 13)])
def test_real_show_pieces_are_the_step_by_step_ones(robots: int, instructions: int) -> None:
    plan = compile_source(show_source(robots, instructions, sync_every=6), "crowded.py").plan
    assert plan is not None
    net, chains_ = build_network(plan, 0.05)
    for rp in plan.robots:
        chain = chains_[rp.name]
        steps, tags, seg_of = oracle_chain_steps(plan, rp)
        assert list(chain.steps) == steps and list(chain.tags) == tags and list(chain.seg_of_step) == seg_of
        assert sum(chain.run_lengths) == len(steps)
        smp = _sample(chain, net, plan.dt, 0.05)
        want = oracle_cut(chain, smp, net)
        got = robot_pieces(chain, net, plan.dt, 0.05)
        assert [_fields(p) for p in got.pieces] == [_fields(p) for p in want]
        assert np.array_equal(got.boxes, oracle_boxes_of(smp.corners, smp.heading, *np.array([p.samples for p in want]).T))
        assert_same_leaves(got.leaves, oracle_leaves(want, smp, net.nominal.boundary[rp.name]))


def oracle_positions(side: Side, t0: float, t1: float) -> tuple[float, float | None]:
    """``Side.positions`` before it kept its numbers."""
    p0, p1 = side.span()
    if not side.moving or p1 is None:
        return (float(p0), None if p1 is None else float(p1))
    c0, c1 = float(side.bounds[p0]), float(side.bounds[p1])
    d = c1 - c0
    if d <= 0.0:
        return (float(p0), float(p1))

    def at(t: float) -> float:
        return p0 + min(1.0, max(0.0, (t - c0) / d))

    return (at(t0), at(t1))


def test_side_positions_are_the_old_ones() -> None:
    plan = compile_source(show_source(2, 13, sync_every=6), "crowded.py").plan
    assert plan is not None
    net, chains_ = build_network(plan, 0.05)
    rng = np.random.default_rng(3)
    for rp in plan.robots:
        leaves = robot_pieces(chains_[rp.name], net, plan.dt, 0.05).leaves
        bounds = net.nominal.boundary[rp.name]
        for leaf in range(len(leaves.span0)):
            side = Side(rp.name, leaves, leaf, bounds)
            t0, t1 = side.times()
            t1 = t0 + 1.0 if not math.isfinite(t1) else t1
            for x0, x1 in [(t0, t1), (t0 - 0.5, t1 + 0.5), *(sorted(rng.uniform(t0, t1, 2)) for _ in range(3))]:
                assert side.positions(float(x0), float(x1)) == oracle_positions(side, float(x0), float(x1))
