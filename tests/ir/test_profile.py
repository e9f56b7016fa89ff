"""Profile: the stretches of its tabulation that ``at`` computes are the whole table's numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import ccr.ir.motion as motion_module
from ccr.defaults import PROFILE_STEP
from ccr.ir import Profile
from ccr.ir.motion import ProfileTables, _knots, _knots_list, end_speeds, evaluate_pieces, with_accelerations

jerk_pieces = st.lists(
    st.tuples(st.floats(0.0, 15.0), st.floats(-2.0, 2.0)),
    max_size=6,
)
queries = st.lists(st.floats(-1.0, 1.2), min_size=1, max_size=30)


def _knots_in_arrays(pieces: list[tuple[float, float, float]], v0: float) -> list[np.ndarray]:
    """The knot recurrence as 776dec8 wrote it a second time, in float64 arrays (numpy scalar
    arithmetic): the oracle that the one recurrence left, in Python floats, must equal."""
    n = len(pieces)
    tk, sk, vk, ak, jk = (np.zeros(n + 1) for _ in range(5))
    vk[0] = v0
    for i, (d, a0, j) in enumerate(pieces):
        ak[i] = a0
        jk[i] = j
        tk[i + 1] = tk[i] + d
        sk[i + 1] = sk[i] + vk[i] * d + a0 * d * d / 2.0 + j * d**3 / 6.0
        vk[i + 1] = vk[i] + a0 * d + j * d * d / 2.0
        ak[i + 1] = a0 + j * d
    return [tk, sk, vk, ak, jk]


#: Any float (overflow, inf and nan included), the plan's range, and ints (a caller's literals).
knot_numbers = st.one_of(st.floats(), st.floats(-1e6, 1e6), st.integers(-(2**40), 2**40))


@settings(max_examples=400, deadline=None)
@example(pieces=[(1, 1, 0)], v0=2**53 + 1)  # an int v0 adds in floating point, as a float64 array's did
@given(pieces=st.lists(st.tuples(knot_numbers, knot_numbers, knot_numbers), max_size=8), v0=knot_numbers)
def test_the_knots_are_the_float64_recurrence_bit_for_bit(pieces: list[tuple[float, float, float]], v0: float) -> None:
    """``_knots`` and ``_knots_list`` (what ``evaluate_pieces`` and ``ProfileTables`` read) are the
    recurrence as float64 arrays computed it, to the bit, or both overflow."""
    with np.errstate(all="ignore"):  # the array form warns of the overflows the property seeks out
        try:
            old: list[np.ndarray] | None = _knots_in_arrays(pieces, v0)
        except OverflowError:  # d**3 of a Python float beyond 1e102
            old = None
    try:
        arrays: list[np.ndarray] | None = list(_knots(pieces, v0))
        lists = [np.array(x, dtype=np.float64) for x in _knots_list(pieces, v0)]
    except OverflowError:
        arrays = None
    if old is None or arrays is None:
        assert old is None and arrays is None
        return
    for before, now, listed in zip(old, arrays, lists, strict=True):
        assert now.dtype == np.float64 and now.shape == before.shape
        _assert_same_bits(now, before)
        _assert_same_bits(listed, before)


def _assert_same_bits(mine: np.ndarray, old: np.ndarray) -> None:
    """Equal to the bit (zeros' signs included), nan where the old is nan: a nan's payload and
    sign follow the operand order the C compiler chose for each library, which no result keeps."""
    nan = np.isnan(old)
    assert np.array_equal(np.isnan(mine), nan)
    assert np.array_equal(mine[~nan].view(np.int64), old[~nan].view(np.int64))


def _whole_table(profile: Profile) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The tabulation as it was computed before it stopped being kept (linspace, then clean-up)."""
    duration = float(sum(p[0] for p in profile.pieces))
    count = max(2, math.ceil(duration / PROFILE_STEP - 1e-9) + 1)
    t = np.linspace(0.0, duration, count)
    s, v, a = evaluate_pieces(profile.pieces, profile.v0, t)
    s = np.minimum(np.maximum.accumulate(np.maximum(s, 0.0)), profile.length)
    s[-1] = profile.length
    v = np.maximum(v, 0.0)
    v[-1] = v[-1] if v[-1] > 1e-9 else 0.0
    a[-1] = 0.0
    return t, s, v, a


@pytest.mark.parametrize("checkpoint", [97, 4096])
@settings(max_examples=30, deadline=None)
@given(jerks=jerk_pieces, v0=st.sampled_from([0.0, 0.05, 0.3]), length=st.floats(0.0, 5.0), fractions=queries)
def test_at_interpolates_the_whole_table_exactly(
    checkpoint: int,
    jerks: list[tuple[float, float]],
    v0: float,
    length: float,
    fractions: list[float],
) -> None:
    kept_checkpoint = motion_module._CHECKPOINT
    motion_module._CHECKPOINT = checkpoint  # short stretches between running maxima: more of them used
    try:
        _check_against_whole_table(jerks, v0, length, fractions)
    finally:
        motion_module._CHECKPOINT = kept_checkpoint


def _check_against_whole_table(
    jerks: list[tuple[float, float]], v0: float, length: float, fractions: list[float]
) -> None:
    profile = Profile(with_accelerations(jerks), v0, length)
    t, s, v, a = _whole_table(profile)
    for mine, whole in zip(profile.tabulation(), (t, s, v, a), strict=True):
        assert np.array_equal(mine, whole)
    assert profile.duration == t[-1]
    assert profile.end_speed == v[-1]
    # Times spread over the profile, and clusters deep inside it (verification's refinements).
    for times in (np.array(fractions) * profile.duration, t[-1] * 0.7 + np.array(fractions) * 0.01):
        s_at, v_at = profile.at(times)
        clipped = np.clip(times, 0.0, profile.duration)
        assert np.array_equal(s_at, np.interp(clipped, t, s))
        assert np.array_equal(v_at, np.interp(clipped, t, v))


def test_the_tabulation_is_not_kept() -> None:
    profile = Profile.from_jerks([(30.0, 0.01), (30.0, -0.01)], 0.0, 9.0)
    profile.at(np.array([45.0]))
    kept = [getattr(profile, name) for name in Profile.__slots__ if name != "pieces"]
    assert all(not isinstance(value, np.ndarray) or value.size < 10 for value in kept), kept


profile_specs = st.lists(
    st.tuples(jerk_pieces, st.sampled_from([0.0, 0.05, 0.3]), st.floats(0.0, 5.0), queries), min_size=1, max_size=8
)


@pytest.mark.parametrize("chunk", [3, 1 << 17])
@settings(max_examples=40, deadline=None)
@given(specs=profile_specs)
def test_profile_tables_equal_each_profile_bit_for_bit(
    chunk: int, specs: list[tuple[list[tuple[float, float]], float, float, list[float]]]
) -> None:
    """ProfileTables: every table is its profile's tabulation and ``at`` is ``Profile.at``, bit for
    bit, whatever the profiles beside it and however they are cut into chunks."""
    kept_chunk = motion_module._TABLE_CHUNK
    motion_module._TABLE_CHUNK = chunk  # chunks of one profile each (the budget is below any table)
    try:
        profiles = [Profile(with_accelerations(jerks), v0, length) for jerks, v0, length, _ in specs]
        # Profiles that are already exact ones and that the clean-up changes (s falling back).
        profiles.append(Profile(((0.3, 0.0, 0.0),), 0.0, 0.0))
        profiles.append(Profile(((0.4, -1.0, 0.0),), 0.2, 0.01))
        profiles.append(Profile((), 0.0, 0.0))
        tables = ProfileTables(profiles)
    finally:
        motion_module._TABLE_CHUNK = kept_chunk
    seg: list[int] = []
    times: list[float] = []
    for i, p in enumerate(profiles):
        t, s, v, _ = p.tabulation()
        a, b = int(tables.first[i]), int(tables.last[i]) + 1
        assert np.array_equal(tables.t[a:b], t)
        assert np.array_equal(tables.s[a:b], s)
        assert np.array_equal(tables.v[a:b], v)
        fractions = specs[i][3] if i < len(specs) else [0.0, 0.5, 1.0, 1.1]
        # Spread over the profile, on its table's own times, and clustered deep inside it.
        for ts in (np.array(fractions) * p.duration, t[:: max(1, t.size // 7)], t[-1] * 0.7 + np.array(fractions) * 0.01):
            seg.extend([i] * len(ts))
            times.extend(ts.tolist())
    seg_a = np.array(seg, dtype=np.intp)
    times_a = np.array(times)
    order = np.random.default_rng(len(times)).permutation(len(times))  # not grouped by profile
    s_all, v_all = tables.at(seg_a[order], times_a[order])
    for i, p in enumerate(profiles):
        mine = order[seg_a[order] == i]
        pick = seg_a[order] == i
        s_own, v_own = p.at(times_a[mine])
        assert np.array_equal(s_all[pick], s_own)
        assert np.array_equal(v_all[pick], v_own)


@settings(max_examples=40, deadline=None)
@given(specs=profile_specs)
def test_end_speeds_equal_each_profiles_end_speed(
    specs: list[tuple[list[tuple[float, float]], float, float, list[float]]],
) -> None:
    profiles = [Profile(with_accelerations(jerks), v0, length) for jerks, v0, length, _ in specs]
    profiles += [Profile((), 0.3, 0.0), Profile(((0.5, 0.0, 0.0),), 0.2, 0.1)]  # a hand-over speed kept
    assert end_speeds(profiles) == [p.end_speed for p in profiles]
    assert end_speeds([]) == []


def _old_search(xp: np.ndarray, first: np.ndarray, last: np.ndarray, x: np.ndarray, guess: np.ndarray) -> np.ndarray:
    """The knot search as 776dec8 wrote it twice (``ProfileTables.at``, the verifier's
    ``_ProfileTable.progress``), after the guess each computed."""
    j: np.ndarray = first + np.clip(guess, 0.0, (last - first).astype(np.float64)).astype(np.intp)
    while True:
        up = (j < last) & (xp[np.minimum(j + 1, last)] <= x)
        down = (j > first) & (xp[j] > x)
        if not (up.any() or down.any()):
            break
        j = j + up - down
    return j


def _old_progress_interpolation(
    xp: np.ndarray, fp: np.ndarray, j: np.ndarray, first: np.ndarray, last: np.ndarray, x: np.ndarray
) -> np.ndarray:
    """The verifier's copy of np.interp's arithmetic at 776dec8 (``_ProfileTable.progress``)."""
    out: np.ndarray = fp[j].copy()
    inner = np.flatnonzero((j < last) & (xp[j] != x) & (x >= xp[first]))
    if inner.size:
        k = j[inner]
        xi = x[inner]
        slope = (fp[k + 1] - fp[k]) / (xp[k + 1] - xp[k])
        val = slope * (xi - xp[k]) + fp[k]
        bad = np.isnan(val)
        if bad.any():
            val[bad] = slope[bad] * (xi[bad] - xp[k[bad] + 1]) + fp[k[bad] + 1]
            still = np.isnan(val) & (fp[k] == fp[k + 1])
            val[still] = fp[k[still]]
        out[inner] = val
    below = x < xp[first]
    out[below] = fp[first[below]]
    return out


#: A table: non-decreasing times (repeated ones and subnormal spacings included) and any values
#: (infinite ones reach np.interp's fall-backs).
knot_tables = st.lists(
    st.tuples(
        st.one_of(st.floats(0.0, 10.0), st.sampled_from([0.0, 5e-324, 1e-320, 1.0])),
        st.one_of(st.floats(-1e6, 1e6), st.floats(allow_nan=False), st.sampled_from([math.inf, -math.inf])),
    ),
    min_size=1,
    max_size=12,
).map(lambda rows: (np.sort(np.array([r[0] for r in rows])), np.array([r[1] for r in rows])))


@settings(max_examples=200, deadline=None)
@given(tables=st.lists(knot_tables, min_size=1, max_size=5), data=st.data())
def test_the_knot_search_and_interpolation_are_the_old_ones(
    tables: list[tuple[np.ndarray, np.ndarray]], data: st.DataObject
) -> None:
    """``ProfileTables.knots`` and ``interpolate``, which ``ProfileTables.at`` and the verifier's
    ``_ProfileTable.progress`` share, give 776dec8's two copies' knots and values to the bit from
    any starting guess, and they are np.interp's."""
    xp = np.concatenate([t for t, _ in tables])
    fp = np.concatenate([v for _, v in tables])
    sizes = np.array([t.size for t, _ in tables], dtype=np.intp)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.intp)
    n = data.draw(st.integers(1, 40))
    seg = np.array(data.draw(st.lists(st.integers(0, len(tables) - 1), min_size=n, max_size=n)), dtype=np.intp)
    # Times between, before, after and exactly on the knots.
    times = st.one_of(st.floats(-1.0, 11.0), st.sampled_from(xp.tolist()))
    x = np.array(data.draw(st.lists(times, min_size=n, max_size=n)))
    guess = np.array(data.draw(st.lists(st.floats(allow_nan=False), min_size=n, max_size=n)))
    first, last = starts[seg], starts[seg] + sizes[seg] - 1
    j = ProfileTables.knots(xp, first, last, x, guess)
    assert np.array_equal(j, _old_search(xp, first, last, x, guess))
    mine = ProfileTables.interpolate(xp, fp, j, first, last, x)
    with np.errstate(all="ignore"):  # the verifier's copy computed slopes unguarded
        _assert_same_bits(mine, _old_progress_interpolation(xp, fp, j, first, last, x))
        for i in range(n):
            t_i, v_i = tables[int(seg[i])]
            _assert_same_bits(mine[i : i + 1], np.interp(x[i : i + 1], t_i, v_i))
