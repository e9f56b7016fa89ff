"""Near misses inside one cell: robots that pass the same spot a few hundredths of a second apart.

Both checkers run through ``ccr.verify.verify``: the geometric one reports contacts at equal
planned times (``collision``), the timing one what drift can bring about (``drift-collision``),
and neither reports what the other does.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ccr.compile import CompileResult, compile_source
from ccr.verify import verify
from ccr.verify.footprint import rect_separation
from ccr.verify.timing import analyze_timing
from ccr.verify.timing.near_miss import NEAR_RESOLUTION
from ccr.verify.timing.nominal import NominalGeometry, _box_around, _boxes_around, _shapes, box_corners, separation
from tests.scripts_gen import examples


def crossing(b_start_y: float) -> str:
    """A drives east along y = 6 (line 8), B north along x = 0 (line 9), both from the start."""
    return f"""from ccr import *

scene(width=12, depth=12)
a = robot("A", color(255, 0, 0))
b = robot("B", color(0, 0, 255))
initialPose(a, -5, 6, east)
initialPose(b, 0, {b_start_y}, north)
move(a, 10)
move(b, 11)
"""


#: B starts here: it enters the crossing 0.05 s after A has left it (A leaves at 21.37 s, B
#: enters at 21.42 s; measured on the footprints every 0.5 ms).  Both overlap in one 0.1 s cell.
NEAR_Y = 0.4675
#: B starts 0.5 m further on: it is in the crossing while A still is (a contact of the plan).
HIT_Y = 0.9675


@pytest.fixture(scope="module")
def near() -> CompileResult:
    return compile_source(crossing(NEAR_Y), "near.py")


def codes(result: CompileResult, drift: float = 0.05) -> list[str]:
    return [d.code for d in verify(result.plan, drift=drift).diagnostics]


def test_near_miss_is_a_drift_collision_at_five_percent(near: CompileResult) -> None:
    rep = analyze_timing(near.plan, drift=0.05)
    assert [d.code for d in rep.diagnostics] == ["drift-collision"]
    c = rep.conflicts[0]
    assert (c.first, c.second) == ("A", "B")
    # Planned gap 0.05 s, found at a resolution of a few milliseconds.
    assert 0.03 <= c.gap <= 0.0505
    # 21.374 (1 + e) = 21.4245 (1 - e): e = 0.118 %; the sub-cell resolution makes it a bit less.
    assert 0.0008 <= c.min_drift <= 0.0013
    assert "add synchronize(A, B) after line 8" in rep.diagnostics[0].message
    assert rep.stats["near_misses"] >= 1


def test_near_miss_reported_by_verify_and_not_by_geometry(near: CompileResult) -> None:
    assert codes(near) == ["drift-collision"]


def test_no_drift_collision_without_drift(near: CompileResult) -> None:
    assert analyze_timing(near.plan, drift=0.0).diagnostics == []
    assert codes(near, drift=0.0) == []


def test_nominal_collision_is_only_a_collision() -> None:
    hit = compile_source(crossing(HIT_Y), "hit.py")
    found = codes(hit)
    assert "collision" in found
    assert "drift-collision" not in found


def test_suggested_synchronize_removes_the_finding(near: CompileResult) -> None:
    rep = analyze_timing(near.plan, drift=0.05)
    m = re.search(r"add synchronize\(A, B\) after line (\d+)", rep.diagnostics[0].message)
    assert m is not None and "move" not in rep.diagnostics[0].message[m.end() :]
    line = int(m.group(1))
    lines = crossing(NEAR_Y).splitlines()
    lines.insert(line, "synchronize(a, b)")
    fixed = compile_source("\n".join(lines) + "\n", "near_fixed.py")
    assert "drift-collision" not in codes(fixed)
    assert codes(fixed) == []


def _rectangle(cx: float, cy: float, heading: float, length: float, width: float) -> np.ndarray:
    u = np.array([math.cos(heading), math.sin(heading)])
    v = np.array([-u[1], u[0]])
    signs = ((1, -1), (-1, -1), (-1, 1), (1, 1))
    return np.array([[[*(np.array([cx, cy]) + su * length / 2 * u + sv * width / 2 * v)] for su, sv in signs]])


_rect = st.tuples(
    st.floats(-5.0, 5.0), st.floats(0.0, 6.0), st.floats(0.0, 6.3), st.floats(0.0, 1.0), st.floats(0.0, 1.0)
)


@settings(max_examples=examples(200), deadline=None)
@given(a=_rect, b=_rect, near=st.booleans())
def test_plain_float_separation_is_rect_separation_to_the_bit(
    a: tuple[float, ...], b: tuple[float, ...], near: bool
) -> None:
    ra = _rectangle(*a)
    rb = _rectangle(a[0] + b[0] / 10, a[1] + b[1] / 10, *b[2:]) if near else _rectangle(*b)
    assert separation(box_corners(ra), box_corners(rb)) == float(rect_separation(ra, rb)[0])


def test_halving_boxes_are_the_boxes_of_each_half(near: CompileResult) -> None:
    """Every interval the near-miss search can reach gets the box ``NominalGeometry.box`` builds
    for it, to the bit, from the halving's one evaluation of the plan."""
    geo = NominalGeometry(near.plan, 0.05)
    for robot, t0, t1 in (("A", 21.3, 21.4), ("B", 21.35, 21.43), ("A", 0.0, 0.1), ("B", 40.0, 40.07)):
        halving = geo.halving_boxes(robot, t0, t1, True, NEAR_RESOLUTION)
        todo, seen = [(t0, t1)], 0
        while todo:
            x0, x1 = todo.pop()
            seen += 1
            assert halving.box(x0, x1) == box_corners(geo.box(robot, x0, x1, True))
            if x1 - x0 > NEAR_RESOLUTION:
                xm = 0.5 * (x0 + x1)
                todo += [(x0, xm), (xm, x1)]
        assert seen >= 63
        assert len(halving._boxes) == seen  # the tree built in arrays is the search's, no more
    standing = geo.halving_boxes("A", 5.0, 5.1, False, NEAR_RESOLUTION)
    assert standing.box(5.0, 5.1) == box_corners(geo.box("A", 5.0, 5.1, False))


@settings(max_examples=examples(100), deadline=None)
@given(k=st.integers(1, 90), scale=st.floats(1e-3, 1e3), seed=st.integers(0, 2**32 - 1))
def test_boxes_of_a_halving_at_once_are_each_box_alone(k: int, scale: float, seed: int) -> None:
    """``_boxes_around`` (stacked matmul) and ``_shapes`` give each box's ``_box_around`` and
    ``box_corners`` to the bit; BLAS may fuse the dot products, so only the same kernel agrees.
    Some boxes stand still (all samples equal: a zero axis) or are degenerate."""
    rng = np.random.default_rng(seed)
    c = rng.normal(size=(k, 3, 4, 2)) * scale + rng.uniform(-10.0, 10.0)
    still = rng.random(k) < 0.2
    c[still] = c[still][:, :1]
    c[rng.random(k) < 0.05] = 0.0
    margin = np.abs(rng.normal(size=k)) * scale * rng.uniform(0.0, 0.1)
    got = _boxes_around(c, margin)
    for i in range(k):
        want = _box_around(c[i], float(margin[i]))
        assert np.array_equal(got[i : i + 1], want, equal_nan=True)
    assert _shapes(got) == [box_corners(got[i : i + 1]) for i in range(k)]
