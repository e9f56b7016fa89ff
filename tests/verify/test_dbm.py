"""Unit tests of the difference-bound matrices (Bengtsson & Yi 2004 operations): the canonical
form the temporal network uses, and the zone operations of the reference zone checker."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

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


def _reference_close(v: np.ndarray, s: np.ndarray) -> bool:
    """Floyd-Warshall as ``close`` did it before its non-strict shortcut (the oracle)."""
    from ccr.verify.dbm import EPS, less_bound

    for k in range(v.shape[0]):
        cv = v[:, k : k + 1] + v[k : k + 1, :]
        cs = s[:, k : k + 1] | s[k : k + 1, :]
        better = less_bound(cv, cs, v, s)
        v[better] = cv[better]
        s[better] = cs[better]
        d = np.diagonal(v)
        if (d < -EPS).any() or ((np.abs(d) <= EPS) & np.diagonal(s)).any():
            return False
    return True


def _reference_constrain(dbm: DBM, i: int, j: int, c: float, strict: bool) -> None:
    """``DBM.constrain`` before its shortcuts (the oracle)."""
    from ccr.verify.dbm import EPS, less_bound

    v, s = dbm.v, dbm.s
    if dbm.empty or not bool(less_bound(c, strict, v[i, j], s[i, j])):
        return
    tot = v[j, i] + c
    if tot < -EPS or (abs(tot) <= EPS and (s[j, i] or strict)):
        dbm.empty = True
        return
    v[i, j], s[i, j] = c, strict
    cv = v[:, i : i + 1] + c + v[j : j + 1, :]
    cs = s[:, i : i + 1] | strict | s[j : j + 1, :]
    better = less_bound(cv, cs, v, s)
    v[better] = cv[better]
    s[better] = cs[better]


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_shortcuts_give_the_general_updates_to_the_bit(data: st.DataObject) -> None:
    """Closure and constraints, strict or not, on systems with and without strict bounds (ties
    within EPS, infinite entries): the same values, strictness and emptiness as the general
    element-wise test."""
    from ccr.verify.dbm import close

    n = data.draw(st.integers(2, 6))
    vals = st.sampled_from([INF, INF, 0.0, 1.0, 2.5, -1.0, 1.0 + 5e-10, 3.0, -0.5])
    v = np.array([[0.0 if i == j else data.draw(vals) for j in range(n)] for i in range(n)])
    strictish = data.draw(st.booleans())
    s = np.array([[strictish and i != j and data.draw(st.booleans()) for j in range(n)] for i in range(n)])
    rv, rs = v.copy(), s.copy()
    ok, rok = close(v, s), _reference_close(rv, rs)
    assert ok == rok
    if not ok:
        return
    assert v.tobytes() == rv.tobytes() and s.tobytes() == rs.tobytes()
    got, want = DBM(v, s), DBM(rv.copy(), rs.copy())
    for _ in range(data.draw(st.integers(1, 6))):
        i, j = data.draw(st.integers(0, n - 1)), data.draw(st.integers(0, n - 1))
        if i == j:
            continue
        c, strict = data.draw(vals.filter(lambda x: x < INF)), data.draw(st.booleans())
        got.constrain(i, j, c, strict)
        _reference_constrain(want, i, j, c, strict)
        assert got.empty == want.empty
        if got.empty:
            return
        assert got.v.tobytes() == want.v.tobytes() and got.s.tobytes() == want.s.tobytes()
