"""How well simulated robots end on their marks: the EV3 player's controller on the stage plant.

For each show and seed, every robot gets a plant with the issue's errors (±2 % wheel diameter,
±3 % track width, 5 % correlated slip, 20 ms latency, 50 ms motor lag, speed noise, a drifting
1°-resolution gyro) and is run five ways:

  open loop        the table's wheel speeds at their planned times, no feedback
  encoders         the player on encoder odometry, nominal calibration
  calibrated       the same after UMBmark in the simulator (3 runs each way per robot)
  + gyro           calibrated, encoders fused with the gyro
  + fixes          calibrated, gyro, and external fixes (10 Hz, 1 cm and 1° noise, 100 ms late)

Figures are over every stopping segment of every robot and seed: median and worst end-pose
error, worst distance from the planned path, and the show time against the plan.  A second table
runs the player where the encoders see the errors (motor lag, one wheel 8 % slow, jitter) and
checks the issue's "done" criteria.  A third measures the player's cost per control period on
this machine: the controller step in process, and python-ev3dev2's reads and writes on a fake
sysfs tree, as fractions of the 20 ms period.

    python benchmarks/bench_fidelity.py [--seeds 20] [--big-seeds 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from ccr.targets.ev3 import player  # noqa: E402
from ccr.targets.ev3.calibrate import solve  # noqa: E402
from ccr.targets.ev3.command import calibration_plans, plan_document  # noqa: E402
from ccr.targets.ev3.table import robot_table  # noqa: E402
from ccr.targets.sim.plant import ENCODER_VISIBLE, STAGE, PlantParams  # noqa: E402
from ccr.targets.sim.run import simulate  # noqa: E402
from ccr.targets.sim.umbmark import measure  # noqa: E402

MODES = ("open loop", "encoders", "calibrated", "+ gyro", "+ fixes")


@dataclass
class Figures:
    """Pooled results of one mode on one show."""

    position: list[float] = field(default_factory=list)
    heading: list[float] = field(default_factory=list)
    path: list[float] = field(default_factory=list)
    show: list[float] = field(default_factory=list)
    ratios: list[float] = field(default_factory=list)
    missed: int = 0

    def add(self, executed: dict[str, Any], plan: dict[str, Any]) -> None:
        for robot in executed["robots"]:
            if robot["simulated"] == "plan":
                continue
            self.path.append(robot["worst_path_error"])
            for seg in robot["segments"]:
                if not seg["stops"]:
                    continue
                if seg["end_error"] is None:
                    self.missed += 1
                    continue
                self.position.append(seg["end_error"]["position"])
                self.heading.append(seg["end_error"]["heading"])
                if seg.get("time_ratio") is not None and seg["kind"] != "wait":
                    self.ratios.append(seg["time_ratio"])
        self.show.append(executed["show_time"] / plan["duration"] - 1.0)


def calibration(plan: dict[str, Any], plant: PlantParams, seed: int, runs: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """UMBmark each deployable robot of ``plan`` in the simulator (its own build for ``seed``)."""
    settings = {}
    for robot in plan["robots"]:
        if robot["type"].get("simulated_only"):
            continue
        named = {}
        for run, doc in runs.items():
            copy = dict(doc)
            # The same robot: the plant's build errors follow the robot's name and the seed.
            copy["robots"] = [dict(doc["robots"][0], name=robot["name"], type=robot["type"])]
            named[run] = copy
        settings[robot["name"]] = solve(named, measure(named, plant, seed, repeats=3))
    return settings


def run_show(plan: dict[str, Any], seeds: int, plant: PlantParams) -> dict[str, Figures]:
    runs = calibration_plans("ev3", 1.0)
    out = {mode: Figures() for mode in MODES}
    for seed in range(seeds):
        settings = calibration(plan, plant, seed, runs)
        out["open loop"].add(simulate(plan, plant, seed=seed, open_loop=True), plan)
        out["encoders"].add(simulate(plan, plant, seed=seed, sensors="encoders"), plan)
        out["calibrated"].add(simulate(plan, plant, seed=seed, sensors="encoders", settings=settings), plan)
        out["+ gyro"].add(simulate(plan, plant, seed=seed, sensors="gyro", settings=settings), plan)
        out["+ fixes"].add(simulate(plan, plant, seed=seed, sensors="fixes", settings=settings), plan)
        print(f"  seed {seed} done", file=sys.stderr, flush=True)
    return out


def table(name: str, figures: dict[str, Figures]) -> str:
    lines = [
        f"\n{name}\n",
        "| mode | stops | end error median | end error worst | heading median | heading worst | worst path error "
        "| show time vs plan (median, worst) | stop time / planned (worst) |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for mode, f in figures.items():
        if not f.position:
            continue
        lines.append(
            f"| {mode} | {len(f.position)}{f' (+{f.missed} missed)' if f.missed else ''} "
            f"| {statistics.median(f.position) * 100:.2f} cm | {max(f.position) * 100:.2f} cm "
            f"| {statistics.median(f.heading):.2f}° | {max(f.heading):.2f}° | {max(f.path) * 100:.1f} cm "
            f"| {statistics.median(f.show) * 100:+.1f} %, {max(f.show, key=abs) * 100:+.1f} % "
            f"| {max(f.ratios):.2f} |"
        )
    return "\n".join(lines)


def done_criteria(plan: dict[str, Any], seeds: int) -> str:
    """The issue's "done when" on errors the encoders see."""
    f = Figures()
    for seed in range(seeds):
        f.add(simulate(plan, ENCODER_VISIBLE, seed=seed, sensors="encoders"), plan)
    return (
        f"encoder-visible errors (motor lag 50 ms, right wheel 8 % slow, 3 ms jitter), {seeds} seeds, "
        f"{len(f.position)} stops: end error worst {max(f.position) * 100:.2f} cm and {max(f.heading):.2f}° "
        f"(goal 1 cm, 1°); worst path error {max(f.path) * 100:.2f} cm (goal 3 cm); stop time / planned "
        f"{min(f.ratios):.2f}-{max(f.ratios):.2f} (goal 0.97-1.3); show time {statistics.median(f.show) * 100:+.1f} % "
        f"(worst {max(f.show) * 100:+.1f} %)"
    )


def player_cost(plan: dict[str, Any]) -> str:
    """Time per control period on this machine: the controller step, and ev3dev2 I/O on a fake tree."""
    from ccr.targets.sim.sysfs import make_tree

    robot = next(r for r in plan["robots"] if not r["type"].get("simulated_only"))
    doc = robot_table(plan, robot)
    doc["hardware"]["gyro_port"] = None
    table_ = player.Table(doc)
    controller = player.Controller(table_)
    controller.filter.with_covariance = True
    steps = 3000
    start = time.perf_counter()
    for k in range(steps):
        controller.step(k * table_.dt, k * 2.0, k * 2.1, float(k % 7))
    step_s = (time.perf_counter() - start) / steps
    with tempfile.TemporaryDirectory(prefix="ccr-sysfs-", dir="/dev/shm" if Path("/dev/shm").is_dir() else None) as tmp:
        make_tree(Path(tmp))
        player.use_sysfs_root(tmp)
        drive = player.Ev3Drive(table_)
        start = time.perf_counter()
        for k in range(steps):
            drive.read()
            drive.command(player.Command(100.0 + k % 50, 120.0 - k % 50))
        io_s = (time.perf_counter() - start) / steps
        drive.stop()
    period = table_.dt
    return (
        f"player cost per period on this machine: controller step {step_s * 1e3:.3f} ms "
        f"({step_s / period * 100:.1f} % of 20 ms), python-ev3dev2 reads and writes on a fake tree "
        f"{io_s * 1e3:.3f} ms ({io_s / period * 100:.1f} %); total {(step_s + io_s) / period * 100:.1f} %"
    )


def agreement(seeds: int) -> str:
    """The simulator's show time against the real player process on python-ev3dev2 (fake sysfs).

    The UMBmark clockwise square (about 20 s, eight stops) on the encoder-visible plant: once in
    process, once as ``ccr_player.py`` in its own process against a fake device tree that the same
    plant (same build, its own noise) moves in real time.
    """
    import json
    import subprocess

    from ccr.targets.ev3.table import export_tables
    from ccr.targets.sim.plant import Plant
    from ccr.targets.sim.sysfs import SysfsPlant, make_tree, pose_at

    plan = calibration_plans("ev3", 1.0)["cw"]
    robot = plan["robots"][0]
    rows = []
    for seed in range(seeds):
        sim = simulate(plan, ENCODER_VISIBLE, seed=seed)
        sim_errors = [s["end_error"]["position"] for s in sim["robots"][0]["segments"] if s["stops"]]
        with tempfile.TemporaryDirectory(prefix="ccr-agree-") as tmp_name:
            tmp = Path(tmp_name)
            export_tables(plan, tmp / "ev3")
            folders = make_tree(tmp / "sys")
            pose = (robot["initial_pose"]["x"], robot["initial_pose"]["y"], robot["initial_pose"]["heading"])
            body = Plant(ENCODER_VISIBLE, robot["type"]["wheel_diameter"], robot["type"]["track_width"], pose,
                         f"{seed}:{robot['name']}", noise_seed=1)
            harness = SysfsPlant(body, folders)
            harness.start()
            log = tmp / "log.jsonl"
            subprocess.run(
                [sys.executable, str(tmp / "ev3" / "ccr_player.py"), str(tmp / "ev3" / "Bot.json"), "--sysfs",
                 str(tmp / "sys"), "--log", str(log)], check=True, timeout=plan["duration"] * 3 + 30,
                capture_output=True,
            )
            harness.stop()
            records = [json.loads(line) for line in log.read_text().splitlines()]
        t0 = records[0]["t"]
        real_errors = []
        segments = robot["segments"]
        for rec in records:
            if rec["settled"] is not None:
                x, y, _h = pose_at(harness.trace, rec["t"])
                want = segments[rec["settled"]]["end_pose"]
                real_errors.append(((x - want["x"]) ** 2 + (y - want["y"]) ** 2) ** 0.5)
        real_show = records[-1]["t"] - t0
        rows.append(
            f"| {seed} | {plan['duration']:.2f} s | {sim['show_time']:.2f} s | {real_show:.2f} s "
            f"| {(real_show / sim['show_time'] - 1) * 100:+.1f} % | {max(sim_errors) * 100:.2f} cm "
            f"| {max(real_errors) * 100:.2f} cm |"
        )
    return "\n".join(
        [
            "\nsimulator against the real player (UMBmark cw square, encoder-visible plant)\n",
            "| seed | planned | simulated | real player | real vs simulated | worst stop, sim | worst stop, real |",
            "| ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
            *rows,
        ]
    )


def crop(plan: dict[str, Any], until: float) -> dict[str, Any]:
    """The opening of ``plan``: up to its last barrier of every robot released by ``until``.

    The generated 8 x 200 show lasts about 15 minutes; simulating it whole five ways per seed
    takes hours on a shared machine, so the benchmark plays its opening.  It ends at a barrier,
    where every robot stands still, so no robot is cut off in mid-move.
    """
    everyone = len(plan["robots"])
    ends = [b["t"] for b in plan["barriers"] if b["t"] <= until and len(b["robots"]) == everyone]
    until = max(ends, default=until)
    out = dict(plan)
    robots = []
    for robot in plan["robots"]:
        segments = [s for s in robot["segments"] if s["t_end"] <= until]
        n = int(until / plan["dt"]) + 1
        samples = {k: v[:n] for k, v in robot["samples"].items()}
        robots.append(dict(robot, segments=segments, samples=samples))
    out["robots"] = robots
    out["barriers"] = [b for b in plan["barriers"] if b["t"] <= until]
    out["duration"] = min(plan["duration"], until)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=20, help="seeds for examples/three_robots.py")
    ap.add_argument("--big-seeds", type=int, default=3, help="seeds for the generated 8 x 200 show (0 to skip)")
    ap.add_argument("--big-plan", metavar="FILE", help="plan.json of the generated show (else compiled here)")
    ap.add_argument("--agreement", type=int, default=3, metavar="N", help="seeds of sim vs real player (0 skips)")
    ap.add_argument(
        "--big-crop", type=float, default=190.0, metavar="S", help="play the generated show to its last barrier by S s"
    )
    args = ap.parse_args()

    three = plan_document(ROOT / "examples" / "three_robots.py")
    print(player_cost(three))
    if args.agreement:
        print(agreement(args.agreement))
    if args.seeds:
        print(done_criteria(three, args.seeds))
        print(table(f"examples/three_robots.py, stage plant, {args.seeds} seeds", run_show(three, args.seeds, STAGE)))
    if args.big_seeds:
        if args.big_plan:
            big = plan_document(args.big_plan)
        else:
            from bench_compile import generate_show

            text, _finals = generate_show(8, 200, 1)
            with tempfile.TemporaryDirectory(prefix="ccr-bench-") as tmp:
                show = Path(tmp) / "generated_show.py"
                show.write_text(text, encoding="utf-8")
                big = plan_document(show)
        big = crop(big, args.big_crop)
        print(done_criteria(big, args.big_seeds))
        name = f"generated 8 x 200 show, its first {big['duration']:.0f} s, stage plant, {args.big_seeds} seeds"
        print(table(name, run_show(big, args.big_seeds, STAGE)))


if __name__ == "__main__":
    main()
