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

import functools
import math

import numpy as np
import numpy.typing as npt

from ccr.defaults import PROFILE_STEP
from ccr.ir import PathTable, Pose, Profile, heading_difference
from ccr.schedule import Plan, RobotPlan, sample_times
from ccr.verify.footprint import FloatArray, footprint_corners, footprint_extent, footprint_radius

__all__ = ["RobotMotion", "plan_grid"]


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

    def __init__(self, rp: RobotPlan, grid: FloatArray, clearance: float = 0.0) -> None:
        self.plan = rp
        self.name = rp.name
        self.rtype = rp.decl.type
        self.grid = grid
        self.radius = footprint_radius(self.rtype, clearance)
        segs = rp.segments
        self.t_starts = np.array([ps.t_start for ps in segs], dtype=np.float64)
        self._seg_k = np.zeros(len(segs))
        self._s_start = np.zeros(len(segs))
        self._profiles = _ProfileTable([ps.motion.profile for ps in segs])
        moving = [j for j, ps in enumerate(segs) if ps.motion.path is not None]
        self._has_path = np.zeros(len(segs), dtype=bool)
        self._has_path[moving] = True
        # Segment -> its row in the path table (waits have none).
        self._path_row = np.full(len(segs), -1, dtype=np.intp)
        self._path_row[moving] = np.arange(len(moving))
        self._paths = PathTable([segs[j].motion.path for j in moving])  # type: ignore[misc]
        end_x, end_y, end_h = self._paths.end_poses()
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


class _ProfileTable:
    """Many segments' speed profiles flattened: progress ``s`` of segment ``seg[i]`` at local
    time ``t[i]`` for every ``i`` in one numpy pass, equal bit for bit to ``Profile.at`` (which
    clips to the profile's duration and calls ``np.interp`` on its tabulation).

    ``np.interp`` finds the ``j`` with ``t[j] <= x < t[j + 1]`` and returns ``s[j]`` at a knot
    or at the last one, else ``slope * (x - t[j]) + s[j]`` with ``slope = (s[j+1] - s[j]) /
    (t[j+1] - t[j])``; those operations are repeated here elementwise.
    """

    def __init__(self, profiles: list[Profile]) -> None:
        # Every profile's tabulation (t and s) in one numpy pass (:func:`tabulate_progress`).
        self.t, self.s, sizes = tabulate_progress(profiles)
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

    def progress(self, seg: npt.NDArray[np.intp], t: FloatArray) -> FloatArray:
        """``profiles[seg[i]].at(t[i])[0]`` for every ``i``."""
        tc = np.clip(t, 0.0, self.duration[seg])
        first, last = self.first[seg], self.last[seg]
        with np.errstate(invalid="ignore", over="ignore"):  # 0 * inf and inf: see __init__
            guess = np.clip(np.nan_to_num(np.floor(tc * self._per_second[seg])), 0.0, (last - first).astype(np.float64))
        j = first + guess.astype(np.intp)
        tab_t, tab_s = self.t, self.s
        while True:
            up = (j < last) & (tab_t[np.minimum(j + 1, last)] <= tc)
            down = (j > first) & (tab_t[j] > tc)
            if not (up.any() or down.any()):
                break
            j = j + up - down
        out: FloatArray = tab_s[j].copy()
        inner = np.flatnonzero((j < last) & (tab_t[j] != tc) & (tc >= tab_t[first]))
        if inner.size:
            k = j[inner]
            x = tc[inner]
            slope = (tab_s[k + 1] - tab_s[k]) / (tab_t[k + 1] - tab_t[k])
            val = slope * (x - tab_t[k]) + tab_s[k]
            bad = np.isnan(val)
            if bad.any():
                # np.interp's fallbacks for infinite slopes.
                val[bad] = slope[bad] * (x[bad] - tab_t[k[bad] + 1]) + tab_s[k[bad] + 1]
                still = np.isnan(val) & (tab_s[k] == tab_s[k + 1])
                val[still] = tab_s[k[still]]
            out[inner] = val
        below = tc < tab_t[first]
        out[below] = tab_s[first[below]]
        return out


def tabulate_progress(profiles: list[Profile]) -> tuple[FloatArray, FloatArray, npt.NDArray[np.intp]]:
    """``[p.tabulation()[:2] for p in profiles]`` concatenated (times, progress) and the number
    of samples of each, equal bit for bit, without a Python call per profile.

    A robot's show has hundreds of profiles tabulated at 5 ms, so one tabulation after another
    (each ``evaluate_pieces`` computing its knots in Python) was most of building its motion.
    Here the same operations run elementwise over all of them: the knots of ``_knots`` piece by
    piece across every profile (``d ** 3`` in Python, as there), the grid of ``_grid``, the cubic
    of ``evaluate_pieces`` and the clean-up of ``Profile._stretch`` (clamp at 0, running maximum,
    clamp at the length, the last sample the length exactly).
    """
    n_prof = len(profiles)
    if n_prof == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0, dtype=np.intp)
    n_pieces, tk, sk, vk, ak, jk = _knot_table(profiles)
    width = tk.shape[1]
    # Profile._count and _grid: np.linspace(0, duration, count) as linspace computes it.
    duration = np.array([p.duration for p in profiles], dtype=np.float64)
    count = np.maximum(2, np.ceil(duration / PROFILE_STEP - 1e-9) + 1).astype(np.intp)
    step = duration / (count - 1)
    owner = np.repeat(np.arange(n_prof), count)
    start = np.cumsum(count) - count
    k = (np.arange(owner.size) - start[owner]).astype(np.float64)
    st = step[owner]
    zero = st == 0.0
    t = k * st
    if zero.any():
        t[zero] = k[zero] / (count[owner[zero]] - 1) * duration[owner[zero]]
    t += 0.0
    last = start + count - 1
    t[last] = duration
    # evaluate_pieces: the piece a time falls in (searchsorted on the knots, clipped to the
    # pieces there are), then the cubic with the same operations in the same order.
    idx = np.zeros(owner.size, dtype=np.intp)
    for i in range(1, width - 1):
        # Knot i counts for the profiles with more than i pieces (the last knot never does).
        knot = np.where(n_pieces > i, tk[:, i], np.inf)
        idx += np.repeat(knot, count) <= t
    at = owner * width + idx
    u = t - tk.ravel()[at]
    jt = jk.ravel()[at]
    # ``u ** 3`` (a libm ``pow`` per sample, the dearest operation here) only under a jerk: u is
    # finite and >= 0, so with jt = +-0 the term is +-0 whatever the cube, as jt * 0.0 gives it.
    cube = np.zeros(u.shape)
    jerky = np.flatnonzero(jt != 0.0)
    cube[jerky] = u[jerky] ** 3
    s = sk.ravel()[at] + vk.ravel()[at] * u + ak.ravel()[at] * u * u / 2.0 + jt * cube / 6.0
    # Profile._stretch's clean-up: a running maximum within each profile (only profiles whose
    # progress ever decreases need one), then the clamp to the length.
    s = np.maximum(s, 0.0)
    falls = np.flatnonzero(s[1:] < s[:-1]) + 1
    for p in np.unique(owner[falls[owner[falls] == owner[falls - 1]]]).tolist():
        seg = slice(int(start[p]), int(last[p]) + 1)
        s[seg] = np.maximum.accumulate(s[seg])
    length = np.array([p.length for p in profiles], dtype=np.float64)
    s = np.minimum(s, length[owner])
    s[last] = length
    return t, s, count


def _knot_table(
    profiles: list[Profile],
) -> tuple[npt.NDArray[np.intp], FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """The piece counts and ``_knots`` of every profile, one row each (padded with zeros)."""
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
        piece_d3[rows, cols] = [d**3 for d, _, _ in flat]  # Python's power, as _knots takes it
    # _knots, one piece index at a time over every profile that has that piece.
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
