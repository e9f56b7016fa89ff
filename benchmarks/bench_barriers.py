"""Longest waits at pairwise barriers: the precedence graph against the old exponential search.

Shows: ``bench_timing.show_source``'s crowded 8 x 200 loops without its full ``synchronize()``,
with ``n`` pairwise ``synchronize(a, b)`` of random robots spread evenly through the script.
For each ``n`` the table gives the CPU time (process time: the machine is shared) of every
barrier's longest wait per participant
(``TimingNetwork.max_wait``, what the ``--verify`` summary prints), the old search on the
distance graph (``tests/verify/test_precedence.reference_max_difference``) where it finishes in
reasonable time, their ratio, whether the two agree, and the bound table's share.

    python benchmarks/bench_barriers.py [--old-up-to N] [--quick]

``--verify`` times instead the whole ``verify(plan)`` of the same shows, and the drift analysis
inside it (``analyze_timing``), against the timing analysis of the revision before the overlap
questions used the precedence graph (``reference_code.reference_timing``), in the same process,
and checks that the two reports are identical (every diagnostic's repr, the summary, its data):

    python benchmarks/bench_barriers.py --verify [--ref-up-to N] [--sizes 14,50,100]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_timing import show_source

import ccr.verify.timing as timing_package
from ccr.compile import compile_source
from ccr.schedule import Plan
from ccr.verify import Report, verify
from ccr.verify.stn import TimingNetwork
from ccr.verify.timing.network import build_network
from tests.verify.test_precedence import reference_max_difference

_INSTRUCTIONS = ("move(", "circleRight(", "wait(")


def pairwise_source(n_robots: int, n_instructions: int, n_barriers: int, seed: int = 1) -> str:
    """``show_source`` without full barriers, ``n_barriers`` random pairwise ones spread evenly."""
    lines = show_source(n_robots, n_instructions, seed=seed, sync_every=n_instructions + 1).splitlines()
    head = [ln for ln in lines if not ln.startswith(_INSTRUCTIONS)]
    body = [ln for ln in lines if ln.startswith(_INSTRUCTIONS)]
    rng = np.random.default_rng(seed + 7)
    every = max(1, len(body) // (n_barriers + 1))
    out, placed = list(head), 0
    for i, ln in enumerate(body):
        out.append(ln)
        if (i + 1) % every == 0 and placed < n_barriers:
            a, b = rng.choice(n_robots, 2, replace=False)
            out.append(f"synchronize(r{a}, r{b})")
            placed += 1
    return "\n".join(out) + "\n"


def _waits_new(net: TimingNetwork) -> dict[tuple[int, str], float]:
    return {(b, r): net.max_wait(b, r) for b in net.order for r in net.participants[b]}


def _waits_old(net: TimingNetwork) -> dict[tuple[int, str], float]:
    out = {}
    for b in net.order:
        for r in net.participants[b]:
            s = net.barpos[b][r]
            out[(b, r)] = reference_max_difference(net, (r, s), (r, s + 1))
    return out


def _report_key(r: Report) -> tuple[str, str, str]:
    return repr(r.diagnostics), r.summary, repr(r.summary_data)


def _timed_verify(plan: Plan, analyze: Callable[..., Any]) -> tuple[Report, float, float]:
    """``verify(plan)`` with ``analyze`` as its timing analysis: the report, its CPU seconds and
    those of the timing analysis inside it."""
    inside = [0.0]

    def timed(*args: Any, **kwargs: Any) -> Any:
        t0 = time.process_time()
        try:
            return analyze(*args, **kwargs)
        finally:
            inside[0] += time.process_time() - t0

    saved = timing_package.analyze_timing
    timing_package.analyze_timing = timed
    try:
        t0 = time.process_time()
        report = verify(plan)
        return report, time.process_time() - t0, inside[0]
    finally:
        timing_package.analyze_timing = saved


def verify_table(sizes: tuple[int, ...], ref_up_to: int) -> None:
    """Full verify and the drift analysis inside it, current against the reference revision."""
    from reference_code import BEFORE_PAIRWISE_OVERLAPS, reference_timing

    reference = reference_timing()
    current = timing_package.analyze_timing
    print(f"reference: {BEFORE_PAIRWISE_OVERLAPS}; CPU seconds (process time)")
    print("barriers  verify_s  drift_s  ref_verify_s  ref_drift_s  ref/new  same")
    for n in sizes:
        plan = compile_source(pairwise_source(8, 200, n), f"pairwise_{n}.py").plan
        assert plan is not None
        new_report, new_s, drift_s = _timed_verify(plan, current)
        ref_v, ref_d, ratio, same = "-", "-", "-", "-"
        if n <= ref_up_to:
            ref_report, ref_s, ref_drift = _timed_verify(plan, reference)
            ref_v, ref_d, ratio = f"{ref_s:.1f}", f"{ref_drift:.1f}", f"{ref_s / new_s:.1f}"
            same = str(_report_key(ref_report) == _report_key(new_report))
        print(f"{n:8d} {new_s:9.1f} {drift_s:8.1f} {ref_v:>13} {ref_d:>12} {ratio:>8} {same:>5}", flush=True)


def main() -> None:
    """Print the table."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--old-up-to", type=int, default=18, help="run the old search up to this many barriers")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--verify", action="store_true", help="time the whole verify against the reference revision")
    ap.add_argument("--ref-up-to", type=int, default=100, help="run the reference up to this many barriers")
    ap.add_argument("--sizes", default="14,50,100", help="barrier counts of --verify")
    args = ap.parse_args()
    if args.verify:
        verify_table(tuple(int(x) for x in args.sizes.split(",")), args.ref_up_to)
        return
    sizes = (14, 25) if args.quick else (14, 18, 21, 25, 50, 100)
    print("barriers  questions  new_s  bounds_s  searched  old_s  old/new  agree")
    for n in sizes:
        res = compile_source(pairwise_source(8, 200, n), f"pairwise_{n}.py")
        net, _ = build_network(res.plan, 0.05)
        net.earliest  # noqa: B018 - the show-time simulations are not what is measured
        t0 = time.process_time()
        new = _waits_new(net)
        t1 = time.process_time()
        graphs = [g for g, _ in net._gap_graphs.values()]
        # The bound tables alone, rebuilt on a fresh network (same drift) to time their share.
        fresh = net.with_drift(net.drift)
        fresh_graphs = []
        for key in list(net._gap_graphs):
            origin = None if key == -1 else key
            start, _ = fresh._origin([(r, 0 if origin is None else fresh.barpos[origin][r] + 1) for r in fresh.robots])
            fresh_graphs.append(fresh._epoch_graph(origin, start)[0])
        tb = time.process_time()
        for g in fresh_graphs:
            _ = g.bounds
        bounds_s = time.process_time() - tb
        searched = sum(g.evaluated for g in graphs)
        old_s, ratio, agree = "-", "-", "-"
        if n <= args.old_up_to:
            t2 = time.process_time()
            old = _waits_old(net)
            dt = time.process_time() - t2
            old_s, ratio = f"{dt:.2f}", f"{dt / (t1 - t0):.0f}"
            agree = str(all(abs(old[k] - new[k]) <= 1e-9 for k in new))
        print(f"{n:8d} {len(new):10d} {t1 - t0:6.2f} {bounds_s:9.2f} {searched:9d} {old_s:>6} {ratio:>8} {agree:>6}")


if __name__ == "__main__":
    main()
