"""How far off its marks the real player ends with the gyro fused: the marks test's gyro variant, N times.

Runs the shipped ``ccr_player.py`` on python-ev3dev2 against a fake sysfs tree moved by the
encoder-visible plant with a drifting whole-degree gyro (bias up to 0.3 deg/s, 0.3 deg noise;
``tests/targets/ev3/test_player_sysfs.py``'s ``gyro`` case), and prints per run the worst
position and heading error at a settled stop, the worst error of the player's own heading
estimate there, and whether the loop was starved (late periods).  ``--load N`` runs N busy loops
at nice 19 beside it.  ``--variant encoders`` runs the encoder-only case for comparison.

    nice -n 15 python benchmarks/bench_gyro_marks.py [--runs 20] [--load 2] [--variant gyro]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import statistics
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from ccr.targets.sim.plant import ENCODER_VISIBLE  # noqa: E402
from ccr.targets.sim.sysfs import heading_error, pose_at  # noqa: E402
from tests.targets.ev3.test_player_sysfs import _finish, _start  # noqa: E402
from tests.targets.shows import SHORT, plan_of  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--load", type=int, default=0, help="busy loops (nice 19) beside the runs")
    ap.add_argument("--variant", choices=("gyro", "encoders"), default="gyro")
    args = ap.parse_args()
    if args.variant == "gyro":
        params = replace(ENCODER_VISIBLE, gyro_bias=0.3, gyro_noise=0.3)
        settings = {"Bot": {"gyro_port": "2", "controller": {"gyro_warmup": 6.0}}}
    else:
        params, settings = ENCODER_VISIBLE, None
    busy = [subprocess.Popen(["nice", "-n", "19", sys.executable, "-c", "while True: pass"]) for _ in range(args.load)]
    try:
        plan = plan_of(SHORT)
        segments = plan["robots"][0]["segments"]
        rows = []
        for run in range(args.runs):
            with tempfile.TemporaryDirectory(prefix="ccr-gyro-marks-") as tmp:
                proc, harness, log = _start(plan, Path(tmp), params, settings=settings)
                try:
                    code, _err = _finish(proc, harness, timeout=plan["duration"] * 3 + 30)
                except subprocess.TimeoutExpired:
                    print(f"run {run}: the player did not finish (machine too busy)", flush=True)
                    continue
                records = [json.loads(line) for line in log.read_text().splitlines()]
            periods = sorted(b["t"] - a["t"] for a, b in itertools.pairwise(records))
            late = sum(p > 0.03 for p in periods) / len(periods)
            starved = periods[int(0.95 * len(periods))] > 0.03 or late > 0.01
            pos = head = est = 0.0
            for r in records:
                if r["settled"] is None:
                    continue
                x, y, h = pose_at(harness.trace, r["t"])
                want = segments[r["settled"]]["end_pose"]
                pos = max(pos, math.hypot(x - want["x"], y - want["y"]))
                head = max(head, heading_error(h, want["heading"]))
                est = max(est, heading_error(h, r["pose"][2]))
            rows.append((pos, head, starved))
            print(
                f"run {run}: exit {code}, {'starved' if starved else 'on time'} ({late:.1%} late periods), "
                f"worst stop {pos * 100:.2f} cm {head:.2f} deg, estimate off by {est:.2f} deg",
                flush=True,
            )
        if rows:
            positions, headings = [r[0] for r in rows], [r[1] for r in rows]
            print(
                f"{args.variant}, load {args.load}, {len(rows)} runs ({sum(r[2] for r in rows)} starved): "
                f"position median {statistics.median(positions) * 100:.2f} cm, worst {max(positions) * 100:.2f} cm; "
                f"heading median {statistics.median(headings):.2f} deg, worst {max(headings):.2f} deg"
            )
    finally:
        for b in busy:
            b.kill()
            b.wait()


if __name__ == "__main__":
    main()
