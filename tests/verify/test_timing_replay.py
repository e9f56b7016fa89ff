"""The timing analysis against brute force: replays of random plans under random admissible timings.

A plan of a few robots (straight moves, arcs and waits, joined by barriers over everyone or a
subset) is built directly (tests/verify/plan_builder.py).  A *replay* gives every move its own
duration in ``[d(1-e), d(1+e)]`` (a wait is timed by the robot's clock and keeps its duration, as
docs/verification.md says), recomputes every start time with each barrier released at the latest
of its arrivals, samples the show finely and checks the footprints, inflated by half the clearance
each, for overlap with this file's own separating-axis code.  Then:

- **soundness**: every collision a replay finds, between robots that keep apart in the nominal
  plan, lies inside (within one piece of the analysis' resolution) a reported ``drift-collision``
  of those two robots;
- **no false alarm**: every reported ``drift-collision`` is reproduced by some replay (robot-wide
  corners of the drift box, then random timings, a fixed budget): the two robots come within
  :data:`REPRODUCE_DISTANCE` of each other while both are inside the reported window.

The replay shares nothing with ``ccr.verify`` but the plan it reads (the exact state along each
path at a planned time); the default run is a few examples, ``-m slow`` runs many more.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from ccr.diagnostics import SrcLoc
from ccr.ir import Barrier
from ccr.schedule import Plan, PlannedBarrier, PlannedSegment
from ccr.verify.timing import CELL_TIME, PIECE_TIME, Conflict, analyze_timing
from tests.scripts_gen import examples
from tests.verify.plan_builder import Move, RobotSpec, make_plan, robot

FloatArray = npt.NDArray[np.float64]

#: Replay sample step (s): half the plan's, so a contact shorter than a plan step is still seen.
REPLAY_DT = 0.01
#: A replay contact counts when the inflated footprints overlap by at least this much (m): grazing
#: contacts at the resolution of floating point are not collisions anyone could see.
PENETRATION = 1e-3
#: Robots closer than this in the nominal plan touch there: ``collision`` is geometry's business,
#: and timing drops drift episodes around it.
NOMINAL_CONTACT = 5e-3
#: How close a replay must bring a reported pair: the analysis decides on boxes around the footprint
#: swept in one cell (<= CELL_TIME s of motion each), so the robots of a true report come within the
#: two cells' sweeps; at the speeds drawn here (<= 0.3 m/s, turns <= 60 deg/s) that is < 8 cm.
REPRODUCE_DISTANCE = 0.08
#: Planned-time slack when matching a replay contact to a report: the analysis keeps one witness
#: per pair of pieces (<= PIECE_TIME s of motion), plus one cell either side.
WINDOW_SLACK = PIECE_TIME + 2 * CELL_TIME
#: Random timings tried per reported conflict after the corners.
SEARCH_BUDGET = 24


# --- plans ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Layout:
    """A show as data: per robot a start pose; per phase each robot's moves and who synchronises."""

    starts: tuple[tuple[float, float, float], ...]
    phases: tuple[tuple[tuple[tuple[Move, ...], ...], tuple[int, ...]], ...]
    accel: float | None
    drift: float
    clearance: float


NAMES = ("A", "B", "C")
Barriers = tuple[tuple[tuple[str, ...], dict[str, int]], ...]  # (members, segments before each)


@dataclass(frozen=True)
class Show:
    """A layout built into a plan, with what a replay needs: chains and barriers by segment count."""

    plan: Plan
    nominal: dict[str, list[float]]  # planned duration of each segment
    waits: dict[str, list[bool]]
    barriers: Barriers


@dataclass(frozen=True)
class Times:
    """A schedule: segment starts per robot; per barrier its release and each member's arrival."""

    starts: dict[str, list[float]]
    releases: list[float]
    arrivals: list[tuple[tuple[str, float], ...]]


def schedule_times(durations: dict[str, list[float]], barriers: Barriers) -> Times:
    """Chains back to back; each barrier (in script order) released at its latest arrival."""
    clock = dict.fromkeys(durations, 0.0)
    done = dict.fromkeys(durations, 0)
    starts: dict[str, list[float]] = {r: [] for r in durations}

    def advance(r: str, upto: int) -> None:
        for k in range(done[r], upto):
            starts[r].append(clock[r])
            clock[r] += durations[r][k]
        done[r] = max(done[r], upto)

    releases, arrivals = [], []
    for members, before in barriers:
        for r in members:
            advance(r, before[r])
        arrivals.append(tuple((r, clock[r]) for r in members))
        release = max(clock[r] for r in members)
        releases.append(release)
        for r in members:
            clock[r] = release
    for r, ds in durations.items():
        advance(r, len(ds))
    return Times(starts, releases, arrivals)


def build(layout: Layout) -> Show:
    """The plan of ``layout`` with nominal times."""
    n = len(layout.starts)
    names = NAMES[:n]
    moves: dict[str, list[Move]] = {r: [] for r in names}
    barriers: list[tuple[tuple[str, ...], dict[str, int]]] = []
    for phase_moves, members in layout.phases:
        for r, mv in zip(names, phase_moves, strict=True):
            moves[r].extend(mv)
        if members:
            barriers.append((tuple(names[i] for i in members), {names[i]: len(moves[names[i]]) for i in members}))
    specs = [robot(r, layout.starts[i], moves[r], accel=layout.accel) for i, r in enumerate(names)]
    nominal = {decl.name: [ps.t_end - ps.t_start for ps in segs] for decl, segs in specs}
    waits = {decl.name: [ps.segment.is_wait for ps in segs] for decl, segs in specs}
    bars = tuple(barriers)
    times = schedule_times(nominal, bars)
    placed: list[RobotSpec] = []
    for decl, segs in specs:
        s0, ds = times.starts[decl.name], nominal[decl.name]
        placed.append((decl, tuple(PlannedSegment(ps.segment, ps.motion, t, t + d) for ps, t, d in zip(segs, s0, ds, strict=True))))
    planned = []
    for k, ((who, before), release, arrivals) in enumerate(zip(bars, times.releases, times.arrivals, strict=True)):
        b = Barrier(k, who, SrcLoc("show.py", 100 + k), tuple(before.items()))
        planned.append(PlannedBarrier(b, release, arrivals))
    ends = [segs[-1].t_end for _, segs in placed if segs]
    total = max([*ends, *times.releases, 0.0])
    plan = make_plan(placed, duration=total, barriers=planned)
    return Show(plan, nominal, waits, bars)


_speed = st.floats(0.1, 0.3)
_move = st.one_of(
    st.builds(lambda d, v: ("move", d, v), st.floats(0.3, 2.5), _speed),
    st.builds(lambda d, v: ("move", -d, v), st.floats(0.3, 1.0), _speed),
    st.builds(
        lambda side, r, a, v: (side, r, a, min(v, math.radians(60.0) * r)),
        st.sampled_from(["circleLeft", "circleRight"]),
        st.floats(0.3, 1.5),
        st.floats(15.0, 120.0),
        _speed,
    ),
    st.builds(lambda t: ("wait", t), st.floats(0.2, 3.0)),
)


@st.composite
def layouts(draw: st.DrawFn, max_robots: int = 3, max_phases: int = 3) -> Layout:
    """Robots on a ring, each first driving through its centre after a wait of its own (so that
    they cross the middle at nearby times), then a few phases of random moves and barriers."""
    n = draw(st.integers(2, max_robots))
    # Robot i sets off i * stagger s late at about the same speed: with a footprint of ~0.5 m
    # crossing at ~0.2 m/s, staggers of 2-5 s are near misses that 5-10 % drift can close.
    stagger = draw(st.floats(1.5, 5.0))
    speed = draw(_speed)
    starts = []
    first: list[tuple[Move, ...]] = []
    for i in range(n):
        angle = 2 * math.pi * i / n + draw(st.floats(-0.4, 0.4))
        radius = draw(st.floats(1.5, 2.0))
        x, y = 3.0 + radius * math.sin(angle), 2.0 + radius * math.cos(angle)
        towards = (math.degrees(angle) + 180.0 + draw(st.floats(-10.0, 10.0))) % 360.0
        starts.append((round(x, 3), round(y, 3), round(towards, 1)))
        wait: tuple[Move, ...] = (("wait", i * stagger + draw(st.floats(0.0, 0.5))),) if i else ()
        through: Move = ("move", radius + draw(st.floats(0.3, 1.5)), speed * draw(st.floats(0.9, 1.1)))
        first.append((*wait, through, *draw(st.lists(_move, max_size=1))))
    phases = []
    for k in range(draw(st.integers(1, max_phases))):
        per_robot = tuple(first) if k == 0 else tuple(tuple(draw(st.lists(_move, max_size=3))) for _ in range(n))
        members = tuple(sorted(draw(st.sets(st.integers(0, n - 1), max_size=n))))
        phases.append((per_robot, members if len(members) >= 2 else ()))
    return Layout(
        tuple(starts),
        tuple(phases),
        draw(st.sampled_from([None, 0.5])),
        draw(st.sampled_from([0.05, 0.1])),
        draw(st.sampled_from([0.0, 0.05])),
    )


# --- replay ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Replay:
    """Where every robot is at each replay time, and which planned times that pose stands for."""

    t: FloatArray
    corners: dict[str, FloatArray]  # (n, 4, 2), inflated by half the clearance
    planned_lo: dict[str, FloatArray]  # planned-time interval of the pose (a stand covers a span)
    planned_hi: dict[str, FloatArray]


def replay(show: Show, factors: dict[str, list[float]], clearance: float, robots: tuple[str, ...]) -> Replay:
    """The show with move ``k`` of robot ``r`` taking ``factors[r][k]`` times its planned duration."""
    durations = {
        r: [d if show.waits[r][k] else d * factors[r][k] for k, d in enumerate(ds)] for r, ds in show.nominal.items()
    }
    times = schedule_times(durations, show.barriers)
    starts = times.starts
    ends = [s + d for r, ss in starts.items() for s, d in zip(ss, durations[r], strict=True)]
    end = max([*ends, *times.releases, 0.0])
    t = np.arange(0.0, end + REPLAY_DT, REPLAY_DT)
    corners, lo_all, hi_all = {}, {}, {}
    for r in robots:
        rp = show.plan.robot(r)
        if not rp.segments:  # it stands where it starts, for the whole show
            lo, hi = np.zeros_like(t), np.full_like(t, np.inf)
            state = rp.state_at(lo)
            corners[r] = rectangles(show.plan, r, state.x, state.y, state.heading, clearance / 2.0)
            lo_all[r], hi_all[r] = lo, hi
            continue
        s_rep = np.array(starts[r])
        d_rep = np.array(durations[r])
        s_nom = np.array([ps.t_start for ps in rp.segments])
        d_nom = np.array(show.nominal[r])
        k = np.searchsorted(s_rep, t, side="right") - 1
        kk = np.clip(k, 0, len(s_rep) - 1)
        local = t - s_rep[kk]
        inside = (k >= 0) & (local < d_rep[kk])
        ratio = np.divide(d_nom[kk], d_rep[kk], out=np.ones_like(local), where=d_rep[kk] > 0)
        moving_at = s_nom[kk] + local * ratio
        stand_lo = np.where(k >= 0, s_nom[kk] + d_nom[kk], 0.0)
        next_start = np.append(s_nom[1:], np.inf)
        stand_hi = np.where(k >= 0, next_start[kk], s_nom[0] if len(s_nom) else np.inf)
        lo = np.where(inside, moving_at, stand_lo)
        hi = np.where(inside, moving_at, stand_hi)
        state = rp.state_at(lo)
        corners[r] = rectangles(show.plan, r, state.x, state.y, state.heading, clearance / 2.0)
        lo_all[r], hi_all[r] = lo, hi
    return Replay(t, corners, lo_all, hi_all)


def rectangles(plan: Plan, r: str, x: FloatArray, y: FloatArray, heading: FloatArray, grow: float) -> FloatArray:
    """Footprint corners (n, 4, 2): compass heading (north +y, clockwise), centre ``offset`` ahead."""
    fp = plan.robot(r).decl.type.footprint
    h = np.radians(heading)
    ahead = np.stack([np.sin(h), np.cos(h)], -1)
    right = np.stack([np.cos(h), -np.sin(h)], -1)
    centre = np.stack([x, y], -1) + fp.offset * ahead
    hl, hw = fp.length / 2 + grow, fp.width / 2 + grow
    signs = ((1, -1), (-1, -1), (-1, 1), (1, 1))
    return np.stack([centre + a * hl * ahead + b * hw * right for a, b in signs], 1)


def separation(p: FloatArray, q: FloatArray) -> FloatArray:
    """Per row: the largest gap along the four edge normals (negative: the overlap depth)."""
    best = np.full(p.shape[0], -np.inf)
    for poly in (p, q):
        for i in range(2):  # a rectangle has two edge directions
            edge = poly[:, i + 1] - poly[:, i]
            normal = np.stack([-edge[:, 1], edge[:, 0]], -1)
            normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
            pp = np.einsum("nkd,nd->nk", p, normal)
            qq = np.einsum("nkd,nd->nk", q, normal)
            gap = np.maximum(qq.min(1) - pp.max(1), pp.min(1) - qq.max(1))
            best = np.maximum(best, gap)
    return best


def distance(p: FloatArray, q: FloatArray) -> FloatArray:
    """Per row: the Euclidean distance of two convex quadrilaterals (0 when they overlap)."""
    def point_to_edges(pts: FloatArray, poly: FloatArray) -> FloatArray:
        a = poly
        b = np.roll(poly, -1, axis=1)
        ab = b - a  # (n, 4, 2)
        ap = pts[:, :, None, :] - a[:, None, :, :]  # (n, 4 pts, 4 edges, 2)
        u = np.clip(np.einsum("nped,ned->npe", ap, ab) / np.einsum("ned,ned->ne", ab, ab)[:, None, :], 0.0, 1.0)
        closest = a[:, None, :, :] + u[..., None] * ab[:, None, :, :]
        gaps: FloatArray = np.linalg.norm(pts[:, :, None, :] - closest, axis=-1).min(axis=(1, 2))
        return gaps

    d = np.minimum(point_to_edges(p, q), point_to_edges(q, p))
    return np.where(separation(p, q) < 0.0, 0.0, d)


# --- the properties -----------------------------------------------------------------------------


def _pairs(show: Show) -> list[tuple[str, str]]:
    names = [rp.name for rp in show.plan.robots]
    return [(a, b) for i, a in enumerate(names) for b in names[i + 1 :]]


def _in_window(rep: Replay, r: str, c: Conflict) -> npt.NDArray[np.bool_]:
    """Where robot ``r``'s pose stands for a planned time inside the conflict's window.

    A conflict with a robot at rest after its last move lasts until the show's latest end, which
    the analysis reports as ``t_end``; a window that still collapsed would be a regression.
    """
    end = c.t_end
    return (rep.planned_hi[r] >= c.t_start - WINDOW_SLACK) & (rep.planned_lo[r] <= end + WINDOW_SLACK)


def _timings(show: Show, drift: float, rng: random.Random, corners: bool) -> list[dict[str, list[float]]]:
    """Robot-wide corners of the drift box (every move of a robot at 1-e, 1 or 1+e), then random ones."""
    names = list(show.nominal)
    out: list[dict[str, list[float]]] = []
    if corners:
        for code in range(3 ** len(names)):
            pick = [(code // 3**i) % 3 - 1 for i in range(len(names))]
            out.append({r: [1.0 + p * drift] * len(show.nominal[r]) for r, p in zip(names, pick, strict=True)})
    for _ in range(SEARCH_BUDGET):
        out.append(
            {
                r: [rng.choice([1.0 - drift, 1.0 + drift, rng.uniform(1.0 - drift, 1.0 + drift)]) for _ in ds]
                for r, ds in show.nominal.items()
            }
        )
    return out


def check_against_replays(layout: Layout, seed: int) -> dict[str, float]:
    """Both directions of the differential property for one layout; returns figures for the report."""
    show = build(layout)
    rep = analyze_timing(show.plan, drift=layout.drift, clearance=layout.clearance)
    names = tuple(show.nominal)
    nominal = replay(show, {r: [1.0] * len(ds) for r, ds in show.nominal.items()}, layout.clearance, names)
    touching = {
        (a, b) for a, b in _pairs(show) if float(distance(nominal.corners[a], nominal.corners[b]).min()) < NOMINAL_CONTACT
    }
    rng = random.Random(seed)
    found = 0
    worst = 0.0
    for factors in _timings(show, layout.drift, rng, corners=True):
        run = replay(show, factors, layout.clearance, names)
        for a, b in _pairs(show):
            if (a, b) in touching:
                continue
            hit = separation(run.corners[a], run.corners[b]) < -PENETRATION
            if not hit.any():
                continue
            found += 1
            mine = [c for c in rep.conflicts if {c.first, c.second} == {a, b}]
            covered = np.zeros_like(hit)
            for c in mine:
                covered |= _in_window(run, a, c) & _in_window(run, b, c)
            missed = hit & ~covered
            assert not missed.any(), (
                f"replay collision of {a} and {b} at t={run.t[missed][0]:.2f} s (planned "
                f"{run.planned_lo[a][missed][0]:.2f} / {run.planned_lo[b][missed][0]:.2f} s) not reported; "
                f"reports: {[(c.first, c.second, round(c.t_start, 2), round(c.t_end, 2)) for c in mine]}; "
                f"factors {factors}; layout {layout}"
            )
    for c in rep.conflicts:
        best = math.inf
        for factors in _timings(show, layout.drift, rng, corners=True):
            run = replay(show, factors, layout.clearance, (c.first, c.second))
            window = _in_window(run, c.first, c) & _in_window(run, c.second, c)
            if window.any():
                d = distance(run.corners[c.first][window], run.corners[c.second][window])
                best = min(best, float(d.min()))
            if best <= 0.0:
                break
        assert best <= REPRODUCE_DISTANCE, (
            f"reported drift collision {c.first}/{c.second} in [{c.t_start:.2f}, {c.t_end:.2f}] s "
            f"not reproduced: closest replay {best:.3f} m; layout {layout}"
        )
        worst = max(worst, best)
    return {"conflicts": float(len(rep.conflicts)), "replay_collisions": float(found), "worst_distance": worst}


def replaying(n: int) -> settings:
    """Settings of a replay property: ``n`` examples at the default profile, no deadline."""
    return settings(
        max_examples=examples(n),
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )


#: Found by this property: pieces whose boxes meet while none of their cells' boxes do crashed the
#: analysis (IndexError in ``pair_hits``, an internal error of ``ccr compile --verify``).
BOXES_MEET_CELLS_DO_NOT = Layout(
    starts=((2.402, 3.726, 168.7), (4.626, 1.362, 281.4), (1.12, 1.726, 90.9)),
    phases=(
        (
            (
                (("move", 2.331019570241118, 0.24826228919458862), ("circleRight", 0.5433978879216999, 64.14901044624241, 0.16500856488280158)),
                (("wait", 4.319773527337562), ("move", 3.098227849100738, 0.24541437403404212)),
                (("wait", 8.889547054675123), ("move", 3.3699970014065004, 0.24341639570308926)),
            ),
            (),
        ),
        (
            (
                (("wait", 1.820901806663525), ("move", -0.9362817897440139, 0.13448827921612103)),
                (("wait", 0.8573769885905143), ("move", 1.1, 0.2083460847955962)),
                (("wait", 0.5533841749206552), ("circleRight", 0.3294475435580206, 67.5, 0.15082996472107835), ("wait", 2.33825706510823)),
            ),
            (),
        ),
        (((("circleLeft", 0.3029227791859093, 92.462909803239, 0.29094722019588537), ("wait", 1.1), ("move", -0.47442917543775165, 0.22398536457111307)), (), ()), ()),
        (((), (), (("wait", 2.9208061612362037), ("circleRight", 0.5433978879216999, 64.14901044624241, 0.16500856488280158), ("move", 1.1, 0.2083460847955962))), ()),
    ),
    accel=None,
    drift=0.05,
    clearance=0.0,
)

#: Found by this property: C ends at rest where B passes late; the report's window is then
#: ``t_end == t_start`` (26.69 s) though the contact is around 28.5 s (see :func:`_in_window`).
OPEN_ENDED_WINDOW = Layout(
    starts=((3.225, 3.987, 186.5), (4.645, 1.05, 290.4), (1.701, 1.25, 60.0)),
    phases=(
        (
            (
                (("move", 3.1119801163412486, 0.10788884098641063),),
                (("wait", 3.543367953434338), ("move", 2.9, 0.1016108202036099), ("move", -0.7735047195555037, 0.24368335719613923)),
                (("wait", 6.6140308643399), ("move", 1.8, 0.09), ("move", -0.7735047195555037, 0.24368335719613923)),
            ),
            (),
        ),
    ),
    accel=None,
    drift=0.05,
    clearance=0.0,
)


@replaying(15)
@example(layout=BOXES_MEET_CELLS_DO_NOT, seed=0)
@example(layout=OPEN_ENDED_WINDOW, seed=0)
@given(layout=layouts(), seed=st.integers(0, 2**16))
def test_timing_analysis_agrees_with_replays(layout: Layout, seed: int) -> None:
    check_against_replays(layout, seed)


@pytest.mark.slow
@replaying(200)
@given(layout=layouts(max_robots=3, max_phases=4), seed=st.integers(0, 2**16))
def test_timing_analysis_agrees_with_replays_many(layout: Layout, seed: int) -> None:
    check_against_replays(layout, seed)


def test_a_planted_crossing_is_found_by_both() -> None:
    """Two robots through one crossing 1 s apart: 6.4 % drift closes it, 10 % is allowed, the replay sees it too."""
    a_moves: tuple[Move, ...] = (("move", 4.0, 0.25),)
    b_moves: tuple[Move, ...] = (("wait", 3.1), ("move", 4.0, 0.25))
    layout = Layout(
        starts=((1.0, 2.0, 90.0), (3.0, 0.0, 0.0)),
        phases=(((a_moves, b_moves), ()),),
        accel=None,
        drift=0.1,
        clearance=0.0,
    )
    figures = check_against_replays(layout, seed=1)
    assert figures["conflicts"] == 1 and figures["replay_collisions"] >= 1, figures
