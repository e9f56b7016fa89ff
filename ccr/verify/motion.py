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

import math

import numpy as np

from ccr.ir import heading_difference
from ccr.schedule import Plan, RobotPlan, evaluate_robot, sample_times
from ccr.verify.footprint import FloatArray, footprint_corners, footprint_radius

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
        prev = rp.decl.initial_pose
        travelled = 0.0
        for j, ps in enumerate(segs):
            path = ps.motion.path
            if path is None:
                start = end = ps.segment.end_pose
                length = 0.0
            else:
                start = path.start
                end = path.end_pose()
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
        self.corners = footprint_corners(self.rtype, x, y, h)
        # The bound between consecutive samples, from one evaluation of the distance travelled.
        arc = self.arc_at(grid)
        self.delta = self._bound(grid[:-1], grid[1:], arc[:-1], arc[1:])

    def state(self, times: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Exact (x, y, heading) at ``times``: ``state_at`` restricted to the segments involved."""
        times = np.asarray(times, dtype=np.float64)
        decl = self.plan.decl
        if times.size == 0:
            return times.copy(), times.copy(), times.copy()
        owner = np.searchsorted(self.t_starts, times, side="right") - 1
        present = np.unique(owner[owner >= 0])
        if present.size == 0:
            p = decl.initial_pose
            n = times.shape[0]
            return np.full(n, p.x), np.full(n, p.y), np.full(n, p.heading)
        # Only the segments some time falls in: each time's latest started segment among them is
        # its own, and a batch spread over a long show does not walk every segment between.
        segments = self.plan.segments
        st = evaluate_robot(decl, tuple(segments[k] for k in present.tolist()), times)
        return st.x, st.y, st.heading

    def corners_at(self, times: FloatArray, clearance: float = 0.0) -> FloatArray:
        """Footprint corners (n, 4, 2) at arbitrary show times."""
        x, y, h = self.state(times)
        return footprint_corners(self.rtype, x, y, h, clearance)

    def arc_at(self, times: FloatArray) -> FloatArray:
        """Distance travelled since the show began (m, non-decreasing) at ``times``."""
        times = np.asarray(times, dtype=np.float64)
        out = np.zeros(times.shape)
        j = np.searchsorted(self.t_starts, times, side="right") - 1
        # Times grouped by segment in one sort (a mask per segment would cost samples x segments).
        order = np.argsort(j, kind="stable")
        groups = np.split(order, np.flatnonzero(np.diff(j[order])) + 1) if times.size else []
        for sel in groups:
            seg = int(j[sel[0]])
            if seg < 0:
                continue
            ps = self.plan.segments[seg]
            s_local, _ = ps.motion.profile.at(times[sel] - ps.t_start)
            out[sel] = self._s_start[seg] + (s_local if ps.motion.path is not None else 0.0)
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
