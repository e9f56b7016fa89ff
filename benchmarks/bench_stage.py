"""The conductor on a simulated stage of N robots (default 8): clocks, releases, stops, CPU, messages.

    nice -n 15 python benchmarks/bench_stage.py [--robots 8] [--runs 1]

Everything is real: ``ccr_player.py`` processes on fake sysfs trees moved by the simulator's plant
(``ccr.targets.stage.simulate``), the conductor in its own process (this file with ``--conduct``),
TCP over 127.0.0.1.  All processes run on this machine and read the same ``time.monotonic()``
(CLOCK_MONOTONIC is one clock per machine), so the true clock offset of every player is 0 and the
players' logs can be compared with the conductor's times directly.

Measured:

* clock offset: the conductor's estimate against the truth (0), and the uncertainty it reports
  (half the best round trip): Cristian's bound holds when |error| <= uncertainty;
* release latency: from the last participant's arrival (the player logs ``arrived`` when settled)
  to the participants leaving (the players log ``released``), per barrier; and the spread of the
  departures (how together they leave);
* stop latency after a lost link: the conductor is frozen (SIGSTOP: the link stays open, nothing
  arrives) while every robot drives; time until each robot's motor ``command`` files say ``stop``
  (this process polls them: on a loaded machine its own turn may come late), and until the player
  logs ``held`` (its own clock, the same one: what the player did, whoever watches); and the same
  after the conductor is killed (the kernel closes its sockets);
* conductor CPU per robot (user + system seconds over the show, per robot and show second), with a
  player's own CPU in the same run as the reference;
* messages per second per robot, each way.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from ccr.compile import compile_source  # noqa: E402 -- after the path is set
from ccr.targets.ev3.table import deployable_robots, robot_table  # noqa: E402
from ccr.targets.stage.simulate import SimulatedRobot, SimulatedStage  # noqa: E402

TICK = os.sysconf("SC_CLK_TCK")


def show_source(robots: int) -> str:
    """N robots in a column, each driving east; they meet at three barriers, the odd ones drive farther."""
    lines = ["from ccr import *", f"scene(width=8, depth={robots * 0.6 + 1:.1f})"]
    for i in range(robots):
        lines += [f'r{i} = robot("R{i}", ev3, color({30 * i % 255}, 120, 200))',
                  f"initialPose(r{i}, -3, {0.5 + 0.6 * i:.1f}, east)"]
    for leg in range(3):
        for i in range(robots):
            lines.append(f"move(r{i}, {0.3 + 0.2 * ((i + leg) % 2):.1f})")
        lines.append("synchronize()")
    for i in range(robots):
        lines.append(f"move(r{i}, 0.3)")
    return "\n".join(lines) + "\n"


def cpu_seconds(pid: int) -> float:
    """User + system CPU of process ``pid`` so far (s), from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text(encoding="ascii").rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


def conduct(stage_file: str, plan_file: str, out_file: str) -> int:
    """``--conduct``: run one show with a Conductor in this process; its figures to ``out_file``."""
    from ccr.targets.stage.conductor import Conductor
    from ccr.targets.stage.config import load_stage

    plan = json.loads(Path(plan_file).read_text(encoding="utf-8"))
    tables = {r["name"]: robot_table(plan, r) for r in deployable_robots(plan)}
    conductor = Conductor(plan, tables, load_stage(stage_file), log=lambda line: print(line, file=sys.stderr))
    started: list[float] = []
    conductor.subscribe(lambda e: started.append(time.process_time()) if e.kind == "started" else None)
    result = conductor.run()
    cpu_end = time.process_time()
    doc = {
        "ok": result.ok,
        "reason": result.reason,
        "duration": result.duration,
        "cpu_show": cpu_end - (started[0] if started else cpu_end),
        "worst_gap": result.worst_gap,
        "start_at": conductor.start_at,
        "robots": {n: {"offset": r.offset, "uncertainty": r.uncertainty, "rtt": r.rtt, "in": r.messages_in,
                       "out": r.messages_out} for n, r in result.robots.items()},
        "barriers": [{"latency": b.latency, "last": b.last} for b in result.barriers],
    }
    Path(out_file).write_text(json.dumps(doc), encoding="utf-8")
    return 0 if result.ok else 1


def _log_events(robot: SimulatedRobot) -> list[dict[str, Any]]:
    out = []
    for line in robot.log.read_text(encoding="utf-8").splitlines():
        record = json.loads(line)
        if "event" in record:
            out.append(record)
    return out


def normal_run(plan: dict[str, Any], work: Path) -> dict[str, Any]:
    """One whole show; the conductor's figures, the players' CPU and their arrivals/releases."""
    plan_file = work / "plan.json"
    plan_file.write_text(json.dumps(plan), encoding="utf-8")
    with SimulatedStage(plan, directory=work / "stage") as sim:
        player_cpu0 = {n: cpu_seconds(r.process.pid) for n, r in sim.robots.items() if r.process}
        out = work / "conductor.json"
        proc = subprocess.run([sys.executable, __file__, "--conduct", str(sim.stage_file), str(plan_file), str(out)],
                              timeout=600, check=False, capture_output=True, text=True)
        player_cpu = {n: cpu_seconds(r.process.pid) - player_cpu0[n] for n, r in sim.robots.items() if r.process}
        doc: dict[str, Any] = json.loads(out.read_text(encoding="utf-8"))
        if proc.returncode != 0:
            raise SystemExit(f"the show failed: {doc['reason']}\n{proc.stderr}")
        events = {n: _log_events(r) for n, r in sim.robots.items()}
    doc["player_cpu"] = player_cpu
    releases = []
    for k, bar in enumerate(plan["barriers"]):
        arrived = [e["t"] for n in bar["robots"] for e in events[n] if e["event"] == "arrived" and e["barrier"] == k]
        left = [e["t"] for n in bar["robots"] for e in events[n] if e["event"] == "released" and e["barrier"] == k]
        if len(arrived) == len(left) == len(bar["robots"]):
            releases.append({"latency": max(left) - max(arrived), "spread": max(left) - min(left)})
    doc["releases"] = releases
    return doc


def stop_run(plan: dict[str, Any], work: Path, how: str) -> tuple[list[float], list[float]]:
    """Freeze (``how`` = stop) or kill the conductor while every robot drives; each robot's stop
    latency at the motor files, and by the player's own log (its ``held`` event)."""
    plan_file = work / "plan.json"
    plan_file.write_text(json.dumps(plan), encoding="utf-8")
    with SimulatedStage(plan, directory=work / f"stage-{how}") as sim:
        proc = subprocess.Popen([sys.executable, __file__, "--conduct", str(sim.stage_file), str(plan_file),
                                 str(work / "lost.json")], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            robots = list(sim.robots.values())
            deadline = time.monotonic() + 120
            while not all(_driving(r) for r in robots):
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise SystemExit("the robots never all drove")
                time.sleep(0.005)
            proc.send_signal(signal.SIGSTOP if how == "stop" else signal.SIGKILL)
            lost = time.monotonic()
            stopped: dict[str, float] = {}
            while len(stopped) < len(robots) and time.monotonic() < lost + 10:
                for r in robots:
                    if r.name not in stopped and r.stopped():
                        stopped[r.name] = time.monotonic() - lost
                time.sleep(0.002)
        finally:
            if proc.poll() is None:
                proc.send_signal(signal.SIGCONT)
                proc.kill()
            proc.wait(timeout=10)
    # Read once the players have ended (SIGTERM: they flush their logs, which are buffered files).
    held = [_held_after(r, lost) for r in robots]
    return sorted(stopped.values()), sorted(t for t in held if t is not None)


def _held_after(robot: SimulatedRobot, lost: float) -> float | None:
    """Seconds from ``lost`` to the player's first ``held`` (motors stopped) after it, by its log."""
    for event in _log_events(robot):
        if event["event"] == "held" and float(event["t"]) >= lost:
            return float(event["t"]) - lost
    return None


def _driving(robot: SimulatedRobot) -> bool:
    return all(c == "run-forever" for c in robot.commands()) and max(abs(p) for p in robot.position()) > 30


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robots", type=int, default=8)
    parser.add_argument("--conduct", nargs=3, metavar=("STAGE", "PLAN", "OUT"), help=argparse.SUPPRESS)
    parser.add_argument("--work", type=Path, default=Path("/tmp/ccr-bench-stage"))
    args = parser.parse_args()
    if args.conduct:
        raise SystemExit(conduct(*args.conduct))
    plan = compile_source(show_source(args.robots), "bench_stage.py").plan.to_json()
    args.work.mkdir(parents=True, exist_ok=True)
    load_before = os.getloadavg()[0]
    doc = normal_run(plan, args.work)
    frozen = stop_run(plan, args.work, "stop")
    killed = stop_run(plan, args.work, "kill")
    load_after = os.getloadavg()[0]
    report(args.robots, plan, doc, frozen, killed, (load_before, load_after))


def _ms(values: list[float]) -> str:
    if not values:
        return "-"
    return f"{statistics.median(values) * 1000:.1f} / {max(values) * 1000:.1f}"


def report(n: int, plan: dict[str, Any], doc: dict[str, Any], frozen: tuple[list[float], list[float]],
           killed: tuple[list[float], list[float]], load: tuple[float, float]) -> None:
    """Print the figures as a markdown table (median / worst where there are several)."""
    robots = doc["robots"].values()
    errors = [abs(r["offset"]) for r in robots]
    bounds = [r["uncertainty"] for r in robots]
    within = sum(abs(r["offset"]) <= r["uncertainty"] for r in robots)
    duration = doc["duration"]
    cpu_per_robot = doc["cpu_show"] / duration / n
    player = statistics.median(doc["player_cpu"].values()) / duration
    msgs_in = [r["in"] / duration for r in robots]
    msgs_out = [r["out"] / duration for r in robots]
    print(f"{n} robots, {len(plan['barriers'])} barriers, show {duration:.1f} s (planned {plan['duration']:.1f} s); "
          f"load average {load[0]:.1f} before, {load[1]:.1f} after")
    print("| figure | median / worst |")
    print("|---|--:|")
    print(f"| clock offset error (true offset 0), ms | {_ms(errors)} |")
    print(f"| reported uncertainty (half the best round trip), ms | {_ms(bounds)} |")
    print(f"| robots whose error is within the uncertainty | {within}/{n} |")
    print(f"| release after the last arrival (players' logs), ms | {_ms([r['latency'] for r in doc['releases']])} |")
    print(f"| spread of the departures at a release, ms | {_ms([r['spread'] for r in doc['releases']])} |")
    print(f"| release instant after the last arrival (conductor), ms | "
          f"{_ms([b['latency'] for b in doc['barriers'] if b['latency'] is not None])} |")
    print(f"| stop after the conductor froze (SIGSTOP), at the motor files, ms | {_ms(frozen[0])} |")
    print(f"| the same by the players' logs (held), ms | {_ms(frozen[1])} |")
    print(f"| robots stopped within 0.3 s of the freeze (motor files / logs) | "
          f"{sum(t <= 0.3 for t in frozen[0])}/{n} / {sum(t <= 0.3 for t in frozen[1])}/{len(frozen[1])} |")
    print(f"| stop after the conductor was killed, at the motor files, ms | {_ms(killed[0])} |")
    print(f"| the same by the players' logs (held), ms | {_ms(killed[1])} |")
    print(f"| conductor CPU per robot, % of a core | {cpu_per_robot * 100:.2f} |")
    print(f"| one player's CPU (reference), % of a core | {player * 100:.2f} |")
    print(f"| conductor CPU per robot / a player's CPU | {cpu_per_robot / player:.3f} |")
    print(f"| messages per second per robot, to the conductor / from it | "
          f"{statistics.median(msgs_in):.1f} / {statistics.median(msgs_out):.1f} |")
    print(f"| the conductor's worst loop gap (heartbeat), ms | {doc['worst_gap'] * 1000:.1f} |")


if __name__ == "__main__":
    main()
