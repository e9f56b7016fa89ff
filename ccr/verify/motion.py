"""One robot's planned motion as verification sees it: exact footprints and a motion bound.

Between two show times ``ta < tb`` no point of a robot's footprint moves further than
``delta(ta, tb) = (S(tb) - S(ta)) * (1 + R * K)``, where ``S`` is the distance travelled along
the robot's planned paths (the exact profile that ``RobotPlan.state_at`` evaluates), ``R`` the
footprint radius about the tracked point and ``K`` the largest path curvature in force: the
tracked point moves at most the arc length and the heading turns at most ``K`` radians per
metre.  Any jump between consecutive segments' poses is added to ``S``
(``docs/verification.md``, "Geometry").  Geometry and timing verification both use it.
"""

from __future__ import annotations

import bisect
import functools
import math
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from ccr.defaults import PROFILE_STEP
from ccr.ir import PathTable, Pose, Profile, heading_difference
from ccr.ir.motion import ProfileTables
from ccr.schedule import Plan, PlannedSegment, RobotPlan, sample_times
from ccr.verify.footprint import FloatArray, footprint_corners, footprint_extent, footprint_radius

__all__ = ["MotionFleet", "RobotMotion", "SharedTables", "plan_grid"]


class SharedTables(NamedTuple):
    """Where a robot's motion lives among a fleet's (:meth:`MotionFleet.build`): the common path
    table and the row of its first moving segment's path, and the slices of the common profile
    tabulation (times, progress) that its segments' tabulations fill."""

    paths: PathTable
    path_offset: int
    tab_t: FloatArray
    tab_s: FloatArray


def plan_grid(plan: Plan) -> FloatArray:
    """The sample times verification evaluates at: the plan's own grid when every robot shares it."""
    if plan.robots:
        t = plan.robots[0].samples.t
        if all(rp.samples.t.shape == t.shape for rp in plan.robots) and t.size:
            return np.asarray(t, dtype=np.float64)
    return sample_times(plan.duration, plan.dt)


class RobotMotion:
    """One robot's trajectory prepared for verification: states, footprints and motion bounds.

    ``delta_between(ta, tb)`` bounds how far any point of the footprint (inflated by
    ``clearance``) moves between show times ``ta <= tb``; ``corners_at(times)`` gives the exact
    footprint corners (n, 4, 2) at arbitrary times.  Shared with timing verification.
    """

    def __init__(
        self, rp: RobotPlan, grid: FloatArray, clearance: float = 0.0, shared: SharedTables | None = None
    ) -> None:
        """``shared``: tables this robot's motion lives in with others' (:class:`MotionFleet`)."""
        self.plan = rp
        self.name = rp.name
        self.rtype = rp.decl.type
        self.grid = grid
        self.radius = footprint_radius(self.rtype, clearance)
        segs = rp.segments
        self.t_starts = np.array([ps.t_start for ps in segs], dtype=np.float64)
        self._seg_k = np.zeros(len(segs))
        self._s_start = np.zeros(len(segs))
        self._profiles = _ProfileTable(
            [ps.motion.profile for ps in segs], None if shared is None else (shared.tab_t, shared.tab_s)
        )
        moving = [j for j, ps in enumerate(segs) if ps.motion.path is not None]
        self._has_path = np.zeros(len(segs), dtype=bool)
        self._has_path[moving] = True
        # Segment -> its row in the path table (waits have none).
        self._path_row = np.full(len(segs), -1, dtype=np.intp)
        end_x, end_y, end_h = self._set_paths(rp, moving, shared)
        ends = iter(zip(end_x.tolist(), end_y.tolist(), end_h.tolist(), strict=True))
        # Where a wait holds the robot: its segment's end pose.
        self._hold = np.array(
            [[ps.segment.end_pose.x, ps.segment.end_pose.y, ps.segment.end_pose.heading] for ps in segs],
            dtype=np.float64,
        ).reshape(-1, 3)
        prev = rp.decl.initial_pose
        travelled = 0.0
        for j, ps in enumerate(segs):
            path = ps.motion.path
            if path is None:
                start = end = ps.segment.end_pose
                length = 0.0
            else:
                start = path.start
                end = Pose(*next(ends))  # path.end_pose(), evaluated for every path at once
                length = ps.motion.profile.length  # where its tabulation ends, exactly
                self._seg_k[j] = max((max(abs(p.k_start), abs(p.k_end)) for p in path.pieces), default=0.0)
            # A pose jump between segments (never expected) still counts as motion, so the
            # bound stays sound whatever lowering produced.
            jump = math.hypot(start.x - prev.x, start.y - prev.y)
            jump += self.radius * math.radians(abs(heading_difference(prev.heading, start.heading)))
            travelled += jump / (1.0 + self.radius * max(self._seg_k[j], 0.0))
            self._s_start[j] = travelled
            travelled += length
            prev = end
        self.k_max = float(self._seg_k.max()) if len(segs) else 0.0
        smp = rp.samples
        if smp.t.shape == grid.shape and np.allclose(smp.t, grid, atol=1e-12):
            x, y, h = smp.x, smp.y, smp.heading
        else:
            st = rp.state_at(grid)
            x, y, h = st.x, st.y, st.heading
        self.x, self.y, self.heading = x, y, h
        # The footprint's bounding box at every sample (what the broad phase and the stage edges
        # need); the corners themselves only where asked (:meth:`corners_of`).
        self.extent = footprint_extent(self.rtype, x, y, h)
        # The bound between consecutive samples, from one evaluation of the distance travelled.
        arc = self.arc_at(grid)
        self.delta = self._bound(grid[:-1], grid[1:], arc[:-1], arc[1:])

    def _set_paths(
        self, rp: RobotPlan, moving: list[int], shared: SharedTables | None
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The path table (own or shared) and each moving segment's row; every path's end pose."""
        if shared is None:
            self._paths = PathTable([rp.segments[j].motion.path for j in moving])  # type: ignore[misc]
            offset = 0
        else:
            self._paths, offset = shared.paths, shared.path_offset
        rows = np.arange(offset, offset + len(moving), dtype=np.intp)
        self._path_row[moving] = rows
        # Path.end_pose of every path (elementwise, so the same from a shared table).
        return self._paths.pose(rows, self._paths.length[rows].copy())

    @functools.cached_property
    def _reach(self) -> tuple[FloatArray, FloatArray, bool]:
        """Segment end times, their running maximum, and whether the start times are sorted."""
        ends = np.array([ps.t_end for ps in self.plan.segments], dtype=np.float64)
        reach = np.maximum.accumulate(ends) if ends.size else ends
        return ends, reach, bool(np.all(np.diff(self.t_starts) >= 0.0))

    def segment_at(self, t: float) -> PlannedSegment | None:
        """``RobotPlan.segment_at(t)`` (the last segment with ``t_start <= t <= t_end`` before the
        first starting after ``t``), found by bisection instead of a scan from the first."""
        ends, reach, ordered = self._reach
        if not ordered:
            return self.plan.segment_at(t)
        i = bisect.bisect_right(self._starts, t) - 1
        # Walking back from the last segment started by t, while some earlier one may still
        # run until t (the running maximum of the end times says when none can).
        while i >= 0 and reach[i] >= t:
            if t <= ends[i]:
                return self.plan.segments[i]
            i -= 1
        return None

    @functools.cached_property
    def _starts(self) -> list[float]:
        return [float(v) for v in self.t_starts]

    @functools.cached_property
    def corners(self) -> FloatArray:
        """Footprint corners (samples, 4, 2) at every sample of the grid."""
        return footprint_corners(self.rtype, self.x, self.y, self.heading)

    def corners_of(self, samples: npt.NDArray[np.intp]) -> FloatArray:
        """``corners[samples]``, computed for those samples only (elementwise, so equal)."""
        return footprint_corners(self.rtype, self.x[samples], self.y[samples], self.heading[samples])

    def state(self, times: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Exact (x, y, heading) at ``times``: ``state_at``, bit for bit, in one numpy pass over
        every segment the times fall in."""
        times = np.asarray(times, dtype=np.float64)
        p = self.plan.decl.initial_pose
        n = times.shape[0]
        x, y, h = np.full(n, p.x), np.full(n, p.y), np.full(n, p.heading)
        if n == 0 or self.t_starts.size == 0:
            return x, y, h
        owner = np.searchsorted(self.t_starts, times, side="right") - 1
        placed = np.flatnonzero(owner >= 0)
        seg = owner[placed]
        moves = self._has_path[seg]
        hold, held = placed[~moves], seg[~moves]
        x[hold], y[hold], h[hold] = self._hold[held, 0], self._hold[held, 1], self._hold[held, 2]
        go, seg = placed[moves], seg[moves]
        s = self._profiles.progress(seg, times[go] - self.t_starts[seg])
        x[go], y[go], h[go] = self._paths.pose(self._path_row[seg], s)
        return x, y, h

    def corners_at(self, times: FloatArray, clearance: float = 0.0) -> FloatArray:
        """Footprint corners (n, 4, 2) at arbitrary show times."""
        x, y, h = self.state(times)
        return footprint_corners(self.rtype, x, y, h, clearance)

    def arc_at(self, times: FloatArray) -> FloatArray:
        """Distance travelled since the show began (m, non-decreasing) at ``times``."""
        times = np.asarray(times, dtype=np.float64)
        out = np.zeros(times.shape)
        if times.size == 0 or self.t_starts.size == 0:
            return out
        j = np.searchsorted(self.t_starts, times, side="right") - 1
        placed = np.flatnonzero(j >= 0)
        seg = j[placed]
        s_local = self._profiles.progress(seg, times[placed] - self.t_starts[seg])
        out[placed] = self._s_start[seg] + np.where(self._has_path[seg], s_local, 0.0)
        return out

    def delta_between(self, ta: FloatArray, tb: FloatArray) -> FloatArray:
        """Bound (m) on how far any footprint point moves between ``ta`` and ``tb`` (elementwise)."""
        ta = np.asarray(ta, dtype=np.float64)
        tb = np.asarray(tb, dtype=np.float64)
        return self._bound(ta, tb, self.arc_at(ta), self.arc_at(tb))

    def _bound(self, ta: FloatArray, tb: FloatArray, arc_a: FloatArray, arc_b: FloatArray) -> FloatArray:
        """:meth:`delta_between` from the distances travelled at both ends."""
        ds = arc_b - arc_a
        ja = np.searchsorted(self.t_starts, ta, side="right") - 1
        jb = np.searchsorted(self.t_starts, tb, side="right") - 1
        k = np.where(ja == jb, self._seg_k[np.clip(jb, 0, None)] if len(self._seg_k) else 0.0, self.k_max)
        out: FloatArray = np.abs(ds) * (1.0 + self.radius * k)
        return out


class MotionFleet:
    """Many robots' motions evaluated together: the state, footprint corners, distance travelled
    and motion bound of robot ``robot[i]`` at time ``times[i]``, for every ``i`` in one numpy
    pass, each equal bit for bit to that robot's :class:`RobotMotion` (every step is elementwise).

    Geometry verification answers a round of its searches for all robots with one call each
    instead of one per robot, which at hundreds of robots cost more in Python than in arithmetic.
    The robots must share one path table (``RobotMotion(..., shared=...)``).
    """

    def __init__(self, motions: list[RobotMotion], store: tuple[FloatArray, FloatArray] | None = None) -> None:
        """``store``: the motions' profile tabulations laid out one after another (as ``build``
        has them), else they are moved into one."""
        self.motions = motions
        n_seg = np.array([m.t_starts.size for m in motions], dtype=np.intp)
        self._seg_off = (np.cumsum(n_seg) - n_seg).astype(np.intp)
        self._n_seg = n_seg
        self._seg_robot = np.repeat(np.arange(len(motions)), n_seg)
        self.t_starts = np.concatenate([np.zeros(0)] + [m.t_starts for m in motions])
        # (robot, start time) as one lexicographically ordered key (numpy orders complex numbers
        # by real, then imaginary part): one searchsorted finds every robot's segment.
        self._key = _lexicographic(self._seg_robot, self.t_starts)
        self._profiles = _ProfileTable.merged([m._profiles for m in motions], store)
        self._has_path = np.concatenate([np.zeros(0, dtype=bool)] + [m._has_path for m in motions])
        self._path_row = np.concatenate([np.zeros(0, dtype=np.intp)] + [m._path_row for m in motions])
        self._hold = np.concatenate([np.zeros((0, 3))] + [m._hold for m in motions])
        self._seg_k = np.concatenate([np.zeros(0)] + [m._seg_k for m in motions])
        self._s_start = np.concatenate([np.zeros(0)] + [m._s_start for m in motions])
        self._k_max = np.array([m.k_max for m in motions], dtype=np.float64)
        self._radius = np.array([m.radius for m in motions], dtype=np.float64)
        init = [m.plan.decl.initial_pose for m in motions]
        self._init = np.array([[p.x, p.y, p.heading] for p in init], dtype=np.float64).reshape(-1, 3)
        tables = {id(m._paths) for m in motions}
        assert len(tables) <= 1, "a fleet's robots share one path table"
        self._paths = motions[0]._paths if motions else None
        # Robots grouped by footprint type (footprint_corners takes one type per call).
        groups: dict[int, list[int]] = {}
        for r, m in enumerate(motions):
            groups.setdefault(id(m.rtype), []).append(r)
        self._type_of = np.zeros(len(motions), dtype=np.intp)
        self._types = []
        for g, members in enumerate(groups.values()):
            self._type_of[members] = g
            self._types.append(motions[members[0]].rtype)

    def __reduce__(self) -> tuple[type[MotionFleet], tuple[list[RobotMotion]]]:
        # Pickled (for spawned workers) as its motions: their tabulations are views of the
        # fleet's, which pickle would write twice; unpickling moves them into one again.
        return MotionFleet, (self.motions,)

    @staticmethod
    def build(robots: list[RobotPlan], grid: FloatArray, clearance: float = 0.0) -> MotionFleet:
        """The motions of ``robots`` on ``grid``, sharing one path table, as a fleet."""
        moving = [[ps.motion.path for ps in rp.segments if ps.motion.path is not None] for rp in robots]
        table = PathTable([p for paths in moving for p in paths])
        offsets = np.cumsum([0] + [len(paths) for paths in moving]).tolist()
        # The tabulations are written where the fleet keeps them, robot after robot.
        sizes = [int(_counts([ps.motion.profile for ps in rp.segments])[1].sum()) for rp in robots]
        tab_t, tab_s = np.empty(sum(sizes)), np.empty(sum(sizes))
        ends = np.cumsum([0, *sizes]).tolist()
        motions = [
            RobotMotion(rp, grid, clearance, SharedTables(table, k, tab_t[a:b], tab_s[a:b]))
            for rp, k, a, b in zip(robots, offsets, ends[:-1], ends[1:], strict=False)
        ]
        return MotionFleet(motions, (tab_t, tab_s))

    def _segment(self, robot: npt.NDArray[np.intp], times: FloatArray) -> npt.NDArray[np.intp]:
        """The global index of the segment each time falls in, -1 before the robot's first."""
        g = np.searchsorted(self._key, _lexicographic(robot, times), side="right") - 1
        mine = g >= 0
        mine[mine] = self._seg_robot[g[mine]] == robot[mine]
        out: npt.NDArray[np.intp] = np.where(mine, g, -1)
        return out

    def state(self, robot: npt.NDArray[np.intp], times: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """:meth:`RobotMotion.state` of robot ``robot[i]`` at ``times[i]``."""
        times = np.asarray(times, dtype=np.float64)
        init = self._init[robot]
        x, y, h = init[:, 0].copy(), init[:, 1].copy(), init[:, 2].copy()
        owner = self._segment(robot, times)
        placed = np.flatnonzero(owner >= 0)
        seg = owner[placed]
        moves = self._has_path[seg]
        hold, held = placed[~moves], seg[~moves]
        x[hold], y[hold], h[hold] = self._hold[held, 0], self._hold[held, 1], self._hold[held, 2]
        go, seg = placed[moves], seg[moves]
        if go.size:
            assert self._paths is not None
            s = self._profiles.progress(seg, times[go] - self.t_starts[seg])
            x[go], y[go], h[go] = self._paths.pose(self._path_row[seg], s)
        return x, y, h

    def footprints(
        self, robot: npt.NDArray[np.intp], x: FloatArray, y: FloatArray, h: FloatArray, clearance: float = 0.0
    ) -> FloatArray:
        """``footprint_corners`` of robot ``robot[i]``'s type at pose ``i``, shape (n, 4, 2)."""
        if len(self._types) == 1:
            return footprint_corners(self._types[0], x, y, h, clearance)
        out: FloatArray = np.empty((robot.shape[0], 4, 2))
        kind = self._type_of[robot]
        for g, rtype in enumerate(self._types):
            sel = np.flatnonzero(kind == g)
            if sel.size:
                out[sel] = footprint_corners(rtype, x[sel], y[sel], h[sel], clearance)
        return out

    def corners_at(self, robot: npt.NDArray[np.intp], times: FloatArray, clearance: float = 0.0) -> FloatArray:
        """:meth:`RobotMotion.corners_at` of robot ``robot[i]`` at ``times[i]``."""
        x, y, h = self.state(robot, times)
        return self.footprints(robot, x, y, h, clearance)

    def corners_of(self, robot: npt.NDArray[np.intp], samples: npt.NDArray[np.intp]) -> FloatArray:
        """:meth:`RobotMotion.corners_of` of robot ``robot[i]`` at grid sample ``samples[i]``."""
        x, y, h = np.empty(robot.shape), np.empty(robot.shape), np.empty(robot.shape)
        order = np.argsort(robot, kind="stable")
        ranked = robot[order]
        cuts = np.flatnonzero(ranked[1:] != ranked[:-1]) + 1
        for part in np.split(order, cuts) if order.size else []:
            m = self.motions[int(robot[part[0]])]
            at = samples[part]
            x[part], y[part], h[part] = m.x[at], m.y[at], m.heading[at]
        return self.footprints(robot, x, y, h)

    def _arc(self, owner: npt.NDArray[np.intp], times: FloatArray) -> FloatArray:
        out = np.zeros(times.shape)
        placed = np.flatnonzero(owner >= 0)
        seg = owner[placed]
        s_local = self._profiles.progress(seg, times[placed] - self.t_starts[seg])
        out[placed] = self._s_start[seg] + np.where(self._has_path[seg], s_local, 0.0)
        return out

    def delta_between(self, robot: npt.NDArray[np.intp], ta: FloatArray, tb: FloatArray) -> FloatArray:
        """:meth:`RobotMotion.delta_between` of robot ``robot[i]`` over ``[ta[i], tb[i]]``."""
        ta = np.asarray(ta, dtype=np.float64)
        tb = np.asarray(tb, dtype=np.float64)
        ga, gb = self._segment(robot, ta), self._segment(robot, tb)
        ds = self._arc(gb, tb) - self._arc(ga, ta)
        # RobotMotion._bound: the segment's curvature when both ends are in the same one (before
        # the first segment counts as the first), else the largest; 0 for a robot without any.
        off = self._seg_off[robot]
        same = np.where(ga >= 0, ga - off, -1) == np.where(gb >= 0, gb - off, -1)
        has = self._n_seg[robot] > 0
        seg_k = np.zeros(robot.shape)
        seg_k[has] = self._seg_k[np.maximum(gb[has], off[has])]
        k = np.where(same, seg_k, self._k_max[robot])
        out: FloatArray = np.abs(ds) * (1.0 + self._radius[robot] * k)
        return out


def _lexicographic(robot: npt.NDArray[np.intp], times: FloatArray) -> npt.NDArray[np.complex128]:
    """(robot, time) pairs as complex numbers, which numpy sorts and searches lexicographically
    (written part by part: ``robot + 1j * times`` would compute the parts, not copy them)."""
    out = np.empty(robot.shape, dtype=np.complex128)
    out.real = robot
    out.imag = times
    return out


class _ProfileTable:
    """Many segments' speed profiles flattened: progress ``s`` of segment ``seg[i]`` at local
    time ``t[i]`` for every ``i`` in one numpy pass, equal bit for bit to ``Profile.at`` (which
    clips to the profile's duration and calls ``np.interp`` on its tabulation).

    ``np.interp`` finds the ``j`` with ``t[j] <= x < t[j + 1]`` and returns ``s[j]`` at a knot
    or at the last one, else ``slope * (x - t[j]) + s[j]`` with ``slope = (s[j+1] - s[j]) /
    (t[j+1] - t[j])``; those operations are repeated here elementwise.
    """

    def __init__(self, profiles: list[Profile], out: tuple[FloatArray, FloatArray] | None = None) -> None:
        # Every profile's tabulation (t and s) in one numpy pass (:func:`tabulate_progress`),
        # written into ``out`` if given (slices of a fleet's table).
        self.t, self.s, sizes = tabulate_progress(profiles, out)
        self.first = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.intp) if profiles else sizes
        self.last = self.first + sizes - 1
        self.duration = np.array([p.duration for p in profiles], dtype=np.float64)
        # Profiles are tabulated at (nearly) uniform steps: the knot a time falls in is first
        # guessed from its fraction of the duration, then corrected exactly in :meth:`progress`.
        steps = (sizes - 1).astype(np.float64)
        # A subnormal duration overflows to inf here; the guess is only a starting knot (clipped,
        # then corrected exactly), so an infinite rate is harmless.
        with np.errstate(over="ignore"):
            self._per_second = np.divide(steps, self.duration, out=np.zeros_like(steps), where=self.duration > 0.0)

    @staticmethod
    def merged(tables: list[_ProfileTable], store: tuple[FloatArray, FloatArray] | None = None) -> _ProfileTable:
        """One table of every segment of ``tables``, in order (offsets shifted; no arithmetic).

        ``store``: the tabulations (t, s) already laid out one table after another, each table's
        ``t`` and ``s`` views of them.  Without it they are moved in: each table's become views of
        the merged ones as they are copied (a robot's tabulation is megabytes at 5 ms)."""
        out = _ProfileTable([])
        sizes = [tb.t.size for tb in tables]
        shift = np.cumsum([0, *sizes[:-1]]).astype(np.intp)
        if store is not None:
            out.t, out.s = store
        else:
            out.t = np.empty(sum(sizes))
            out.s = np.empty(sum(sizes))
            for tb, k, size in zip(tables, shift.tolist(), sizes, strict=True):
                out.t[k : k + size] = tb.t
                out.s[k : k + size] = tb.s
                tb.t, tb.s = out.t[k : k + size], out.s[k : k + size]
        empty = np.zeros(0, dtype=np.intp)
        out.first = np.concatenate([empty] + [tb.first + k for tb, k in zip(tables, shift, strict=False)])
        out.last = np.concatenate([empty] + [tb.last + k for tb, k in zip(tables, shift, strict=False)])
        out.duration = np.concatenate([np.zeros(0)] + [tb.duration for tb in tables])
        out._per_second = np.concatenate([np.zeros(0)] + [tb._per_second for tb in tables])
        return out

    def progress(self, seg: npt.NDArray[np.intp], t: FloatArray) -> FloatArray:
        """``profiles[seg[i]].at(t[i])[0]`` for every ``i``."""
        tc = np.clip(t, 0.0, self.duration[seg])
        first, last = self.first[seg], self.last[seg]
        with np.errstate(invalid="ignore", over="ignore"):  # 0 * inf and inf: see __init__
            guess = np.nan_to_num(np.floor(tc * self._per_second[seg]))
        j = ProfileTables.knots(self.t, first, last, tc, guess)
        return ProfileTables.interpolate(self.t, self.s, j, first, last, tc)


def _counts(profiles: list[Profile]) -> tuple[FloatArray, npt.NDArray[np.intp]]:
    """Every profile's duration and number of tabulated samples (``Profile._count``)."""
    duration = np.array([p.duration for p in profiles], dtype=np.float64)
    count: npt.NDArray[np.intp] = np.maximum(2, np.ceil(duration / PROFILE_STEP - 1e-9) + 1).astype(np.intp)
    return duration, count


def tabulate_progress(
    profiles: list[Profile], out: tuple[FloatArray, FloatArray] | None = None
) -> tuple[FloatArray, FloatArray, npt.NDArray[np.intp]]:
    """``[p.tabulation()[:2] for p in profiles]`` concatenated (times, progress) and the number
    of samples of each, equal bit for bit, without a Python call per profile.

    The arithmetic is :class:`ccr.ir.motion.ProfileTables`' (one implementation for the schedule,
    the limits check and the geometry); ``out``: where to write the times and progress (arrays
    of the total size: a fleet's table, :meth:`MotionFleet.build`), else new arrays.
    """
    tables = ProfileTables(profiles, speeds=False)
    if out is None:
        return tables.t, tables.s, tables.size
    out[0][:] = tables.t
    out[1][:] = tables.s
    return out[0], out[1], tables.size
