"""Lowering: exact closed-form poses and the shape of the timeline graph."""

from __future__ import annotations

import math

import networkx as nx
import pytest
from hypothesis import given
from hypothesis import strategies as st

from ccr.frontend import run_source
from ccr.ir import ArcSpec, Pose, StraightSpec
from ccr.timeline import lower
from ccr.timeline.lower import end_pose

HEADER = "from ccr import *\nscene(width=10, depth=5)\n"


def test_straight_end_pose() -> None:
    p = end_pose(Pose(0, 0, 90), StraightSpec(2, 1))
    assert p.x == pytest.approx(2) and p.y == pytest.approx(0) and p.heading == 90
    q = end_pose(Pose(0, 0, 0), StraightSpec(2, -1))
    assert q.y == pytest.approx(-2)


def test_quarter_circles() -> None:
    # Heading north, centre on the right at (1, 0): a forward quarter ends at (1, 1) facing east.
    p = end_pose(Pose(0, 0, 0), ArcSpec(1, 90, "right", 1))
    assert (p.x, p.y, p.heading) == pytest.approx((1, 1, 90))
    # Backing along the same circle goes the other way round it: (1, -1) facing west.
    q = end_pose(Pose(0, 0, 0), ArcSpec(1, 90, "right", -1))
    assert (q.x, q.y, q.heading) == pytest.approx((1, -1, -90))
    r = end_pose(Pose(0, 0, 0), ArcSpec(1, 90, "left", 1))
    assert (r.x, r.y, r.heading) == pytest.approx((-1, 1, -90))


@given(
    x=st.floats(-5, 5),
    y=st.floats(0, 5),
    h=st.floats(0, 360),
    r=st.floats(0.1, 3),
    turns=st.integers(1, 100),
    side=st.sampled_from(["left", "right"]),
    gear=st.sampled_from([1, -1]),
)
def test_whole_circles_return_exactly(x: float, y: float, h: float, r: float, turns: int, side: str, gear: int) -> None:
    p = end_pose(Pose(x, y, h), ArcSpec(r, 360.0 * turns, side, gear))  # type: ignore[arg-type]
    assert math.hypot(p.x - x, p.y - y) < 1e-9
    assert abs((p.heading - h + 180.0) % 360.0 - 180.0) < 1e-9


@given(x=st.floats(-5, 5), y=st.floats(0, 5), h=st.floats(0, 360), d=st.floats(0, 10))
def test_move_then_back_returns(x: float, y: float, h: float, d: float) -> None:
    there = end_pose(Pose(x, y, h), StraightSpec(d, 1))
    back = end_pose(there, StraightSpec(d, -1))
    assert math.hypot(back.x - x, back.y - y) < 1e-9 and back.heading == h


def test_graph_shape() -> None:
    script = run_source(
        HEADER
        + 'a = robot("A", color(1,2,3))\nb = robot("B", color(1,2,3))\n'
        "initialPose(a, 0, 1, north)\ninitialPose(b, 2, 1, north)\n"
        "move(a, 1)\nmove(b, 1)\nsynchronize()\nmove(a, 1)\nsynchronize(a, b)\nsynchronize()\n",
        "show.py",
    )
    tl = lower(script)
    g = tl.graph
    assert nx.is_directed_acyclic_graph(g)
    assert g.has_edge(("seg", "A", 0), ("barrier", 0)) and g.has_edge(("seg", "B", 0), ("barrier", 0))
    assert g.has_edge(("barrier", 0), ("seg", "A", 1)) and g.has_edge(("barrier", 0), ("barrier", 1))
    assert g.has_edge(("barrier", 1), ("barrier", 2)) and g.has_edge(("barrier", 2), ("end", "A"))
    assert tl.barriers[1].after == (("A", 2), ("B", 1))
    assert tl.segments["A"][1].start_pose == tl.segments["A"][0].end_pose
