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
    def _reach(self) -> tuple[list[float], list[float], bool]:
        """Segment end times, their running maximum, and whether the start times are sorted
        (Python floats: a diagnostic looks up a few segments, and numpy scalars cost more)."""
        ends = np.array([ps.t_end for ps in self.plan.segments], dtype=np.float64)
        reach = np.maximum.accumulate(ends) if ends.size else ends
        return ends.tolist(), reach.tolist(), bool(np.all(np.diff(self.t_starts) >= 0.0))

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
        x, y, h, _ = self._poses(times, with_arc=False)
        return x, y, h

    def corners_at(self, times: FloatArray, clearance: float = 0.0) -> FloatArray:
        """Footprint corners (n, 4, 2) at arbitrary show times."""
        x, y, h = self.state(times)
        return footprint_corners(self.rtype, x, y, h, clearance)

    def corners_and_arc(self, times: FloatArray, clearance: float = 0.0) -> tuple[FloatArray, FloatArray]:
        """``(corners_at(times, clearance), arc_at(times))``, bit for bit, from one segment lookup
        and one progress evaluation (the drift analysis's halving boxes need both at the same
        times; a wait's progress, which ``arc_at`` computes and discards, is not computed)."""
        x, y, h, arc = self._poses(times, with_arc=True)
        assert arc is not None
        return footprint_corners(self.rtype, x, y, h, clearance), arc

    def _poses(
        self, times: FloatArray, with_arc: bool
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray | None]:
        """:meth:`state` at ``times`` and, if ``with_arc``, :meth:`arc_at` from the same segment
        lookup and progress evaluation."""
        times = np.asarray(times, dtype=np.float64)
        p = self.plan.decl.initial_pose
        n = times.shape[0]
        x, y, h = np.full(n, p.x), np.full(n, p.y), np.full(n, p.heading)
        arc = np.zeros(times.shape) if with_arc else None
        if n == 0 or self.t_starts.size == 0:
            return x, y, h, arc
        owner = np.searchsorted(self.t_starts, times, side="right") - 1
        placed = np.flatnonzero(owner >= 0)
        seg = owner[placed]
        moves = self._has_path[seg]
        hold, held = placed[~moves], seg[~moves]
        x[hold], y[hold], h[hold] = self._hold[held, 0], self._hold[held, 1], self._hold[held, 2]
        go, seg_go = placed[moves], seg[moves]
        s = self._profiles.progress(seg_go, times[go] - self.t_starts[seg_go])
        x[go], y[go], h[go] = self._paths.pose(self._path_row[seg_go], s)
        if arc is not None:
            # arc_at: the segment's start plus its progress, plus 0.0 for a wait (as np.where gives it).
            arc[hold] = self._s_start[held] + 0.0
            arc[go] = self._s_start[seg_go] + s
        return x, y, h, arc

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

    The numbers are :class:`ccr.ir.motion.ProfileTables`' (``tests/verify/test_motion.py`` holds
    both to ``Profile.tabulation``), computed the way a geometry check of hundreds of robots can
    afford: building the motions of 300 robots tabulates 39 M samples, and ``ProfileTables``
    finds each sample's piece by comparing it with every knot of its chunk and gathers the cubic's
    coefficients from 2-D tables, then computes and discards the speeds: that was a third of the
    whole check.  Here the piece boundaries are found once per knot (a sample index, corrected on
    the grid's exact times), a running count turns them into each sample's piece, the
    coefficients are 1-D gathers, and ``u ** 3`` (a libm ``pow`` per sample) is taken only under a
    jerk (``u >= 0`` is finite, so with a zero jerk the term is that zero, as the product gives it).
    The cubic, the grid and the clean-up are the same operations in the same order.  Profiles
    whose knots are not in order (which no plan has) are left to ``ProfileTables``.

    ``out``: where to write the times and progress (arrays of the total size: a fleet's table,
    :meth:`MotionFleet.build`), else new arrays.
    """
    duration, count = _counts(profiles)
    total = int(count.sum())
    t_out, s_out = (np.empty(total), np.empty(total)) if out is None else out
    if not profiles:
        return t_out, s_out, count
    n_pieces, tk, sk, vk, ak, jk = _knot_table(profiles)
    real = np.arange(tk.shape[1] - 1)[None, :] < n_pieces[:, None]
    if not bool(np.all(~real | (tk[:, 1:] >= tk[:, :-1]))):
        # Knots out of order (a negative or NaN duration): the general piece search.
        tables = ProfileTables(profiles, speeds=False)
        t_out[:] = tables.t
        s_out[:] = tables.s
        return t_out, s_out, tables.size
    knots = _Knots(n_pieces, tk.ravel(), sk.ravel(), vk.ravel(), ak.ravel(), jk.ravel(), tk.shape[1])
    step = duration / (count - 1).astype(np.float64)  # as ProfileTables (and _grid_step)
    length = np.array([p.length for p in profiles], dtype=np.float64)
    start = np.cumsum(count) - count
    a = 0
    while a < len(profiles):
        # Chunks of about _CHUNK samples keep the intermediates small (a table is megabytes).
        b = max(a + 1, int(np.searchsorted(start, start[a] + _CHUNK, side="left")))
        lo, hi = int(start[a]), int(start[b - 1] + count[b - 1])
        _tabulate_chunk(
            knots, a, b, count[a:b], step[a:b], duration[a:b], length[a:b], t_out[lo:hi], s_out[lo:hi]
        )
        a = b
    return t_out, s_out, count


#: Samples :func:`tabulate_progress` tabulates at once.
_CHUNK = 1 << 17


class _Knots(NamedTuple):
    """``_knot_table`` flattened: row ``profile * width + piece``."""

    n_pieces: npt.NDArray[np.intp]
    tk: FloatArray
    sk: FloatArray
    vk: FloatArray
    ak: FloatArray
    jk: FloatArray
    width: int


def _grid_at(
    j: npt.NDArray[np.intp], count: npt.NDArray[np.intp], step: FloatArray, duration: FloatArray
) -> FloatArray:
    """Sample ``j`` of ``np.linspace(0, duration, count)`` as ``ProfileTables`` computes it
    (elementwise; ``j`` in ``0..count - 1``)."""
    k = j.astype(np.float64)
    flat = step == 0.0
    t: FloatArray = np.where(flat, k / (count - 1) * duration, k * step) + 0.0
    return np.where(j == count - 1, duration, t)


def _tabulate_chunk(
    knots: _Knots,
    a: int,
    b: int,
    count: npt.NDArray[np.intp],
    step: FloatArray,
    duration: FloatArray,
    length: FloatArray,
    t: FloatArray,
    s_out: FloatArray,
) -> None:
    """The tables of profiles ``a:b`` (their counts, steps, durations and lengths given) into
    ``t`` and ``s_out``."""
    n = b - a
    m = t.shape[0]
    first = np.cumsum(count) - count
    last = first + count - 1
    group = np.repeat(np.arange(n, dtype=np.intp), count)
    k = (np.arange(m, dtype=np.intp) - first[group]).astype(np.float64)  # index in its table
    flat = step == 0.0
    np.multiply(k, step[group], out=t)
    if flat.any():
        rows = flat[group]
        t[rows] = k[rows] / (count[group[rows]] - 1) * duration[group[rows]]
    t += 0.0
    t[last] = duration
    # The piece of each sample: evaluate_pieces' searchsorted(tk, t, "right") - 1 clipped to the
    # pieces, i.e. the number of inner knots (1 .. pieces - 1) at or before it.  Inner knot i of
    # a profile is passed by its samples from the first whose time reaches it: that index,
    # guessed from the step and corrected on the grid's own times, marks where the count rises.
    width = knots.width
    n_pieces = knots.n_pieces[a:b]
    marks = np.zeros(m + 1, dtype=np.intp)
    for i in range(1, width - 1):
        g = np.flatnonzero(n_pieces > i)
        if g.size == 0:
            break
        at = knots.tk[(a + g) * width + i]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            guess = np.nan_to_num(np.ceil(at / step[g]), nan=0.0, posinf=0.0, neginf=0.0)
        j = np.clip(guess, 0.0, count[g].astype(np.float64)).astype(np.intp)
        while True:
            down = (j > 0) & (_grid_at(np.maximum(j - 1, 0), count[g], step[g], duration[g]) >= at)
            up = (j < count[g]) & (_grid_at(np.minimum(j, count[g] - 1), count[g], step[g], duration[g]) < at)
            if not (down.any() or up.any()):
                break
            j = j - down + up
        inside = j < count[g]  # a knot past every sample changes no sample's piece
        np.add.at(marks, first[g[inside]] + j[inside], 1)
    passed = np.cumsum(marks[:m])
    idx = passed - (passed[first] - marks[first])[group]
    row = (a + group) * width + idx
    u = t - knots.tk[row]
    jt = knots.jk[row]
    cube = np.zeros(m)
    jerky = np.flatnonzero(jt != 0.0)
    cube[jerky] = u[jerky] ** 3
    s = knots.sk[row] + knots.vk[row] * u + knots.ak[row] * u * u / 2.0 + jt * cube / 6.0
    # ProfileTables' clean-up: clamp at 0, a running maximum in the tables whose progress ever
    # falls (where it never does, the running maximum changes nothing), clamp at the length, the
    # last sample the length exactly.
    s = np.maximum(s, 0.0)
    falls = np.flatnonzero(s[1:] < s[:-1])
    falls = falls[group[falls] == group[falls + 1]]
    for p in np.unique(group[falls]).tolist():
        lo, hi = int(first[p]), int(last[p]) + 1
        s[lo:hi] = np.maximum.accumulate(s[lo:hi])
    np.minimum(s, length[group], out=s_out)
    s_out[last] = length


def _knot_table(
    profiles: list[Profile],
) -> tuple[npt.NDArray[np.intp], FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """The piece counts and ``_knots`` of every profile, one row each (padded with zeros): the
    recurrence of ``ccr.ir.motion._knots_list`` one piece index at a time over every profile
    that has that piece, the same operations in the same order (``d ** 3`` in Python, as there)."""
    n_prof = len(profiles)
    n_pieces = np.array([len(p.pieces) for p in profiles], dtype=np.intp)
    width = int(n_pieces.max()) + 1
    flat = [piece for p in profiles for piece in p.pieces]
    piece_d = np.zeros((n_prof, width))
    piece_a = np.zeros((n_prof, width))
    piece_j = np.zeros((n_prof, width))
    piece_d3 = np.zeros((n_prof, width))
    rows = np.repeat(np.arange(n_prof), n_pieces)
    cols = np.arange(rows.size) - np.repeat(np.cumsum(n_pieces) - n_pieces, n_pieces)
    if flat:
        piece_d[rows, cols] = [d for d, _, _ in flat]
        piece_a[rows, cols] = [a for _, a, _ in flat]
        piece_j[rows, cols] = [j for _, _, j in flat]
        piece_d3[rows, cols] = [d**3 for d, _, _ in flat]
    tk = np.zeros((n_prof, width))
    sk = np.zeros((n_prof, width))
    vk = np.zeros((n_prof, width))
    ak = np.zeros((n_prof, width))
    jk = np.zeros((n_prof, width))
    vk[:, 0] = [p.v0 for p in profiles]
    for i in range(width - 1):
        on = np.flatnonzero(n_pieces > i)
        d, a0, j, d3 = piece_d[on, i], piece_a[on, i], piece_j[on, i], piece_d3[on, i]
        ak[on, i] = a0
        jk[on, i] = j
        tk[on, i + 1] = tk[on, i] + d
        sk[on, i + 1] = sk[on, i] + vk[on, i] * d + a0 * d * d / 2.0 + j * d3 / 6.0
        vk[on, i + 1] = vk[on, i] + a0 * d + j * d * d / 2.0
        ak[on, i + 1] = a0 + j * d
    return n_pieces, tk, sk, vk, ak, jk
