"""Unit tests of the difference-bound matrices (Bengtsson & Yi 2004 operations): the canonical
form the temporal network uses, and the zone operations of the reference zone checker."""

from __future__ import annotations

import numpy as np

from ccr.verify.dbm import DBM, INF
from tests.verify.zones import Zone


def test_zero_up_and_bounds() -> None:
    d = Zone.zero(2).up()
    assert d.upper(1) == (INF, False)
    assert d.lower(1) == (0.0, False)
    # Clocks advance together: x1 - x2 stays 0.
    assert d.v[1, 2] == 0.0 and d.v[2, 1] == 0.0


def test_constrain_closes_and_detects_emptiness() -> None:
    d = Zone.universe(2)
    d.constrain(1, 0, 5.0)  # x1 <= 5
    d.constrain(2, 1, 1.0)  # x2 - x1 <= 1
    assert d.upper(2) == (6.0, False)  # implied, by the O(n^2) closure
    d.constrain(0, 2, -6.0, strict=True)  # x2 > 6
    assert d.empty


def test_strict_bounds_tie() -> None:
    d = Zone.universe(1).constrain(1, 0, 3.0)
    assert d.satisfiable_with(0, 1, -3.0)  # x1 >= 3 touches
    assert not d.satisfiable_with(0, 1, -3.0, strict=True)  # x1 > 3 does not


def test_reset_and_inclusion() -> None:
    d = Zone.zero(2).up().constrain(1, 0, 4.0)
    d.reset(1)
    assert d.upper(1) == (0.0, False)
    assert d.upper(2) == (4.0, False)
    big = Zone.universe(2)
    assert big.includes(d)
    assert not d.includes(big)


def test_canonical_form_matches_floyd_warshall() -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        d = Zone.universe(3)
        for _ in range(4):
            i, j = rng.choice(4, 2, replace=False)
            d.constrain(int(i), int(j), float(rng.integers(-2, 6)))
        if d.empty:
            continue
        ref = DBM(d.v.copy(), d.s.copy()).canonicalize()
        assert not ref.empty
        assert np.array_equal(ref.v, d.v)


def test_extrapolation_forgets_large_constants() -> None:
    d = Zone.zero(1).up().constrain(0, 1, -10.0)  # x1 >= 10
    d.extrapolate([0.0, 3.0])
    assert d.lower(1) == (3.0, True)  # x1 > 3: all of them look alike beyond the constant
    assert d.upper(1)[0] == INF
