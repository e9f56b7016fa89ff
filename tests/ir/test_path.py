"""Path evaluation: the flattened table of many paths equals each path's own evaluation."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from ccr.ir import Path, PathPiece, PathTable, Pose

curvature = st.one_of(st.just(0.0), st.floats(-4.0, 4.0), st.floats(-1e-12, 1e-12))
piece = st.builds(
    PathPiece,
    st.sampled_from([1, -1]),
    st.one_of(st.just(0.0), st.floats(0.001, 2.0)),
    curvature,
    curvature,
)
arc = st.builds(
    lambda g, length, k: PathPiece(g, length, k, k), st.sampled_from([1, -1]), st.floats(0.0, 2.0), curvature
)
path = st.builds(
    Path,
    st.builds(Pose, st.floats(-3.0, 3.0), st.floats(-3.0, 3.0), st.floats(-720.0, 720.0)),
    st.lists(st.one_of(piece, arc, arc), min_size=0, max_size=5).map(tuple),
)


def _bits(a: np.ndarray) -> np.ndarray:
    return np.asarray(a, dtype=np.float64).view(np.int64)


@settings(max_examples=60, deadline=None)
@given(st.lists(path, min_size=1, max_size=6), st.data())
def test_the_table_evaluates_every_path_bit_for_bit_as_sample(paths: list[Path], data: st.DataObject) -> None:
    table = PathTable(paths)
    which: list[int] = []
    s: list[float] = []
    for i, p in enumerate(paths):
        # Piece boundaries, both ends and beyond them, and points in between.
        knots = np.cumsum([0.0] + [q.length for q in p.pieces]).tolist()
        inner = data.draw(st.lists(st.floats(-0.5, p.length + 0.5), max_size=6))
        for value in knots + inner + [p.length, -1.0, p.length + 1.0]:
            which.append(i)
            s.append(value)
    order = data.draw(st.permutations(range(len(s))))
    idx = np.array(which, dtype=np.intp)[list(order)]
    arc_length = np.array(s)[list(order)]
    x, y, h = table.pose(idx, arc_length)
    together = table.sample(idx, arc_length)
    for i, p in enumerate(paths):
        mine = idx == i
        smp = p.sample(arc_length[mine])
        assert np.array_equal(_bits(x[mine]), _bits(smp.x))
        assert np.array_equal(_bits(y[mine]), _bits(smp.y))
        assert np.array_equal(_bits(h[mine]), _bits(smp.heading))
        # The schedule's samples: every field, signed zeros included.
        for field in ("s", "x", "y", "heading", "curvature", "gear"):
            assert np.array_equal(_bits(getattr(together, field)[mine]), _bits(getattr(smp, field))), field
    ex, ey, eh = table.end_poses()
    for i, p in enumerate(paths):
        end = p.end_pose()
        assert (float(ex[i]), float(ey[i]), float(eh[i])) == (end.x, end.y, end.heading)


def test_an_empty_table() -> None:
    table = PathTable([])
    x, y, h = table.end_poses()
    assert x.size == y.size == h.size == 0
