"""Unshaped profile durations against time-optimal references under the same wheel limits.

    python benchmarks/bench_profiles.py --n 300 --seed 1

Random forward paths of lines, arcs and clothoids (EV3 type, |k| <= k_max, |dk/ds| <= sigma_max,
curvature continuous), each profiled by ``profile_segment`` at ``maxSpeed(max)``,
``acceleration(max)``, ``deceleration(max)``, and compared with (see benchmarks/README.md):

* TOPP-RA (``toppra`` 0.6.10) on the same path in wheel space, q(s) = (s_left, s_right), with
  |dq_i/dt| <= wheel rim speed and |d2q_i/dt2| <= wheel rim acceleration: time-optimal without
  a jerk limit, so not a fair optimum for a jerk-limited profile;
* the jerk-limited optimum under exactly CCR's limits (:func:`jerk_optimum`, IPOPT);
* a provable jerk-aware lower bound (:func:`jerk_bound`);
* TOPP-RA again with CCR's jerk limit lifted to 200 m/s^3 (3 ms ramps), which isolates how well
  the speed-limit curve is followed from what the jerk limit costs.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path as FsPath

import numpy as np

sys.path.insert(0, str(FsPath(__file__).resolve().parent.parent))

from ccr.ir import FloatArray, Path, PathPiece, Pose, RobotType, Segment, SpeedSettings, StraightSpec
from ccr.ir.robot_types import EV3
from ccr.optimize.paths import sigma_max
from ccr.optimize.profiles import profile_segment

BoolArray = np.ndarray[tuple[int, ...], np.dtype[np.bool_]]


def random_path(rng: np.random.Generator, rtype: RobotType) -> Path:
    """2-6 pieces: arcs/lines and clothoids joining them, curvature continuous."""
    k_max, s_max = rtype.max_curvature, sigma_max(rtype)
    pieces: list[PathPiece] = []
    k = 0.0
    for _ in range(int(rng.integers(2, 7))):
        if rng.random() < 0.5:
            pieces.append(PathPiece(1, float(rng.uniform(0.2, 2.5)), k, k))
        else:
            k1 = float(rng.uniform(-k_max, k_max)) if rng.random() < 0.7 else 0.0
            length = max(abs(k1 - k) / s_max, float(rng.uniform(0.1, 1.0)))
            pieces.append(PathPiece(1, length, k, k1))
            k = k1
    return Path(Pose(0.0, 0.0, 0.0), tuple(pieces))


def toppra_profile(path: Path, rtype: RobotType) -> tuple[float, FloatArray, FloatArray]:
    """TOPP-RA under wheel speed and acceleration limits (no jerk limit).

    Returns the duration (s) and the time-optimal path speed ``sd`` (m/s) at the grid points
    ``s`` (m): the greedy forward pass over the controllable sets, i.e. the pointwise highest
    speed any profile within those limits can have.
    """
    import toppra as ta
    import toppra.algorithm as algo
    from toppra import constraint

    ta.setup_logging("WARNING")
    n = max(200, math.ceil(path.length / 0.005))
    ss = np.linspace(0.0, path.length, n + 1)
    k = path.sample(ss).curvature
    half_b = rtype.track_width / 2.0
    # Wheel rim positions: ds_left/ds = 1 + k b/2, ds_right/ds = 1 - k b/2 (trapezoid rule).
    dl = 1.0 + k * half_b
    dr = 1.0 - k * half_b
    ql = np.concatenate([[0.0], np.cumsum((dl[1:] + dl[:-1]) / 2.0 * np.diff(ss))])
    qr = np.concatenate([[0.0], np.cumsum((dr[1:] + dr[:-1]) / 2.0 * np.diff(ss))])
    spline = ta.SplineInterpolator(ss, np.stack([ql, qr], axis=1))
    w, a = rtype.max_speed, rtype.max_acceleration
    vel = constraint.JointVelocityConstraint(np.array([[-w, w], [-w, w]]))
    acc = constraint.JointAccelerationConstraint(np.array([[-a, a], [-a, a]]))
    grid = np.linspace(0.0, path.length, max(400, math.ceil(path.length / 0.005)) + 1)
    inst = algo.TOPPRA([vel, acc], spline, gridpoints=grid, parametrizer="ParametrizeConstAccel")
    traj = inst.compute_trajectory(0.0, 0.0)
    if traj is None:
        raise RuntimeError("TOPP-RA failed")
    sd = np.maximum(np.asarray(inst.problem_data.sd_vec, dtype=float), 0.0)
    return float(traj.duration), grid, sd


def _ramp(tau: FloatArray, a0: FloatArray, jerk: float, cap: float) -> tuple[FloatArray, FloatArray]:
    """Speed change and distance term of a(t) = a0 + jerk t, saturating at ``cap``.

    Returns (dv(tau), dq(tau)) with dv = integral of a and dq = integral of dv, so a profile
    starting at speed w covers w tau + dq.
    """
    t1 = np.maximum((cap - a0) / jerk, 0.0)
    te = np.minimum(tau, t1)
    tl = np.maximum(tau - t1, 0.0)
    dv_e = a0 * te + jerk * te**2 / 2.0
    dv = dv_e + cap * tl
    dq = a0 * te**2 / 2.0 + jerk * te**3 / 6.0 + dv_e * tl + cap * tl**2 / 2.0
    return dv, dq


class _RangeMax:
    """Maximum of ``u`` over index ranges [i, j] in O(1) per query (a sparse table)."""

    def __init__(self, u: FloatArray) -> None:
        self.n = len(u)
        self.levels = [u]
        width = 1
        while 2 * width <= self.n:
            prev = self.levels[-1]
            self.levels.append(np.maximum(prev[:-width], prev[width:]))
            width *= 2

    def query(self, i: FloatArray, j: FloatArray) -> FloatArray:
        """max u[i..j] (0 where the range lies beyond the end; i <= j, i >= 0)."""
        outside = i >= self.n
        i = np.minimum(i, self.n - 1)
        j = np.clip(j, i, self.n - 1)
        k = np.floor(np.log2(j - i + 1)).astype(int)
        out = np.zeros(i.shape)
        for lv in np.unique(k):
            m = k == lv
            table = self.levels[lv]
            out[m] = np.maximum(table[i[m]], table[j[m] - (1 << lv) + 1])
        return np.where(outside, 0.0, out)


def _fits_ahead(
    grid: FloatArray,
    u: FloatArray,
    rmax: _RangeMax,
    pos: FloatArray,
    w: FloatArray,
    a_lo: FloatArray,
    a_hi: FloatArray,
    amax: float,
    jerk: float,
    frac: FloatArray,
    vtop: float,
) -> BoolArray:
    """Whether some profile at speed w at ``pos`` with a(pos) in [a_lo, a_hi] can stay under u ahead.

    Ahead of pos the speed is at least v_lo(tau) (acceleration falling at full jerk from a_lo,
    then -amax) and the robot is between pos + D_lo(tau) and pos + D_hi(tau) (acceleration rising
    at full jerk from a_hi, then amax).  So u, maximised over that stretch, must be >= v_lo(tau)
    for every tau until v_lo reaches zero.
    """
    # tau until v_lo reaches zero: while the acceleration still falls, or in the -amax part.
    t1 = (a_lo + amax) / jerk
    early = (a_lo + np.sqrt(a_lo * a_lo + 2.0 * jerk * w)) / jerk
    v1 = w + a_lo * t1 - jerk * t1 * t1 / 2.0
    t_max = np.where(early <= t1, early, t1 + np.maximum(v1, 0.0) / amax)
    tau = t_max[:, None] * frac[None, :]
    dv_lo, dq_lo = _ramp(tau, a_lo[:, None], -jerk, -amax)
    _, dq_hi = _ramp(tau, a_hi[:, None], jerk, amax)
    speed = w[:, None] + dv_lo
    near = pos[:, None] + w[:, None] * tau + dq_lo
    # The robot is nowhere faster than the bound's maximum, which caps how far it gets.
    far = pos[:, None] + np.minimum(np.maximum(w[:, None] * tau + dq_hi, 0.0), vtop * tau)
    step = float(grid[1] - grid[0])
    i = np.maximum(np.floor(near / step), 0).astype(int)
    j = np.maximum(np.ceil(far / step), 0).astype(int)
    room = rmax.query(i.ravel(), j.ravel()).reshape(i.shape)
    fits = (room >= speed - 1e-12) | (speed <= 0.0)
    # The robot passes pos + D_lo(tau) no later than tau, so at no less than the lowest v_lo so
    # far: u there must allow that (the exact position makes this the sharper test once v_lo falls).
    floor = np.minimum.accumulate(speed, axis=1)
    at = np.interp(near, grid, u, left=0.0, right=0.0)
    fits &= (at >= floor - 1e-12) | (floor <= 0.0)
    return np.asarray(np.all(fits, axis=1), dtype=np.bool_)


def jerk_bound(
    s: FloatArray,
    u0: FloatArray,
    amax: float,
    jerk: float,
    step: float = 0.004,
    samples: int = 40,
    cells: int = 8,
) -> float:
    """A lower bound (s) on the duration of any rest-to-rest profile under the same limits as CCR.

    ``u0`` at ``s`` is the pointwise upper bound on the speed without a jerk limit (TOPP-RA's
    time-optimal speed, which every profile within the speed and acceleration limits stays under).
    With |a| <= amax and |da/dt| <= jerk as well, a speed w at position s is possible only if, for
    the acceleration a there, the least speeds the robot can have after s (and, mirrored, before
    s) fit under the bound: see :func:`_fits_ahead` and the derivation in benchmarks/README.md.
    The acceleration is unknown, so [-amax, amax] is split into ``cells`` intervals and w passes
    if it fits both ways for one of them; the largest w that passes (bisection) bounds the speed.
    Two rounds, then the duration of the bound itself (linear speed in time between grid points).
    """
    length = float(s[-1])
    n = max(50, math.ceil(length / step))
    grid = np.linspace(0.0, length, n + 1)
    u = np.interp(grid, s, u0)
    u[0] = u[-1] = 0.0
    # From rest at s=0 (a=0) no profile is faster at s than the fastest start, full jerk then
    # full acceleration (a^2 <= 2 J v while a rises from 0 keeps any profile under it); the same
    # mirrored at the end.
    t_all = np.linspace(0.0, 4.0 * (float(np.max(u)) / amax + amax / jerk), 4000)
    rise, dist = _ramp(t_all, np.zeros_like(t_all), jerk, amax)
    u = np.minimum(u, np.interp(grid, dist, rise))
    u = np.minimum(u, np.interp(length - grid, dist, rise))
    vtop = float(np.max(u))
    frac = np.linspace(0.0, 1.0, samples + 1)[1:]
    edges = np.linspace(-amax, amax, cells + 1)
    for _ in range(2):
        ahead = _RangeMax(u)
        behind = _RangeMax(u[::-1].copy())
        lo = np.zeros_like(u)
        hi = u.copy()
        for _ in range(16):
            w = 0.5 * (lo + hi)
            ok = np.zeros(u.shape, dtype=bool)
            for c in range(cells):
                a_lo = np.full(u.shape, edges[c])
                a_hi = np.full(u.shape, edges[c + 1])
                fwd = _fits_ahead(grid, u, ahead, grid, w, a_lo, a_hi, amax, jerk, frac, vtop)
                # Before s, in reversed time, the acceleration is -a: mirror path and interval.
                bwd = _fits_ahead(grid, u[::-1].copy(), behind, length - grid, w, -a_hi, -a_lo, amax, jerk, frac, vtop)
                ok |= np.logical_and(fwd, bwd)
            lo = np.where(ok, w, lo)
            hi = np.where(ok, hi, w)
        u = np.minimum(u, hi)
    return float(np.sum(2.0 * np.diff(grid) / np.maximum(u[1:] + u[:-1], 1e-9)))


def jerk_optimum(
    path: Path, rtype: RobotType, warm_s: FloatArray, warm_v: FloatArray, step: float = 0.005
) -> tuple[float, FloatArray, FloatArray]:
    """Time-optimal duration (s) under wheel speed, wheel acceleration and path jerk limits (IPOPT).

    A direct transcription in arc length: nodes every ``step`` m with speed v_i >= 0 and path
    acceleration a_i; d(v^2)/ds = 2a (trapezoid), dt_i = 2 ds / (v_i + v_i+1); per node
    v (1 + |k| b/2) <= W and both wheels' accelerations a (1 +- k b/2) +- v^2 sigma b/2 within
    +-A (sigma of the pieces on both sides of the node); |a_i+1 - a_i| <= J dt_i.  Rest to rest
    with a = 0 at both ends; minimise sum dt_i.  Warm-started from CCR's own profile (feasible),
    so IPOPT returns a feasible local optimum: an upper bound on the true optimum (to the
    transcription's accuracy), where :func:`jerk_bound` is a lower one.  Returns the duration
    (NaN if IPOPT fails) and the optimal speed at the nodes.
    """
    import casadi as ca

    n = max(100, math.ceil(path.length / step))
    ss = np.linspace(0.0, path.length, n + 1)
    ds = path.length / n
    half_b = rtype.track_width / 2.0
    k = path.sample(ss).curvature
    # sigma of the piece on each side of every node.
    bounds = np.cumsum([0.0] + [p.length for p in path.pieces])
    sig = np.array([(p.k_end - p.k_start) / p.length if p.length > 0 else 0.0 for p in path.pieces])
    left = np.clip(np.searchsorted(bounds, ss, side="left") - 1, 0, len(sig) - 1)
    right = np.clip(np.searchsorted(bounds, ss, side="right") - 1, 0, len(sig) - 1)
    w, amax, jerk = rtype.max_speed, rtype.max_acceleration, rtype.max_jerk
    opti = ca.Opti()
    v = opti.variable(n + 1)
    a = opti.variable(n + 1)
    opti.subject_to(v[0] == 0)
    opti.subject_to(v[n] == 0)
    opti.subject_to(a[0] == 0)
    opti.subject_to(a[n] == 0)
    opti.subject_to(opti.bounded(0, v, (w / (1.0 + np.abs(k) * half_b)).tolist()))
    opti.subject_to(v[1:] ** 2 - v[:-1] ** 2 == ds * (a[1:] + a[:-1]))
    dt = 2.0 * ds / (v[1:] + v[:-1] + 1e-9)
    opti.subject_to(opti.bounded(-jerk * dt, a[1:] - a[:-1], jerk * dt))
    for sg in (sig[left], sig[right]):
        for side in (1.0, -1.0):
            wheel = a * (1.0 + side * k * half_b) + side * v**2 * sg * half_b
            opti.subject_to(opti.bounded(-amax, wheel, amax))
    opti.minimize(ca.sum1(dt))
    v_init = np.interp(ss, warm_s, warm_v)
    v_init[1:-1] = np.maximum(v_init[1:-1], 1e-3)
    a_init = np.gradient(v_init**2, ss) / 2.0
    a_init[0] = a_init[-1] = 0.0
    opti.set_initial(v, v_init)
    opti.set_initial(a, a_init)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "max_iter": 3000, "tol": 1e-9, "sb": "yes"})
    try:
        sol = opti.solve()
        vs = np.asarray(sol.value(v), dtype=float)
    except RuntimeError:
        return math.nan, ss, v_init
    return float(np.sum(2.0 * ds / np.maximum(vs[1:] + vs[:-1], 1e-12))), ss, vs


def main() -> None:
    """Run the benchmark and print a Markdown table row plus the worst cases."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    parser.add_argument("--n", type=int, default=200)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    rtype = EV3
    fast = dataclasses.replace(rtype, max_jerk=200.0)
    speed = SpeedSettings(rtype.max_speed, rtype.max_acceleration, rtype.max_acceleration)
    seg = Segment("bench", 0, "moveTo", None, Pose(0, 0, 0), Pose(0, 0, 0), StraightSpec(1.0, 1), speed)
    ratios, ratios_nj, ratios_jb, ratios_opt, t_ours, t_ref = [], [], [], [], [], []
    fails = 0
    worst: list[tuple[float, float, int]] = []
    for i in range(args.n):
        path = random_path(rng, rtype)
        t0 = time.perf_counter()
        ours = profile_segment(seg, path, rtype).profile.duration
        t_ours.append(time.perf_counter() - t0)
        prof = profile_segment(seg, path, rtype).profile
        nojerk = profile_segment(seg, path, fast).profile.duration
        t0 = time.perf_counter()
        ref, grid, sd = toppra_profile(path, rtype)
        t_ref.append(time.perf_counter() - t0)
        bound = max(ref, jerk_bound(grid, sd, rtype.max_acceleration, rtype.max_jerk))
        ratios.append(ours / ref)
        ratios_nj.append(nojerk / ref)
        ratios_jb.append(ours / bound)
        # The jerk-limited optimum from two starts (CCR's profile and TOPP-RA's): the better one.
        opt = min(jerk_optimum(path, rtype, prof.s, prof.v)[0], jerk_optimum(path, rtype, grid, sd)[0])
        if not math.isfinite(opt):
            fails += 1
            opt = bound
        ratios_opt.append(ours / opt)
        worst.append((ours / opt, path.length, i))
    r, rn, rj, ro = np.array(ratios), np.array(ratios_nj), np.array(ratios_jb), np.array(ratios_opt)
    print(f"n={args.n} seed={args.seed} mean path length {np.mean([w[1] for w in worst]):.2f} m")
    print(
        "| vs | median | p95 | max | <= 1.05 |\n|---|---|---|---|---|\n"
        + "\n".join(
            f"| {name} | {np.median(x):.3f} | {np.percentile(x, 95):.3f} | {x.max():.3f} "
            f"| {100 * np.mean(x <= 1.05):.1f} % |"
            for name, x in (
                ("TOPP-RA (no jerk limit)", r),
                ("jerk-limited optimum (IPOPT)", ro),
                ("jerk-aware lower bound", rj),
                ("TOPP-RA, CCR with jerk 200 m/s^3", rn),
            )
        )
    )
    print(f"profile ms median {1000 * np.median(t_ours):.1f}, TOPP-RA ms median {1000 * np.median(t_ref):.1f}")
    print(f"IPOPT failed on {fails} paths (the lower bound stands in for them)")
    worst.sort(key=lambda w: -w[0])
    for ratio, length, idx in worst[:3]:
        print(f"worst vs the jerk-limited optimum: ratio {ratio:.3f} on a {length:.2f} m path (#{idx})")


if __name__ == "__main__":
    main()
