"""A robot's motion as verification evaluates it: every vectorised form equals the scalar one
to the last bit (diagnostics report windows and distances from these values)."""

from __future__ import annotations

import pickle

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ccr.ir import FloatArray, Profile, Scene
from ccr.ir.robot_types import EV3, HUMAN
from ccr.schedule import evaluate_robot
from ccr.verify.footprint import footprint_corners, footprint_extent, rect_separation, rect_signed_distance
from ccr.verify.motion import MotionFleet, RobotMotion, plan_grid, tabulate_progress
from tests.verify.plan_builder import make_plan, robot

moves = st.one_of(
    st.tuples(st.just("move"), st.floats(-1.5, 1.5).filter(lambda d: abs(d) > 0.05), st.floats(0.2, 1.0)),
    st.tuples(
        st.sampled_from(["circleLeft", "circleRight"]),
        st.floats(0.25, 1.0),
        st.floats(10.0, 360.0),
        st.floats(0.2, 1.0),
    ),
    st.tuples(st.just("wait"), st.floats(0.0, 1.5)),
)


def _bits(a: FloatArray) -> FloatArray:
    return np.asarray(a, dtype=np.float64).view(np.int64)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(moves, min_size=1, max_size=6), st.sampled_from([None, 0.5]), st.booleans(), st.data())
def test_state_and_distance_travelled_equal_the_plan_s_evaluation(mv, accel, human, data) -> None:  # type: ignore[no-untyped-def]
    plan = make_plan([robot("A", (0.3, 1.0, 30.0), mv, accel=accel, rtype=HUMAN if human else EV3)], Scene(4.0, 4.0))
    rp = plan.robots[0]
    motion = RobotMotion(rp, plan_grid(plan))
    edges = [t for ps in rp.segments for t in (ps.t_start, ps.t_end, np.nextafter(ps.t_start, -1.0))]
    inner = data.draw(st.lists(st.floats(-1.0, plan.duration + 1.0), max_size=20))
    times = np.array(edges + inner + [-1.0, 0.0, plan.duration, plan.duration + 2.0])
    x, y, h = motion.state(times)
    expect = evaluate_robot(rp.decl, rp.segments, times)
    assert np.array_equal(_bits(x), _bits(expect.x))
    assert np.array_equal(_bits(y), _bits(expect.y))
    assert np.array_equal(_bits(h), _bits(expect.heading))
    # Distance travelled: each segment's profile on its own, as Profile.at computes it.
    arc = motion.arc_at(times)
    owner = np.searchsorted(motion.t_starts, times, side="right") - 1
    for i, t in enumerate(times.tolist()):
        j = int(owner[i])
        if j < 0:
            assert arc[i] == 0.0
            continue
        ps = rp.segments[j]
        s_local, _ = ps.motion.profile.at(np.array([t - ps.t_start]))
        want = motion._s_start[j] + (s_local[0] if ps.motion.path is not None else 0.0)
        assert _bits(arc[i : i + 1])[0] == _bits(np.array([want]))[0]
    # Both at once (the drift analysis's halving boxes): the same corners and distances.
    for clearance in (0.0, 0.025):
        corners, both_arc = motion.corners_and_arc(times, clearance)
        assert np.array_equal(_bits(corners), _bits(motion.corners_at(times, clearance)))
        assert np.array_equal(_bits(both_arc), _bits(arc))


def _array_separation(ca: FloatArray, cb: FloatArray) -> FloatArray:
    """rect_separation in the (n, 4, 4) array form it had before it was written out per column."""

    def normals(c: FloatArray) -> FloatArray:
        e0 = c[:, 1] - c[:, 0]
        e1 = c[:, 2] - c[:, 1]
        n = np.stack([np.stack([-e0[:, 1], e0[:, 0]], -1), np.stack([-e1[:, 1], e1[:, 0]], -1)], 1)
        norm = np.linalg.norm(n, axis=-1, keepdims=True)
        out: FloatArray = n / np.where(norm > 0.0, norm, 1.0)
        return out

    axes = np.concatenate([normals(ca), normals(cb)], axis=1)
    ax, ay = axes[:, :, None, 0], axes[:, :, None, 1]
    pa = ax * ca[:, None, :, 0] + ay * ca[:, None, :, 1]
    pb = ax * cb[:, None, :, 0] + ay * cb[:, None, :, 1]
    gap: FloatArray = np.maximum(pb.min(-1) - pa.max(-1), pa.min(-1) - pb.max(-1)).max(axis=1)
    return gap


def _array_distance(ca: FloatArray, cb: FloatArray) -> FloatArray:
    def point_segment(p: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
        abx, aby = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
        denom = abx * abx + aby * aby
        t = ((p[..., 0] - a[..., 0]) * abx + (p[..., 1] - a[..., 1]) * aby) / np.where(denom > 0.0, denom, 1.0)
        t = np.clip(t, 0.0, 1.0)
        dx, dy = p[..., 0] - (a[..., 0] + t * abx), p[..., 1] - (a[..., 1] + t * aby)
        out: FloatArray = np.sqrt(dx * dx + dy * dy)
        return out

    sep = _array_separation(ca, cb)
    d_ab = point_segment(ca[:, :, None, :], cb[:, None, :, :], np.roll(cb, -1, axis=1)[:, None, :, :])
    d_ba = point_segment(cb[:, :, None, :], ca[:, None, :, :], np.roll(ca, -1, axis=1)[:, None, :, :])
    out: FloatArray = np.where(sep > 0.0, np.minimum(d_ab.min(axis=(1, 2)), d_ba.min(axis=(1, 2))), sep)
    return out


def test_rectangle_distances_and_extents_equal_the_array_forms() -> None:
    rng = np.random.default_rng(7)
    n = 4000
    # Random poses, and axis-aligned ones on a coarse lattice (exact touches, zero components).
    x: FloatArray = np.concatenate([rng.uniform(-1, 1, n), rng.integers(-3, 3, n) * 0.05])
    y: FloatArray = np.concatenate([rng.uniform(-1, 1, n), rng.integers(-3, 3, n) * 0.05])
    h = np.concatenate([rng.uniform(-400, 400, n), rng.choice([0.0, 90.0, 180.0, 270.0, -90.0], n)])
    x2: FloatArray = np.concatenate([x[:n] + rng.uniform(-0.5, 0.5, n), rng.integers(-3, 3, n) * 0.05])
    y2: FloatArray = np.concatenate([y[:n] + rng.uniform(-0.5, 0.5, n), rng.integers(-3, 3, n) * 0.05])
    h2 = np.concatenate([rng.uniform(-400, 400, n), rng.choice([0.0, 90.0, 180.0], n)])
    for rtype in (EV3, HUMAN):
        for clearance in (0.0, 0.05):
            ca = footprint_corners(rtype, x, y, h, clearance)
            cb = footprint_corners(rtype, x2, y2, h2, clearance)
            assert np.array_equal(_bits(rect_separation(ca, cb)), _bits(_array_separation(ca, cb)))
            assert np.array_equal(_bits(rect_signed_distance(ca, cb)), _bits(_array_distance(ca, cb)))
            ext = footprint_extent(rtype, x, y, h, clearance)
            want = np.stack([ca[:, :, 0].min(1), ca[:, :, 1].min(1), ca[:, :, 0].max(1), ca[:, :, 1].max(1)], 1)
            assert np.array_equal(_bits(ext), _bits(want))
    assert (_array_separation(ca, cb) > 0).any() and (_array_separation(ca, cb) <= 0).any()


profile_pieces = st.lists(
    st.tuples(
        st.one_of(st.just(0.0), st.floats(1e-6, 1.5)),
        st.one_of(st.just(0.0), st.floats(-2.0, 2.0)),
        st.one_of(st.just(0.0), st.just(-0.0), st.floats(-8.0, 8.0)),
    ),
    max_size=5,
)
profiles = st.builds(
    Profile,
    st.builds(tuple, profile_pieces),
    st.one_of(st.just(0.0), st.floats(0.0, 1.0)),
    st.floats(0.0, 3.0),
)


@settings(max_examples=60, deadline=None)
@given(st.lists(profiles, max_size=6))
def test_tabulating_many_profiles_at_once_equals_each_tabulation(profs: list[Profile]) -> None:
    # Random pieces make progress fall and rise again (the running maximum), stand still
    # (zero durations) or vanish (no pieces); every sample must be the tabulation's, bit for bit.
    t, s, count = tabulate_progress(profs)
    tables = [p.tabulation() for p in profs]
    assert count.tolist() == [tt.size for tt, *_ in tables]
    assert np.array_equal(_bits(t), _bits(np.concatenate([np.zeros(0)] + [tt for tt, *_ in tables])))
    assert np.array_equal(_bits(s), _bits(np.concatenate([np.zeros(0)] + [ss for _, ss, *_ in tables])))


# Jerk-limited profiles as the planner builds them (many pieces, jerks of both signs, pieces
# far shorter than the 5 ms step, stops and hand-overs), and pieces that leave the pieces'
# progress falling (the running maximum) or standing still.
shaped_profiles = st.builds(
    Profile.from_jerks,
    st.lists(
        st.tuples(st.one_of(st.just(0.0), st.floats(1e-7, 0.004), st.floats(0.004, 3.0)), st.floats(-3.0, 3.0)),
        max_size=12,
    ),
    st.one_of(st.just(0.0), st.floats(0.0, 1.0)),
    st.floats(0.0, 4.0),
)

# Pieces lasting whole 5 ms steps put knots exactly on grid times, where the sample belongs to
# the later piece (evaluated at u = 0; the earlier one at its end differs in the last bits).
on_grid_profiles = st.builds(
    Profile,
    st.builds(
        tuple,
        st.lists(
            st.tuples(st.integers(0, 80).map(lambda k: k * 0.005), st.floats(-1.0, 1.0), st.floats(-5.0, 5.0)),
            min_size=1,
            max_size=6,
        ),
    ),
    st.floats(0.0, 1.0),
    st.just(10.0),
)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(st.one_of(profiles, shaped_profiles, on_grid_profiles), min_size=1, max_size=8),
    st.sampled_from([3, 200, 1 << 17]),
)
def test_the_fast_tabulation_is_profile_tables_bit_for_bit(profs: list[Profile], chunk: int) -> None:
    # tabulate_progress finds each sample's piece from the knots' sample indices, chunk by chunk
    # (a chunk of 3 samples holds one profile, 200 cuts between profiles): every time and every
    # progress must be ProfileTables' (and so each Profile.tabulation's), written into ``out``.
    import ccr.verify.motion as motion_module
    from ccr.ir.motion import ProfileTables

    kept = motion_module._CHUNK
    motion_module._CHUNK = chunk
    try:
        tables = ProfileTables(profs, speeds=False)
        out = (np.full(tables.t.size, np.nan), np.full(tables.t.size, np.nan))
        t, s, count = tabulate_progress(profs, out)
    finally:
        motion_module._CHUNK = kept
    assert t is out[0] and s is out[1]
    assert count.tolist() == tables.size.tolist()
    assert np.array_equal(_bits(t), _bits(tables.t))
    assert np.array_equal(_bits(s), _bits(tables.s))
    for i, p in enumerate(profs[:3]):
        tt, ss, _, _ = p.tabulation()
        a = int(tables.first[i])
        assert np.array_equal(_bits(s[a : a + tt.size]), _bits(ss))


def test_knots_out_of_order_take_the_general_piece_search() -> None:
    # A negative piece duration (no plan has one) puts a knot before the previous: the fast
    # piece boundaries assume order, so such profiles must be tabulated as ProfileTables does.
    from ccr.ir.motion import ProfileTables

    odd = Profile(((0.5, 0.4, 0.0), (-0.2, 0.0, 1.0), (0.6, -0.3, 0.0)), 0.0, 0.3)
    profs = [Profile(((1.0, 0.2, 0.0),), 0.0, 0.1), odd]
    t, s, count = tabulate_progress(profs)
    tables = ProfileTables(profs, speeds=False)
    assert np.array_equal(_bits(t), _bits(tables.t))
    assert np.array_equal(_bits(s), _bits(tables.s))
    assert count.tolist() == tables.size.tolist()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(st.tuples(st.lists(moves, max_size=4), st.booleans()), min_size=1, max_size=4),
    st.sampled_from([0.0, 0.05]),
    st.data(),
)
def test_a_fleet_evaluates_every_robot_as_its_own_motion_does(robots_spec, clearance, data) -> None:  # type: ignore[no-untyped-def]
    # Robots of both footprint types, some without any instruction, through one shared path
    # table; the times include segment boundaries, instants just before them and outside the show.
    specs = [
        robot(f"R{i}", (0.5 + i, 1.0, 15.0 * i), mv, rtype=HUMAN if human else EV3)
        for i, (mv, human) in enumerate(robots_spec)
    ]
    plan = make_plan(specs, Scene(6.0, 4.0))
    grid = plan_grid(plan)
    fleet = MotionFleet.build(list(plan.robots), grid, clearance)
    alone = [RobotMotion(rp, grid, clearance) for rp in plan.robots]
    n = len(alone)
    edges = [t for rp in plan.robots for ps in rp.segments for t in (ps.t_start, np.nextafter(ps.t_start, -1.0))]
    pool = [*edges, -1.0, 0.0, plan.duration, plan.duration + 1.0]
    times = np.array(
        data.draw(st.lists(st.one_of(st.sampled_from(pool), st.floats(-1.0, plan.duration + 1.0)), max_size=30))
    )
    later = times + np.array(data.draw(st.lists(st.floats(0.0, 2.0), min_size=times.size, max_size=times.size)))
    who = np.array(data.draw(st.lists(st.integers(0, n - 1), min_size=times.size, max_size=times.size)), dtype=np.intp)
    samples = np.array(
        data.draw(st.lists(st.integers(0, grid.size - 1), min_size=times.size, max_size=times.size)), dtype=np.intp
    )
    got_c = fleet.corners_at(who, times, clearance)
    got_d = fleet.delta_between(who, times, later)
    got_g = fleet.corners_of(who, samples)
    # A fleet sent to a spawned worker evaluates the same.
    copy = pickle.loads(pickle.dumps(fleet))
    assert np.array_equal(_bits(copy.delta_between(who, times, later)), _bits(got_d))
    for i in range(times.size):
        m, t = alone[int(who[i])], times[i : i + 1]
        assert np.array_equal(_bits(got_c[i]), _bits(m.corners_at(t, clearance)[0]))
        assert _bits(got_d[i : i + 1])[0] == _bits(m.delta_between(t, later[i : i + 1]))[0]
        assert np.array_equal(_bits(got_g[i]), _bits(m.corners_of(samples[i : i + 1])[0]))
        # The bisecting segment look-up that diagnostics name the activity with.
        assert m.segment_at(float(times[i])) is m.plan.segment_at(float(times[i]))
