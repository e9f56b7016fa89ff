"""``ccr run``: play a show on stage (the conductor), make a show key, or run a simulated stage.

    ccr run PLAN_OR_SCRIPT --stage STAGE.toml [--wait-for-go] [--from-barrier K]
    ccr run --simulate PLAN_OR_SCRIPT [--stage STAGE.toml] [--plant PRESET] [--seed N]
    ccr run --new-key FILE

Exit codes (``ccr.cli``'s): 0 the show played to its end; 1 the show did not end as planned (a robot
was lost, or show control stopped it): like a verification that found errors, the command worked
and the result is a failure; 2 bad input: the stage file, the key, the script, a robot that cannot
be reached or refuses the key; 3 internal error; 130 Ctrl-C (every robot was sent a stop first).

``--simulate`` without a stage file declares a robot lost after 1 s of silence instead of the
protocol's 0.3 s (``simulate.SIMULATED_SILENCE``: the players share one computer with everything
else on it); with a stage file, its ``[safety] silence`` counts (0.3 s unless it says otherwise).
"""

from __future__ import annotations

import argparse
import signal
import sys
from dataclasses import dataclass, replace
from typing import Any, TextIO

from ccr.cli import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_OK, EXIT_VERIFY_FAILED
from ccr.diagnostics import CCRError, one_line
from ccr.targets.stage.events import StageEvent

#: A show that did not end as planned (a robot lost, a stop): the command worked, the show failed.
EXIT_SHOW_FAILED = EXIT_VERIFY_FAILED


def add_parser(subparsers: Any) -> None:
    """Register ``ccr run``."""
    run_parser = subparsers.add_parser(
        "run",
        help="play a show on the robots (the conductor); --simulate for a simulated stage",
        description="Connect to every robot's ccr_player.py, synchronise the clocks, load the tables, start "
        "them together, release each barrier when its last robot has arrived, and stop everyone safely "
        "when something goes wrong. Exit 0: the show ended; 1: a robot was lost or the show was stopped; "
        "2: bad stage file, key or script, or a robot that cannot be reached; 130: Ctrl-C.",
    )
    run_parser.add_argument("plan", nargs="?", metavar="PLAN_OR_SCRIPT", help="a show script or a plan.json")
    run_parser.add_argument("--stage", metavar="STAGE.toml", help="the stage file: key, robots, OSC, safety")
    run_parser.add_argument("--wait-for-go", action="store_true", help="start on show control's go (OSC)")
    run_parser.add_argument(
        "--from-barrier", type=int, metavar="K", help="rehearse from barrier K (each robot first drives to its pose)"
    )
    run_parser.add_argument(
        "--simulate",
        action="store_true",
        help="run a simulated stage on this computer: one real player per robot on 127.0.0.1",
    )
    run_parser.add_argument(
        "--plant", default="ideal", metavar="PRESET",
        help="with --simulate: plant preset (stage, encoder-visible, ideal) or JSON file (default: ideal)",
    )
    run_parser.add_argument("--seed", type=int, default=0, metavar="N", help="with --simulate: the plants' seed")
    run_parser.add_argument("--robots", metavar="FILE", help="robot settings as for `ccr ev3 export --robots`")
    run_parser.add_argument(
        "--new-key", metavar="FILE", help="write a new random show key to FILE (mode 0600) and exit"
    )
    run_parser.set_defaults(run=run)


def _bad(message: str) -> int:
    print(f"ccr: error: {one_line(message)}", file=sys.stderr)
    return EXIT_BAD_INPUT


def run(args: argparse.Namespace) -> int:
    """The ``ccr run`` command; the exit code."""
    from ccr.targets.stage.config import StageFileError, new_key

    if args.new_key:
        if args.plan or args.stage or args.simulate:
            return _bad("--new-key makes a key and does nothing else; run it on its own")
        try:
            path = new_key(args.new_key)
        except StageFileError as exc:
            return _bad(str(exc))
        print(f"wrote a new show key to {path} (mode 0600); copy it to every robot and name it in the stage file")
        return EXIT_OK
    if not args.plan:
        return _bad("give the show: ccr run PLAN_OR_SCRIPT --stage STAGE.toml (or --simulate, or --new-key FILE)")
    if not args.simulate and not args.stage:
        return _bad("give the stage file with --stage STAGE.toml, or run a simulated stage with --simulate")
    # A SIGTERM (a service manager, `kill`) stops the robots as Ctrl-C does, before the exit.
    previous = signal.signal(signal.SIGTERM, _interrupt)
    try:
        return _run_show(args)
    finally:
        signal.signal(signal.SIGTERM, previous)


def _run_show(args: argparse.Namespace) -> int:
    from ccr.targets.ev3.command import plan_document
    from ccr.targets.ev3.table import TableError, deployable_robots, robot_settings, robot_table
    from ccr.targets.stage.config import StageFileError, load_stage

    try:
        stage = load_stage(args.stage, read_key_file=not args.simulate) if args.stage else None
        settings = robot_settings(args.robots)
        plan = plan_document(args.plan)
    except (StageFileError, TableError) as exc:
        return _bad(str(exc))
    except CCRError as exc:
        for diag in exc.diagnostics:
            print(diag.format(), file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.wait_for_go and (stage is None or stage.osc is None):
        return _bad("--wait-for-go waits for an OSC go: add an [osc] listen address to the stage file")
    tables = {r["name"]: robot_table(plan, r, settings) for r in deployable_robots(plan)}
    if not tables:
        return _bad(f"{args.plan} has no robot to put on stage (only simulated performers)")
    if not args.simulate:
        assert stage is not None
        return _conduct(plan, tables, stage, args)
    return _simulate(plan, tables, stage, args)


def _simulate(plan: dict[str, Any], tables: dict[str, dict[str, Any]], stage: Any, args: argparse.Namespace) -> int:
    from ccr.targets.sim.plant import load_plant
    from ccr.targets.stage.config import load_stage
    from ccr.targets.stage.simulate import SimulatedStage, SimulationError

    try:
        plant = load_plant(args.plant)
    except ValueError as exc:
        return _bad(str(exc))
    policy = stage.lost_robot if stage is not None else "stop-all"
    try:
        with SimulatedStage(plan, plant=plant, seed=args.seed, lost_robot=policy) as sim:
            print(f"simulated stage: {len(sim.robots)} player{'s' if len(sim.robots) != 1 else ''} on 127.0.0.1 "
                  f"({', '.join(f'{n} :{r.port}' for n, r in sim.robots.items())})")
            simulated = load_stage(sim.stage_file)
            if stage is not None:  # the user's show control and safety, the simulated robots and key
                simulated = replace(stage, key=simulated.key, key_path=simulated.key_path, robots=simulated.robots)
            return _conduct(plan, tables, simulated, args)
    except SimulationError as exc:
        return _bad(str(exc))


def _conduct(plan: dict[str, Any], tables: dict[str, dict[str, Any]], stage: Any, args: argparse.Namespace) -> int:
    from ccr.targets.stage.observers import start_show_control

    # One OSC server for the whole run (probe, drive, show, and again after a from-barrier cue):
    # a cue sent between two of them is kept for the next, never lost on a closed port.
    try:
        control = start_show_control(stage, len(plan["barriers"]))
    except ValueError as exc:
        return _bad(str(exc))
    try:
        return _conduct_runs(plan, tables, stage, args, control.cues)
    finally:
        control.close()


@dataclass(frozen=True)
class _Replan:
    """Show control asked for a rehearsal from barrier ``index`` while the robots were asked where
    they stand or driven to another barrier: they are stopped; drive them there instead."""

    index: int


def _conduct_runs(
    plan: dict[str, Any], tables: dict[str, dict[str, Any]], stage: Any, args: argparse.Namespace, cues: Any
) -> int:
    from ccr.targets.stage.conductor import Conductor
    from ccr.targets.stage.observers import attach_observers, write_recording
    from ccr.targets.stage.record import Recorder

    from_barrier, wait_for_go = args.from_barrier, args.wait_for_go
    recorder: Recorder | None = None
    while True:
        if recorder is None and stage.live.record is not None:
            # One recording per show: the drives to its barrier (if any), then the show.
            recorder = Recorder(plan, stage.live.record)
        if from_barrier is not None:
            drove = _drive_to_barrier(plan, tables, stage, from_barrier, args.robots, cues, recorder)
            if isinstance(drove, _Replan):
                print(f"show control: rehearse from barrier {drove.index} instead of {from_barrier}", flush=True)
                from_barrier, wait_for_go = drove.index, True
                continue
            if drove is not None:
                if recorder is not None:
                    write_recording(recorder)
                return drove
        try:
            conductor = Conductor(plan, tables, stage, wait_for_go=wait_for_go, from_barrier=from_barrier)
            # Show control (OSC in and out), the live view and the recording, as the stage file asks.
            observers = attach_observers(conductor, stage, plan, cues=cues, recorder=recorder)
        except ValueError as exc:
            return _bad(str(exc))
        recorder = None  # the observers write it at the show's end
        console = Console(sys.stdout)
        conductor.subscribe(console)
        if wait_for_go:
            print("waiting for the OSC go once every robot is ready", file=sys.stderr, flush=True)
        try:
            result = conductor.run()
        finally:
            observers.close()
        if result.outcome != "rehearse":
            break
        # Show control asked for a rehearsal from a barrier: drive there, then wait for its go.
        print(f"show control: rehearse from barrier {result.rehearse_from}", flush=True)
        from_barrier, wait_for_go = result.rehearse_from, True
    return _exit_code(result, plan)


def _exit_code(result: Any, plan: dict[str, Any]) -> int:
    """Print the show's summary and end; the exit code of its outcome."""
    from ccr.targets.stage.conductor import lateness_summary

    for line in lateness_summary(result):
        print(one_line(line))
    if result.outcome == "ended":
        print(f"the show has ended after {result.duration or 0.0:.2f} s (planned {float(plan['duration']):.2f} s)")
        return EXIT_OK
    if result.outcome == "interrupted":
        print(f"ccr: {one_line(result.reason)}", file=sys.stderr)
        return EXIT_INTERRUPTED
    if result.outcome == "setup-failed":
        return _bad(result.reason)
    print(f"ccr: the show did not end: {one_line(result.reason)}", file=sys.stderr)
    return EXIT_SHOW_FAILED


def _interrupt(signum: int, frame: object) -> None:
    del signum, frame
    raise KeyboardInterrupt


def _drive_to_barrier(
    plan: dict[str, Any],
    tables: dict[str, dict[str, Any]],
    stage: Any,
    index: int,
    robots: str | None,
    cues: Any = None,
    recorder: Any = None,
) -> int | _Replan | None:
    """``--from-barrier K``: ask every robot where it stands, drive each to its barrier-K pose along
    a verified path, and return None when they are all there (else the exit code, after a line,
    or :class:`_Replan` when show control asked for another barrier meanwhile).

    ``cues`` (the run's :class:`~ccr.targets.stage.observers.CueRouter`) cues the probe and the
    drive; ``recorder`` (the show's :class:`~ccr.targets.stage.record.Recorder`) logs the drive.
    """
    from ccr.targets.ev3.table import robot_settings
    from ccr.targets.stage.conductor import Conductor
    from ccr.targets.stage.observers import attach_observers
    from ccr.targets.stage.rehearsal import RehearsalError

    try:
        # Checked before anything moves: a barrier every robot takes part in.
        Conductor(plan, tables, stage, from_barrier=index)
    except ValueError as exc:
        return _bad(str(exc))
    poses = _current_poses(plan, tables, stage, cues)
    if isinstance(poses, (_Replan, int)):
        return poses
    if isinstance(poses, str):
        return _bad(poses)
    try:
        drive, drive_tables = rehearsal_tables(plan, index, poses, robot_settings(robots))
    except RehearsalError as exc:
        print(f"ccr: rehearsal refused: {one_line(str(exc))}", file=sys.stderr)
        return EXIT_SHOW_FAILED
    how = "all at once" if drive.order is None else "one at a time: " + ", ".join(drive.order)
    print(f"rehearsal: {', '.join(drive.driven) or 'nobody'} to barrier {index} ({how}), "
          f"{drive.duration:.2f} s, verified", flush=True)
    if not drive.driven:
        return None
    # A from-barrier cue during the drive names one of the show's barriers, not the drive's own.
    conductor = Conductor(drive.plan.to_json(), drive_tables, stage, cue_barriers=len(plan["barriers"]))
    # Show control works during the drive too (a stop must stop it); the recording is the show's,
    # which logs the drive's events as its own lines.
    observers = attach_observers(conductor, replace(stage, live=replace(stage.live, record=None)),
                                 drive.plan.to_json(), cues=cues, phase="drive")
    if recorder is not None:
        conductor.subscribe(recorder.rehearsal(index))
    console = Console(sys.stdout)
    # The drive's own barrier is not one of the show's: only what stops it is printed.
    conductor.subscribe(lambda e: console(e) if e.kind in ("lost", "stopped", "estop") else None)
    try:
        result = conductor.run()
    finally:
        observers.close()
    if result.outcome == "rehearse" and result.rehearse_from is not None:
        # Every robot was stopped (decelerating at its limits, holding): plan again from where
        # each one stands now, as for any rehearsal; the drive was verified only to barrier K.
        return _Replan(result.rehearse_from)
    if result.outcome != "ended":
        print(f"ccr: the drive to barrier {index} did not end: {one_line(result.reason)}", file=sys.stderr)
        return EXIT_INTERRUPTED if result.outcome == "interrupted" else EXIT_SHOW_FAILED
    print(f"rehearsal: every robot at barrier {index}; the show plays on from there", flush=True)
    return None


#: How long (s) ``--from-barrier`` waits for every robot to say where it stands.
POSE_TIMEOUT = 90.0


def _current_poses(
    plan: dict[str, Any], tables: dict[str, dict[str, Any]], stage: Any, cues: Any = None
) -> dict[str, tuple[float, float, float]] | str | int | _Replan:
    """Every robot's pose as its player reports it, or a sentence when a robot cannot be reached
    (with ``cues``: :class:`_Replan` for a from-barrier cue meanwhile, an exit code for a stop).

    The players are asked without being given a table (loading one resets a player's estimate to
    the table's start); a player that holds no table yet was just started, on its initial mark.
    """
    import threading

    from ccr.targets.stage.conductor import Conductor

    poses: dict[str, tuple[float, float, float]] = {}
    probe = Conductor(plan, tables, stage, wait_for_go=True, load_tables=False)
    heard: set[str] = set()
    asked_to_stop = threading.Event()  # we stop the probe ourselves: all heard, or out of time

    def listen(event: StageEvent) -> None:
        if event.kind != "progress" or event.robot is None or event.robot in heard:
            return
        d = event.data
        if all(isinstance(d.get(k), (int, float)) for k in ("x", "y", "heading")):
            poses[event.robot] = (float(d["x"]), float(d["y"]), float(d["heading"]))
        else:
            pose = tables[event.robot]["initial_pose"]
            poses[event.robot] = (float(pose["x"]), float(pose["y"]), float(pose["heading"]))
        heard.add(event.robot)
        if len(heard) == len(tables):
            asked_to_stop.set()
            probe.stop()

    def out_of_time() -> None:
        asked_to_stop.set()
        probe.stop()

    probe.subscribe(listen)
    if cues is not None:
        cues.attach(probe, "probe")
    timer = threading.Timer(POSE_TIMEOUT, out_of_time)
    timer.daemon = True
    timer.start()
    try:
        result = probe.run()
    finally:
        timer.cancel()
        if cues is not None:
            cues.detach(probe)
    outcome = _probe_outcome(result, asked_to_stop.is_set())
    if outcome is not None:
        return outcome
    missing = sorted(set(tables) - heard)
    if missing:
        return f"{', '.join(missing)} did not report where it stands within {POSE_TIMEOUT:g} s"
    return poses


def _probe_outcome(result: Any, stopped_by_us: bool) -> str | int | _Replan | None:
    """What ends a rehearsal before its drive: a failed setup, a cue of show control; else None."""
    if result.outcome == "setup-failed":
        return str(result.reason)
    if result.outcome == "rehearse" and result.rehearse_from is not None:
        return _Replan(result.rehearse_from)
    if result.outcome in ("stopped", "interrupted") and not stopped_by_us:
        print(f"ccr: the rehearsal did not start: {one_line(result.reason)}", file=sys.stderr)
        return EXIT_INTERRUPTED if result.outcome == "interrupted" else EXIT_SHOW_FAILED
    return None


def rehearsal_tables(
    plan: dict[str, Any],
    index: int,
    poses: dict[str, tuple[float, float, float]],
    settings: dict[str, dict[str, Any]] | None = None,
) -> tuple[Any, dict[str, dict[str, Any]]]:
    """The verified drive to barrier ``index`` and a table per robot to play it (``--from-barrier``).

    ``plan`` is the plan.json document, ``poses`` every deployed robot's current ``(x, y,
    heading)`` (its player's latest report). Returns the :class:`~ccr.targets.stage.rehearsal.
    Rehearsal` and the drive's tables; after the drive the show plays on from barrier ``index``
    (the players' ``start`` with ``from_barrier``). Raises ``RehearsalError`` (a ``ValueError``)
    saying why when no safe path exists. This is the driver's side of rehearsal.py: only a
    command module may call the compiler.
    """
    from ccr.compile import compile_script
    from ccr.ir import Pose, Script
    from ccr.schedule import Plan, plan_from_json
    from ccr.targets.ev3.table import deployable_robots, robot_table
    from ccr.targets.stage.rehearsal import plan_rehearsal

    def compile_drive(script: Script) -> Plan:
        return compile_script(script).plan

    current = {name: Pose(float(x), float(y), float(h)) for name, (x, y, h) in poses.items()}
    drive = plan_rehearsal(plan_from_json(plan), index, current, compile_drive)
    doc = drive.plan.to_json()
    return drive, {r["name"]: robot_table(doc, r, settings) for r in deployable_robots(doc)}


class Console:
    """Prints what happens on stage, one line per event (progress is left to the live view)."""

    def __init__(self, out: TextIO) -> None:
        self.out = out

    def __call__(self, event: StageEvent) -> None:
        """Print ``event`` if it is one a technician follows."""
        line = self.line(event)
        if line is not None:
            print(one_line(line), file=self.out, flush=True)

    @staticmethod
    def line(event: StageEvent) -> str | None:
        """The console line of ``event``, or None for the ones not printed."""
        t = "" if event.t is None else f"{event.t:8.2f} s  "
        d = event.data
        who = event.robot or ""
        if event.kind == "connected":
            return f"{who}: connected ({d.get('address')})"
        if event.kind == "synchronised":
            return (f"{who}: clock offset {d['offset'] * 1000:+.3f} ms "
                    f"± {d['uncertainty'] * 1000:.3f} ms")
        if event.kind == "loaded":
            return f"{who}: table {str(d['sha256'])[:12]} {'sent' if d['sent'] else 'already there'}"
        if event.kind == "started":
            lead = float(d.get("lead", -(event.t or 0.0)))
            where = "" if d.get("from_barrier") is None else f" from barrier {d['from_barrier']}"
            return f"every robot ready: the show starts{where} in {lead:.2f} s, all at once"
        if event.kind == "arrived":
            return f"{t}{who} arrived at barrier {event.barrier} ({d.get('lateness', 0.0):+.2f} s)"
        if event.kind == "released":
            waited = ", ".join(f"{n} {w:.2f} s" for n, w in sorted(d["waited"].items()))
            return (f"{t}barrier {event.barrier} released {d['latency'] * 1000:.0f} ms after the last arrival "
                    f"({', '.join(d['last'])}); waited: {waited}")
        if event.kind == "lost":
            return f"{t}LOST {who}: {d.get('reason')}"
        if event.kind in ("stopped", "estop"):
            return f"{t}{'emergency stop' if event.kind == 'estop' else 'stop'} sent to every robot: {d.get('reason')}"
        return None
