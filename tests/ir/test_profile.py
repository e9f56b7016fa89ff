"""Profile: the stretches of its tabulation that ``at`` computes are the whole table's numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ccr.ir.motion as motion_module
from ccr.defaults import PROFILE_STEP
from ccr.ir import Profile
from ccr.ir.motion import ProfileTables, end_speeds, evaluate_pieces, with_accelerations

jerk_pieces = st.lists(
    st.tuples(st.floats(0.0, 15.0), st.floats(-2.0, 2.0)),
    max_size=6,
)
queries = st.lists(st.floats(-1.0, 1.2), min_size=1, max_size=30)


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
