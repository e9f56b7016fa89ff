"""``has_episode`` is the yes-or-no of ``find_episodes``: on random distance functions (sums of
sines with their exact Lipschitz bound as the motion bound) and thresholds, both agree, including
contacts that fall between samples; and ``pair_touch`` agrees with ``pair_episodes`` on windows of
a compiled crowded show (the timing analysis asks the former where it used to ask the latter)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ccr.compile import compile_source
from ccr.schedule import Plan
from ccr.verify.episodes import PairTouch, find_episodes, has_episode, pair_episodes, pair_touch
from ccr.verify.footprint import FloatArray, rect_signed_distance
from ccr.verify.motion import RobotMotion, plan_grid
from tests.scripts_gen import examples

# The show generators of the benchmarks (benchmarks/ is a folder of scripts, not a package).
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

from bench_timing import show_source


@settings(max_examples=examples(60), deadline=None)
@given(
    amps=st.lists(st.floats(0.01, 1.0), min_size=1, max_size=3),
    freqs=st.lists(st.floats(0.1, 40.0), min_size=3, max_size=3),
    phases=st.lists(st.floats(0.0, 6.3), min_size=3, max_size=3),
    offset=st.floats(-0.5, 2.0),
    threshold=st.floats(0.0, 0.5),
    n=st.integers(2, 60),
    dt=st.floats(0.005, 0.2),
)
def test_has_episode_is_whether_find_episodes_finds_one(
    amps: list[float], freqs: list[float], phases: list[float], offset: float, threshold: float, n: int, dt: float
) -> None:
    terms = list(zip(amps, freqs, phases, strict=False))
    lipschitz = sum(a * w for a, w, _ in terms)

    def f_at(t: FloatArray) -> FloatArray:
        out = np.full(np.shape(t), offset)
        for a, w, p in terms:
            out = out + a * np.sin(w * np.asarray(t) + p)
        return out

    def bound(ta: FloatArray, tb: FloatArray) -> FloatArray:
        out: FloatArray = lipschitz * np.abs(np.asarray(tb) - np.asarray(ta))
        return out

    t: FloatArray = np.arange(n, dtype=np.float64) * dt
    f = f_at(t)
    delta = bound(t[:-1], t[1:])
    assert has_episode(t, f, delta, f_at, bound, threshold) == bool(find_episodes(t, f, delta, f_at, bound, threshold))


@pytest.fixture(scope="module")
def crowded() -> Plan:
    return compile_source(show_source(3, 24, seed=2), "crowded.py").plan


@settings(max_examples=examples(40), deadline=None)
@given(data=st.data(), clearance=st.sampled_from([0.0, 0.05, 0.3]))
def test_pair_touch_agrees_with_pair_episodes(crowded: Plan, data: st.DataObject, clearance: float) -> None:
    grid = plan_grid(crowded)
    a, b = data.draw(st.sampled_from([(0, 1), (1, 2), (0, 2)]))
    ma = RobotMotion(crowded.robots[a], grid, clearance)
    mb = RobotMotion(crowded.robots[b], grid, clearance)
    s0 = data.draw(st.integers(0, grid.size - 2))
    s1 = data.draw(st.integers(s0 + 1, min(grid.size - 1, s0 + 400)))
    assert pair_touch(ma, mb, s0, s1, clearance) == bool(pair_episodes(ma, mb, s0, s1, clearance))


@settings(max_examples=examples(40), deadline=None)
@given(data=st.data(), clearance=st.sampled_from([0.0, 0.05, 0.3]))
def test_pair_touch_many_windows_is_pair_touch(crowded: Plan, data: st.DataObject, clearance: float) -> None:
    # One PairTouch asked about many windows (its blocks of gaps are kept between them), short
    # ones as the near-miss rows ask and long ones across blocks as the episodes ask.
    grid = plan_grid(crowded)
    a, b = data.draw(st.sampled_from([(0, 1), (1, 2), (0, 2)]))
    ma = RobotMotion(crowded.robots[a], grid, clearance)
    mb = RobotMotion(crowded.robots[b], grid, clearance)
    touch = PairTouch(ma, mb, clearance)
    for _ in range(12):
        s0 = data.draw(st.integers(0, grid.size - 2))
        s1 = data.draw(st.integers(s0 + 1, min(grid.size - 1, s0 + data.draw(st.sampled_from([6, 400])))))
        assert touch(s0, s1) == pair_touch(ma, mb, s0, s1, clearance), (s0, s1)


#: Where robot B stands beside robot A's path: its y and heading.  Facing north it stands
#: ``y_b - 2.23`` m off A's footprint (a contact of about 2 s at a clearance above that, which a
#: coarse grid can step over); turned 45 degrees, its corner meets A's edges and corners, where
#: the exact distance and the separating-axis gap differ (by up to 4 cm).
_PASSING = [(2.229, "north"), (2.22, "north"), (2.25, "45"), (2.28, "45"), (2.32, "45")]


def _passing_show(y_b: float, heading: str) -> Plan:
    """Robot A drives east past B, which stands still (:data:`_PASSING`)."""
    src = f"""from ccr import *
scene(width=8, depth=6)
a = robot('A', color(200, 20, 90))
b = robot('B', color(20, 200, 90))
initialPose(a, -3.0, 2.0, east)
initialPose(b, 0.0, {y_b}, {heading})
move(a, 6.0)
wait(b, 1.0)
"""
    return compile_source(src, "passing.py").plan


@pytest.mark.parametrize(("y_b", "heading"), _PASSING)
def test_pair_touch_searches_between_samples_as_pair_touch(y_b: float, heading: str) -> None:
    # On grids coarse enough to step over the contact: the answers come from the gaps alone,
    # from exact distances at some samples, and from the search between samples (a contact at
    # no sample), and all are pair_touch's.
    plan = _passing_show(y_b, heading)
    seen: set[str] = set()
    for offset, step in ((0.0, 0.5), (1.5, 3.0), (0.7, 1.3)):
        grid: FloatArray = np.arange(offset, plan.duration, step)
        for clearance in (0.0, 0.01, 0.05):
            ma = RobotMotion(plan.robots[0], grid, clearance)
            mb = RobotMotion(plan.robots[1], grid, clearance)
            touch = PairTouch(ma, mb, clearance)
            for s in range(grid.size - 1):
                for width in (1, 3):
                    s1 = min(s + width, grid.size - 1)
                    want = pair_touch(ma, mb, s, s1, clearance)
                    assert touch(s, s1) == want, (offset, step, clearance, s, s1)
                    at = (rect_signed_distance(ma.corners[s : s1 + 1], mb.corners[s : s1 + 1]) < clearance - 1e-9).any()
                    seen.add("between" if want and not at else "at a sample" if want else "clear")
    assert seen == {"clear", "at a sample", "between"}




def _search_view(t: FloatArray, f: FloatArray, delta: FloatArray, thr: float) -> tuple[object, ...]:
    """What the search between samples decides from: its candidate intervals, their ends'
    times and values, and the contacts at samples."""
    contact = f < thr
    cand = ~contact[:-1] & ~contact[1:] & (0.5 * (f[:-1] + f[1:] - delta) < thr)
    ends = np.flatnonzero(cand)
    return tuple(cand.tolist()), tuple(t[ends].tolist()), tuple(f[ends].tolist()), tuple(f[ends + 1].tolist())


@pytest.mark.parametrize(("y_b", "heading"), _PASSING)
def test_pair_touch_gives_the_search_between_samples_its_exact_inputs(
    y_b: float, heading: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Where PairTouch passes gaps instead of exact distances, the search between samples must
    # see the same candidates with the same values (else it could decide a shallow contact
    # otherwise); where it skips the search, pair_touch's search has nothing to examine.
    from ccr.verify import episodes

    seen: list[tuple[object, ...]] = []
    hidden = episodes._hidden_contacts

    def recording(t: FloatArray, f: FloatArray, delta: FloatArray, thr: float):  # type: ignore[no-untyped-def]
        seen.append(_search_view(t, f, delta, thr))
        return hidden(t, f, delta, thr)

    monkeypatch.setattr(episodes, "_hidden_contacts", recording)
    plan = _passing_show(y_b, heading)
    for offset, step in ((1.5, 3.0), (0.7, 1.3), (0.0, 0.3)):
        grid: FloatArray = np.arange(offset, plan.duration, step)
        for clearance in (0.0, 0.01, 0.05, 0.1):
            ma = RobotMotion(plan.robots[0], grid, clearance)
            mb = RobotMotion(plan.robots[1], grid, clearance)
            touch = PairTouch(ma, mb, clearance)
            for s in range(grid.size - 1):
                s1 = min(s + 3, grid.size - 1)
                seen.clear()
                exact = pair_touch(ma, mb, s, s1, clearance)
                n_exact = len(seen)
                got = touch(s, s1)
                assert got == exact
                if len(seen) > n_exact:
                    assert seen[n_exact:] == seen[:n_exact]
                elif n_exact:
                    assert not any(seen[0][0])  # type: ignore[arg-type]


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.one_of(st.floats(-0.2, 0.0), st.floats(0.0, 0.08), st.floats(0.08, 0.6)),  # exact value
            # How far below it the gap lies (a fraction of it, when apart).
            st.one_of(st.floats(0.0, 1.0), st.sampled_from([0.8, 0.9, 0.97])),
            st.one_of(st.floats(0.0, 0.3), st.floats(0.3, 1.2)),  # motion bound to the next sample
        ),
        min_size=2,
        max_size=40,
    ),
    st.sampled_from([0.0, 0.05]),
    st.floats(1.0, 9.0),
)
def test_searching_from_gaps_where_no_exact_distance_is_needed_finds_the_same_episodes(
    rows: list[tuple[float, float, float]], threshold: float, wave: float
) -> None:
    # exact_needed's claim, for any exact values, any gaps below them (equal where not apart)
    # and any evaluators between samples: a search started from gaps wherever it does not need
    # the exact value makes every decision the exact search makes, so its episodes are equal.
    from ccr.verify.episodes import exact_needed, search_threshold

    f = np.array([r[0] for r in rows])
    sep = np.where(f > 0.0, f * (1.0 - np.array([r[1] for r in rows])), f)
    sep = np.where((f > 0.0) & (sep <= 0.0), f, sep)  # a gap of an apart pair is positive
    delta = np.array([r[2] for r in rows])[:-1]
    t = np.asarray(np.arange(f.size) * 0.02, dtype=np.float64)

    def f_at(times: FloatArray) -> FloatArray:
        return 0.3 * np.sin(wave * times) - 0.05

    def bound(ta: FloatArray, tb: FloatArray) -> FloatArray:
        return np.abs(tb - ta) * wave * 0.3

    need, _ = exact_needed(sep, delta, search_threshold(threshold))
    mixed = np.where(need | (sep <= 0.0), f, sep)
    want = find_episodes(t, f, delta, f_at, bound, threshold)
    got = find_episodes(t, mixed, delta, f_at, bound, threshold)
    assert got == want
