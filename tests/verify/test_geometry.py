"""Geometric verification: planted cases with known answers and a brute-force property."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ccr.diagnostics import Diagnostic
from ccr.ir import FloatArray, Scene
from ccr.ir.robot_types import EV3, HUMAN
from ccr.schedule import Plan
from ccr.verify.footprint import footprint_corners, rect_signed_distance
from ccr.verify.geometry import check_geometry
from tests.verify.plan_builder import area, make_plan, robot

DT = 0.02
#: Episode ends are refined to dt / 16**3; allow a little more.
T_TOL = 1e-4


def _only(diags: Sequence[Diagnostic], code: str) -> list[Diagnostic]:
    return [d for d in diags if d.code == code]


def test_crossing_robots_collide_in_the_right_window() -> None:
    # Nille drives east along y = 1, Frederik north along x = 0; both pass (0, 1) at t = 2 s.
    a = robot("Nille", (-1.0, 1.0, 90.0), [("move", 2.0, 0.5)], line0=31)
    b = robot("Frederik", (0.0, 0.2, 0.0), [("move", 2.0, 0.5)], line0=44)
    diags = check_geometry(make_plan([a, b]))
    (col,) = _only(diags, "collision")
    # Rectangles overlap in x when -1 + 0.5t + 0.18 > -0.11 and -1 + 0.5t - 0.12 < 0.11, and in
    # y when 0.2 + 0.5t + 0.18 > 0.89 and 0.2 + 0.5t - 0.12 < 1.11: t in (1.42, 2.06).
    assert col.severity == "error"
    assert col.t_start == pytest.approx(1.42, abs=T_TOL)
    assert col.t_end == pytest.approx(2.06, abs=T_TOL)
    assert set(col.robots) == {"Nille", "Frederik"}
    assert [str(s) for s in col.src] == ["show.py:31", "show.py:44"]
    assert col.format().startswith(
        "show.py:31: error[collision]: Nille and Frederik touch from 1.42 s to 2.06 s "
        "(Nille: move at show.py:31, Frederik: move at show.py:44)"
    )


@pytest.mark.parametrize(("gap", "clearance", "expect"), [
    (0.01, 0.0, False),  # side by side, 1 cm apart
    (-0.01, 0.0, True),  # overlapping by 1 cm
    (0.01, 0.02, True),  # 1 cm apart but 2 cm clearance asked for
    (0.01, 0.009, False),
])
def test_side_by_side(gap: float, clearance: float, expect: bool) -> None:
    dx = EV3.footprint.width + gap
    a = robot("A", (0.0, 0.5, 0.0), [("move", 2.0, 0.3)])
    b = robot("B", (dx, 0.5, 0.0), [("move", 2.0, 0.3)])
    cols = _only(check_geometry(make_plan([a, b]), clearance=clearance), "collision")
    assert bool(cols) is expect
    if expect:
        (col,) = cols
        assert col.t_start == pytest.approx(0.0)
        assert col.t_end == pytest.approx(2.0 / 0.3, abs=DT)
        if gap < 0:
            assert "deepest overlap 1.0 cm" in col.message
        else:
            assert "closest 1.0 cm" in col.message


def test_entering_and_leaving_a_forbidden_area() -> None:
    scene = Scene(6.0, 4.0, forbidden_areas=(area("green stuff", -0.5, 1.5, 0.5, 2.5, line=3),))
    a = robot("Nille", (-2.0, 2.0, 90.0), [("move", 4.0, 0.5)], line0=14)
    (fa,) = _only(check_geometry(make_plan([a], scene)), "forbidden-area")
    # Front at x + 0.18 reaches -0.5 when x = -0.68 (t = 2.64); back x - 0.12 leaves 0.5 at t = 5.24.
    assert fa.severity == "warning"
    assert fa.t_start == pytest.approx(2.64, abs=T_TOL)
    assert fa.t_end == pytest.approx(5.24, abs=T_TOL)
    assert "green stuff" in fa.message
    assert [str(s) for s in fa.src] == ["show.py:14", "show.py:3"]
    # Penetration depth: the shortest way out is 2.11 - 1.5 = 0.61 m down, at mid-crossing.
    assert "up to 61.0 cm deep" in fa.message


def test_entering_through_a_door_is_a_warning() -> None:
    a = robot("Nille", (0.0, -0.5, 0.0), [("move", 1.5, 0.5)])
    diags = check_geometry(make_plan([a]))
    (out,) = diags
    assert out.code == "outside-scene"
    assert out.severity == "warning"
    assert out.t_start == pytest.approx(0.0)
    # The back of the footprint (0.12 m behind the axle) crosses y = 0 when y = 0.12.
    assert out.t_end == pytest.approx((0.12 + 0.5) / 0.5, abs=T_TOL)
    assert "up to 62.0 cm beyond the edge" in out.message


def test_leaving_through_a_side_door() -> None:
    a = robot("Nille", (2.5, 2.0, 90.0), [("move", 1.0, 0.5)])
    (out,) = check_geometry(make_plan([a]))
    assert out.code == "outside-scene"
    # Front corner 0.18 m ahead reaches x = 3 when x = 2.82: t = 0.64; until the end.
    assert out.t_start == pytest.approx(0.64, abs=T_TOL)
    assert out.t_end == pytest.approx(2.0)


def test_a_robot_waiting_where_another_passes() -> None:
    waiter = robot("Nille", (0.0, 1.0, 90.0), [("wait", 10.0)], line0=20)
    passer = robot("Frederik", (0.0, 0.2, 0.0), [("move", 2.8, 0.5)], line0=30)
    (col,) = _only(check_geometry(make_plan([waiter, passer])), "collision")
    assert col.t_start == pytest.approx(1.02, abs=T_TOL)
    assert col.t_end == pytest.approx(2.06, abs=T_TOL)
    assert "Nille: wait at show.py:20" in col.message


def test_waiting_where_another_passed_earlier_is_fine() -> None:
    waiter = robot("Nille", (-1.0, 1.0, 90.0), [("wait", 5.0), ("move", 1.0, 0.5), ("wait", 3.0)])
    passer = robot("Frederik", (0.0, 0.2, 0.0), [("move", 2.8, 0.5)])
    assert _only(check_geometry(make_plan([waiter, passer])), "collision") == []


def test_human_performers_take_part() -> None:
    human = robot("Mette", (0.0, 1.0, 90.0), [("wait", 4.0)], rtype=HUMAN)
    ev3 = robot("Nille", (0.0, 0.2, 0.0), [("move", 1.0, 0.3)])
    (col,) = _only(check_geometry(make_plan([human, ev3])), "collision")
    # Human is 0.4 x 0.5 m centred on (0, 1) facing east: y from 0.75; EV3 front at y + 0.18.
    assert col.t_start == pytest.approx((0.75 - 0.18 - 0.2) / 0.3, abs=T_TOL)


def test_fast_thin_crossing_between_samples_is_found() -> None:
    # At 40 m/s a robot moves 80 cm per 20 ms sample, more than both footprints together
    # (0.30 + 0.22 m): the contact lies strictly between the samples at 0.04 s and 0.06 s and
    # must still be found by the motion bound.
    a = robot("Fast", (-2.0, 1.0, 90.0), [("move", 4.0, 40.0)])
    b = robot("Still", (0.01, 1.0, 0.0), [("wait", 1.0)])
    (col,) = _only(check_geometry(make_plan([a, b], dt=DT)), "collision")
    assert col.t_start == pytest.approx((2.0 - 0.28) / 40.0, abs=T_TOL)
    assert col.t_end == pytest.approx((2.0 + 0.24) / 40.0, abs=T_TOL)


def test_distance_matches_fcl() -> None:
    import fcl

    rng = np.random.default_rng(7)
    n = 200
    xa, ya, ha = rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n), rng.uniform(0, 360, n)
    xb, yb, hb = rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n), rng.uniform(0, 360, n)
    ca = footprint_corners(EV3, xa, ya, ha)
    cb = footprint_corners(EV3, xb, yb, hb)
    ours = rect_signed_distance(ca, cb)
    fp = EV3.footprint
    for i in range(n):
        objs = []
        for c, h in ((ca[i], ha[i]), (cb[i], hb[i])):
            r = math.radians(90.0 - h)  # compass heading -> maths angle of the length axis
            rot = np.array([[math.cos(r), -math.sin(r), 0], [math.sin(r), math.cos(r), 0], [0, 0, 1]])
            centre = np.append(c.mean(axis=0), 0.0)
            objs.append(fcl.CollisionObject(fcl.Box(fp.length, fp.width, 0.1),
                                            fcl.Transform(rot, centre)))
        res = fcl.CollisionResult()
        hit = fcl.collide(objs[0], objs[1], fcl.CollisionRequest(), res)
        if hit:
            assert ours[i] <= 1e-9
        else:
            dres = fcl.DistanceResult()
            d = fcl.distance(objs[0], objs[1], fcl.DistanceRequest(), dres)
            assert ours[i] == pytest.approx(d, abs=1e-6)


# --- Property: agrees with a dense brute-force check ---------------------------------------


def _brute_corners(
    x: FloatArray, y: FloatArray, h: FloatArray, length: float, width: float, offset: float
) -> FloatArray:
    """Independent corner computation for the brute force (compass headings)."""
    r = np.radians(h)
    f = np.stack([np.sin(r), np.cos(r)], -1)
    rt = np.stack([np.cos(r), -np.sin(r)], -1)
    c = np.stack([x, y], -1) + offset * f
    out = [c + sa * length / 2 * f + sb * width / 2 * rt for sa, sb in
           ((1, 1), (1, -1), (-1, -1), (-1, 1))]
    return np.stack(out, 1)


def _brute_penetration(ca: FloatArray, cb: FloatArray) -> FloatArray:
    """SAT: the smallest projection overlap over the four edge normals (> 0 iff overlapping)."""
    depth = np.full(ca.shape[0], np.inf)
    for c in (ca, cb):
        for e in (c[:, 1] - c[:, 0], c[:, 2] - c[:, 1]):
            axis = e / np.linalg.norm(e, axis=-1, keepdims=True)
            pa = np.einsum("nd,nkd->nk", axis, ca)
            pb = np.einsum("nd,nkd->nk", axis, cb)
            ov = np.minimum(pa.max(1), pb.max(1)) - np.maximum(pa.min(1), pb.min(1))
            depth = np.minimum(depth, ov)
    return depth


def _corners_of(plan: Plan, name: str, t):  # type: ignore[no-untyped-def]
    rp = plan.robot(name)
    s = rp.state_at(t)
    fp = rp.decl.type.footprint
    return _brute_corners(s.x, s.y, s.heading, fp.length, fp.width, fp.offset)


moves = st.one_of(
    st.tuples(st.just("move"), st.floats(-1.5, 1.5).filter(lambda d: abs(d) > 0.05),
              st.floats(0.2, 1.0)),
    st.tuples(st.sampled_from(["circleLeft", "circleRight"]), st.floats(0.25, 1.0),
              st.floats(10.0, 180.0), st.floats(0.2, 1.0)),
    st.tuples(st.just("wait"), st.floats(0.1, 1.5)),
)
robots_st = st.lists(
    st.tuples(st.floats(-0.6, 0.6), st.floats(0.6, 1.8), st.floats(0.0, 360.0),
              st.lists(moves, min_size=1, max_size=3), st.booleans()),
    min_size=2, max_size=3,
)


#: Depth (m) below which a brute-force contact need not be reported, and time slack (s): the
#: checker misses nothing deeper than its 1e-5 m tolerance, the brute force steps 1 ms.
DEPTH_TOL = 1e-4
FINE = 0.001


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(robots_st)
def test_agrees_with_dense_brute_force(specs) -> None:  # type: ignore[no-untyped-def]
    built = []
    for i, (x, y, h, mv, human) in enumerate(specs):
        built.append(robot(f"R{i}", (x, y, h), mv, rtype=HUMAN if human else EV3))
    plan = make_plan(built, Scene(20.0, 20.0))
    diags = _only(check_geometry(plan), "collision")
    t = np.arange(0.0, plan.duration + FINE / 2, FINE)
    names = [rp.name for rp in plan.robots]
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            depth = _brute_penetration(_corners_of(plan, a, t), _corners_of(plan, b, t))
            eps = [d for d in diags if set(d.robots) == {a, b}]
            covered = np.zeros(t.shape, dtype=bool)
            for d in eps:
                assert d.t_start is not None and d.t_end is not None
                covered |= (t >= d.t_start - FINE) & (t <= d.t_end + FINE)
                # Nothing reported that the brute force does not see (or that is too short for
                # its step to land in).
                inside = (t >= d.t_start) & (t <= d.t_end)
                assert d.t_end - d.t_start < 2 * FINE or (depth[inside] > -DEPTH_TOL).any()
            missed = (depth > DEPTH_TOL) & ~covered
            assert not missed.any(), (a, b, t[missed][:5])


@pytest.mark.slow
@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(robots_st)
def test_agrees_with_dense_brute_force_many(specs) -> None:  # type: ignore[no-untyped-def]
    test_agrees_with_dense_brute_force.hypothesis.inner_test(specs)  # type: ignore[attr-defined]


# --- The broad phase, batching and parallel runs change nothing ----------------------------

crowd_st = st.lists(
    st.tuples(st.floats(-2.0, 2.0), st.floats(0.3, 3.7), st.floats(0.0, 360.0),
              st.lists(moves, min_size=1, max_size=6), st.booleans()),
    min_size=2, max_size=9,
)


def _crowd_plan(specs, with_area: bool) -> Plan:  # type: ignore[no-untyped-def]
    built = [robot(f"R{i}", (x, y, h), mv, rtype=HUMAN if human else EV3)
             for i, (x, y, h, mv, human) in enumerate(specs)]
    areas = (area("pit", -0.4, 1.6, 0.4, 2.4),) if with_area else ()
    return make_plan(built, Scene(5.0, 4.0, forbidden_areas=areas))


def _one_box_per_block(plan: Plan, clearance: float) -> tuple[dict[tuple[int, int], set[int]], ...]:
    """The broad phase by its definition: one fcl manager holding every block's own box."""
    from ccr.verify.geometry import BLOCK_SAMPLES, _block_boxes, _box_object, _broadphase_pairs
    from ccr.verify.motion import RobotMotion, plan_grid

    grid = plan_grid(plan)
    g = clearance / 2.0 + 1e-9
    objects, owner = [], []
    for r, rp in enumerate(plan.robots):
        for k, box in enumerate(_block_boxes(RobotMotion(rp, grid, clearance), BLOCK_SAMPLES, g)):
            objects.append(_box_object(box, k + 0.25, k + 0.75))
            owner.append((r, k))
    for i, a in enumerate(plan.scene.forbidden_areas):
        x0, y0, x1, y1 = a.bounds
        objects.append(_box_object((x0 - g, y0 - g, x1 + g, y1 + g), -1.0, 1e6))
        owner.append((-1 - i, 0))
    pairs: dict[tuple[int, int], set[int]] = {}
    areas: dict[tuple[int, int], set[int]] = {}
    for i, j in _broadphase_pairs(objects):
        (ri, ki), (rj, kj) = sorted((owner[i], owner[j]), reverse=True)
        if rj >= 0 and ri != rj and ki == kj:
            pairs.setdefault((rj, ri), set()).add(ki)
        elif rj < 0 <= ri:
            areas.setdefault((ri, -1 - rj), set()).add(ki)
    return pairs, areas


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(crowd_st, st.booleans(), st.sampled_from([0.0, 0.05]))
def test_the_sliced_broad_phase_finds_the_blocks_of_one_box_per_block(specs, with_area, clearance) -> None:  # type: ignore[no-untyped-def]
    from ccr.verify.geometry import _broad_phase
    from ccr.verify.motion import RobotMotion, plan_grid

    plan = _crowd_plan(specs, with_area)
    motions = [RobotMotion(rp, plan_grid(plan), clearance) for rp in plan.robots]
    pairs, areas = _broad_phase(motions, plan.scene.forbidden_areas, clearance)
    want_pairs, want_areas = _one_box_per_block(plan, clearance)
    assert {k: set(v) for k, v in pairs.items()} == want_pairs
    assert {k: set(v) for k, v in areas.items()} == want_areas


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(crowd_st, st.booleans())
def test_searching_together_finds_what_each_search_finds_alone(specs, with_area) -> None:  # type: ignore[no-untyped-def]
    # Lines and arcs evaluate exactly elementwise, so batching must not change a single bit:
    # a misrouted answer would.  One problem per unit is each search on its own.
    import ccr.verify.geometry as geometry

    plan = _crowd_plan(specs, with_area)
    together = check_geometry(plan, clearance=0.02)
    old = geometry.UNIT_PROBLEMS
    geometry.UNIT_PROBLEMS = 1
    try:
        alone = check_geometry(plan, clearance=0.02)
    finally:
        geometry.UNIT_PROBLEMS = old
    assert [repr(d) for d in together] == [repr(d) for d in alone]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(crowd_st, st.booleans(), st.sampled_from([0.0, 0.02, 0.05]))
def test_gaps_where_the_search_cannot_need_the_distance_change_no_episode(specs, with_area, clearance) -> None:  # type: ignore[no-untyped-def]
    # The searches start from separating-axis gaps wherever exact distances cannot change their
    # decisions (episodes.exact_needed): every diagnostic, to the last bit of its window and
    # extreme, must be the one of exact distances at every candidate sample.
    import ccr.verify.geometry as geometry
    from ccr.verify.footprint import rect_signed_distance

    plan = _crowd_plan(specs, with_area)
    fast = check_geometry(plan, clearance=clearance)
    kept = geometry._sample_distances

    def exact(ca, cb, deltas, thr):  # type: ignore[no-untyped-def]
        return rect_signed_distance(np.concatenate(ca), np.concatenate(cb))

    geometry._sample_distances = exact
    try:
        slow = check_geometry(plan, clearance=clearance)
    finally:
        geometry._sample_distances = kept
    assert [repr(d) for d in fast] == [repr(d) for d in slow]


def test_exact_distances_are_needed_near_the_threshold_and_around_examined_intervals() -> None:
    from ccr.verify.episodes import exact_needed

    sep = np.array([0.5, 0.5, 0.03, 0.5, -0.1, 0.5, 0.5, 0.5])
    # Interval 5 (samples 5-6) moves enough to dip below the threshold; interval 6 is the -inf
    # between two searches, never examined.
    delta = np.array([0.01, 0.01, 0.01, 0.01, 0.01, 0.99, -np.inf])
    need, near = exact_needed(sep, delta, 0.05)
    assert near.tolist() == [False, False, False, False, False, True, False]
    # Sample 2 is apart but within the threshold; sample 4 overlaps (its gap is its distance).
    assert need.tolist() == [False, False, True, False, False, True, True, False]


def test_jobs_give_the_same_diagnostics(monkeypatch: pytest.MonkeyPatch) -> None:
    import ccr.verify.geometry as geometry

    rng = np.random.default_rng(3)
    built = []
    for i in range(6):
        mv: list[tuple[object, ...]] = []
        for _ in range(8):
            mv += [("move", float(rng.uniform(0.3, 1.0)), 0.4), ("circleLeft", 0.4, 180.0, 0.3)]
        built.append(robot(f"R{i}", (-1.5 + 0.6 * i, 1.5, 0.0), mv))
    plan = make_plan(built, Scene(5.0, 4.0, forbidden_areas=(area("pit", -0.4, 1.6, 0.4, 2.4),)))
    # Small units, so that both workers get several.
    monkeypatch.setattr(geometry, "UNIT_PROBLEMS", 3)
    serial = check_geometry(plan, clearance=0.03)
    parallel = check_geometry(plan, clearance=0.03, jobs=2)
    assert any(d.code == "collision" for d in serial)
    assert [repr(d) for d in parallel] == [repr(d) for d in serial]
    with pytest.raises(ValueError, match="jobs"):
        check_geometry(plan, jobs=0)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(crowd_st)
def test_one_search_over_the_whole_show_finds_the_collisions_of_the_broad_phase(specs) -> None:  # type: ignore[no-untyped-def]
    # ``pair_episodes`` (timing verification's entry: one search driven by functions) over the
    # whole grid against check_geometry (the broad phase's runs, searched in lockstep).
    from ccr.verify.episodes import pair_episodes
    from ccr.verify.motion import RobotMotion, plan_grid

    plan = _crowd_plan(specs, with_area=False)
    grid = plan_grid(plan)
    motions = [RobotMotion(rp, grid) for rp in plan.robots]
    expected = []
    for i, a in enumerate(motions):
        for b in motions[i + 1:]:
            expected += [((a.name, b.name), ep.t_start, ep.t_end) for ep in pair_episodes(a, b, 0, grid.size - 1, 0.0)]
    found = [(d.robots, d.t_start, d.t_end) for d in _only(check_geometry(plan), "collision")]
    assert sorted(found) == sorted(expected)
