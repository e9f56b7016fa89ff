"""Running long scripts, writing and reading plan.json, and peak memory: this tree against another.

    python benchmarks/bench_plan_io.py --reference /work/main [--sparse 8x200 8x800] [--cache DIR]
    python benchmarks/bench_plan_io.py --reference /work/main --memory [sparse:8x200 short:8x3200 ...]

Every figure is measured twice in the same run, once with this tree's ``ccr`` and once with the
reference tree's (``--reference``, for example the main checkout before a change), each in a
fresh child process (``PYTHONPATH`` set to the tree) so that peak memory (``ru_maxrss``) belongs
to one measurement only.  Times are CPU seconds of the child (best of ``--repeat``), which a
loaded machine disturbs less than wall time.

* ``frontend``: ``run_script`` of a flat script of n lines alternating ``move`` and
  ``moveBacking`` (one robot), n = 1,600 / 6,400 / 25,600;
* ``compile``: a sparse show of ``bench_compile.generate_show`` (seed 1) compiled with a warm fit
  cache (``--cache DIR/RxN``, filled by a first compile when missing), then its plan written:
  seconds of the schedule stage and of writing plan.json (the reference's ``json.dumps`` of
  ``to_json()`` and ``write_atomic``; this tree's ``Plan.write``), and the peak memory of the whole
  child;
* ``load``: ``load_plan`` of that plan.json in a fresh child: seconds and peak memory.

The plan files of both trees are compared byte for byte.

``--memory`` measures the commands instead: ``ccr compile SHOW --out DIR -q --jobs 1`` and then
``ccr verify DIR/plan.json -q --jobs 1``, each run by ``ccr.cli.main`` in a fresh child, which
reports its own peak (the ``ccr`` process, ``VmHWM``), its worker's
(``RUSAGE_CHILDREN``) and the CPU seconds of both.  Shows are ``sparse:RxN``
(``generate_show(R, N, 1)``) or ``short:RxN`` (:func:`short_show`: R robots x N short moves, for
sizes whose sparse show would last past the four-hour limit; ``short:8x12000`` is the issue's
100k-instruction script: 96,000 moves and 600 barriers, as the script limit counts 100,000
records).  Each tree compiles each show once before the measured compile, so both read a warm fit
and profile cache (the folder's ``.ccr-cache``, keyed by each tree's own sources).  Reports and
plans of both trees are compared byte for byte.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_compile import generate_show  # noqa: E402

_FRONTEND = """
import json, resource, sys, time
import ccr
assert ccr.__file__.startswith(sys.argv[3]), (ccr.__file__, sys.argv[3])
from ccr.frontend.runner import run_script
best = min(
    (lambda t0: (run_script(sys.argv[1]), time.process_time() - t0)[1])(time.process_time())
    for _ in range(int(sys.argv[2]))
)
print(json.dumps({"seconds": best}))
"""

_COMPILE = """
import json, resource, sys, time
from pathlib import Path
from ccr.frontend.runner import run_script
from ccr.optimize import PathCache, optimize
from ccr.schedule import Plan, schedule
from ccr.timeline import lower
script = run_script(sys.argv[1])
timeline = lower(script)
motions = optimize(timeline, cache=PathCache(Path(sys.argv[2])))
t0 = time.process_time()
plan = schedule(timeline, motions.by_robot)
t1 = time.process_time()
if hasattr(Plan, "write"):
    plan.write(sys.argv[3])
else:
    from ccr.fileio import write_atomic
    write_atomic(sys.argv[3], plan.dumps())
t2 = time.process_time()
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({"schedule": t1 - t0, "write": t2 - t1, "peak_mb": peak}))
"""

_LOAD = """
import json, resource, sys, time
from ccr.schedule import load_plan
t0 = time.process_time()
load_plan(sys.argv[1])
t1 = time.process_time()
print(json.dumps({"seconds": t1 - t0, "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def run_child(tree: Path, code: str, *args: str) -> dict[str, float]:
    """Run ``code`` with ``tree``'s ``ccr`` in a fresh interpreter; its JSON line of figures.

    The child runs in a neutral folder: ``python -c`` puts the working directory first on the
    import path, where a checkout would shadow ``PYTHONPATH``.
    """
    env = {**os.environ, "PYTHONPATH": str(tree)}
    with tempfile.TemporaryDirectory(prefix="ccr-bench-cwd-") as cwd:
        out = subprocess.run(
            [sys.executable, "-c", code, *args], env=env, cwd=cwd, check=True, capture_output=True, text=True
        ).stdout
    figures: dict[str, float] = json.loads(out.strip().splitlines()[-1])
    return figures


def flat_script(n: int) -> str:
    """One robot, n instructions, one a line (short moves keep the show under four hours)."""
    moves = "\n".join("move(r, 0.01)" if i % 2 == 0 else "moveBacking(r, 0.01)" for i in range(n))
    return (
        "from ccr import *\nscene(width=10, depth=5)\nr = robot('R', color(1, 2, 3))\n"
        f"initialPose(r, 0, 1, north)\n{moves}\n"
    )


_COMMAND = """
import json, resource, sys
import ccr
assert ccr.__file__.startswith(sys.argv[1]), (ccr.__file__, sys.argv[1])
from ccr.cli import main
code = main(sys.argv[2:])
me = resource.getrusage(resource.RUSAGE_SELF)
worker = resource.getrusage(resource.RUSAGE_CHILDREN)
cpu = me.ru_utime + me.ru_stime + worker.ru_utime + worker.ru_stime
# This process's own high-water mark: ru_maxrss of RUSAGE_SELF would carry the benchmark's over
# the exec that started this interpreter.
hwm = next(int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmHWM:"))
print(json.dumps({"code": code, "parent_mb": hwm / 1024, "worker_mb": worker.ru_maxrss / 1024, "cpu": cpu}))
"""


def short_show(robots: int, per_robot: int) -> str:
    """``robots`` robots in lanes 1 m apart across the stage, each ``per_robot`` moves of 1 cm alternating
    forwards and backwards, a full barrier every 20 instructions (as ``generate_show``)."""
    lines = ["from ccr import *", f"scene(width={robots + 1}, depth=5)"]
    for i in range(robots):
        lines += [
            f"r{i} = robot('R{i}', color({40 + 25 * i % 200}, 100, 120))",
            f"initialPose(r{i}, {i + 1 - (robots + 1) / 2:g}, 2.5, north)",  # the stage is centred on x = 0
        ]
    for k in range(per_robot):
        kind = "move" if k % 2 == 0 else "moveBacking"
        lines += [f"{kind}(r{i}, 0.01)" for i in range(robots)]
        if k % 20 == 19:
            lines.append("synchronize()")
    return "\n".join(lines) + "\n"


def show_text(spec: str) -> str:
    """The script of a ``--memory`` show: ``sparse:RxN`` or ``short:RxN``."""
    kind, size = spec.split(":")
    robots, instructions = (int(v) for v in size.split("x"))
    return generate_show(robots, instructions, 1)[0] if kind == "sparse" else short_show(robots, instructions)


def measure_memory(trees: dict[str, Path], shows: list[str], work: Path) -> None:
    """Peak memory and CPU seconds of ``ccr compile`` and ``ccr verify`` per show and tree."""
    print("ccr compile / ccr verify (--jobs 1, warm fit cache): peak MB of the ccr process and of its worker, CPU s")
    heads = ("show", "MB file", "tree", "compile MB", "worker MB", "CPU s", "verify MB", "worker MB", "CPU s")
    widths = (14, 8, 10, 10, 10, 7, 10, 10, 7)
    print(" ".join(f"{h:>{w}}" for h, w in zip(heads, widths, strict=True)))
    for spec in shows:
        script = work / f"{spec.replace(':', '_')}.py"
        script.write_text(show_text(spec), encoding="utf-8")
        out = work / f"out_{spec.replace(':', '_')}"
        results = []
        for name, tree in trees.items():
            # Warm-up: the fit and profile caches are keyed by each tree's own sources.
            run_child(tree, _COMMAND, str(tree), "compile", str(script), "--out", str(out), "-q", "--jobs", "1")
            c = run_child(tree, _COMMAND, str(tree), "compile", str(script), "--out", str(out), "-q", "--jobs", "1")
            size_mb = (out / "plan.json").stat().st_size / 1e6
            plan = hashlib.sha256((out / "plan.json").read_bytes()).hexdigest()  # not kept: see _COMMAND
            report = out / f"report_{name.replace(' ', '_')}.json"
            v = run_child(
                tree,
                _COMMAND,
                str(tree),
                "verify",
                str(out / "plan.json"),
                "-q",
                "--jobs",
                "1",
                "--report",
                str(report),
            )
            results.append((plan, hashlib.sha256(report.read_bytes()).hexdigest()))
            print(
                f"{spec:>14} {size_mb:>8.1f} {name:>10} {c['parent_mb']:>10.0f} {c['worker_mb']:>10.0f} "
                f"{c['cpu']:>7.1f} {v['parent_mb']:>10.0f} {v['worker_mb']:>10.0f} {v['cpu']:>7.1f}"
                + ("" if c["code"] == 0 and v["code"] in (0, 1) else f"  exit {c['code']}/{v['code']}")
            )
        print(
            f"{'':>14} plan.json identical: {results[0][0] == results[1][0]}, report identical: "
            f"{results[0][1] == results[1][1]}"
        )


def main() -> None:
    """Measure and print the tables."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reference", type=Path, required=True, help="the other tree (its ccr/ is compared)")
    ap.add_argument("--sparse", nargs="*", default=["8x200", "8x800"], help="sparse shows ROBOTSxINSTRUCTIONS")
    ap.add_argument("--lines", nargs="*", type=int, default=[1600, 6400, 25600], help="flat script sizes")
    ap.add_argument("--cache", type=Path, help="fit caches per show (DIR/8x200, ...), kept between runs")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--memory", nargs="*", help="measure ccr compile / verify of these shows (sparse:RxN, short:RxN)")
    args = ap.parse_args()
    trees = {"reference": args.reference.resolve(), "this tree": ROOT}
    if args.memory is not None:
        with tempfile.TemporaryDirectory(prefix="ccr-bench-mem-") as tmp:
            measure_memory(trees, args.memory or ["sparse:8x200", "sparse:8x800", "short:8x3200"], Path(tmp))
        return
    with tempfile.TemporaryDirectory(prefix="ccr-bench-io-") as tmp:
        work = Path(tmp)
        print("frontend (run_script of a flat script), CPU s, best of", args.repeat)
        print(f"{'lines':>7} {'reference':>10} {'this tree':>10} {'ratio':>7}")
        for n in args.lines:
            script = work / f"flat_{n}.py"
            script.write_text(flat_script(n), encoding="utf-8")
            ref, new = (
                run_child(t, _FRONTEND, str(script), str(args.repeat), str(t))["seconds"] for t in trees.values()
            )
            print(f"{n:>7} {ref:>10.3f} {new:>10.3f} {ref / new:>7.1f}")
        print("\nsparse shows, warm fit cache: schedule and plan.json write (CPU s), peak memory of the compile (MB)")
        heads = ("show", "MB file", "tree", "schedule", "write", "peak MB", "load s", "load MB")
        print(" ".join(f"{h:>{w}}" for h, w in zip(heads, (7, 8, 10, 9, 7, 8, 7, 8), strict=True)))
        for size in args.sparse:
            robots, instructions = (int(v) for v in size.split("x"))
            script = work / f"sparse_{size}.py"
            script.write_text(generate_show(robots, instructions, 1)[0], encoding="utf-8")
            cache = (args.cache or work / "cache") / size
            texts = []
            for name, tree in trees.items():
                plan_file = work / f"{name.replace(' ', '_')}_{size}.json"
                c = run_child(tree, _COMPILE, str(script), str(cache), str(plan_file))
                load = min(
                    (run_child(tree, _LOAD, str(plan_file)) for _ in range(args.repeat)), key=lambda f: f["seconds"]
                )
                texts.append(plan_file.read_bytes())
                mb = len(texts[-1]) / 1e6
                print(
                    f"{size:>7} {mb:>8.1f} {name:>10} {c['schedule']:>9.2f} {c['write']:>7.2f} "
                    f"{c['peak_mb']:>8.0f} {load['seconds']:>7.2f} {load['peak_mb']:>8.0f}"
                )
            print(f"{'':>7} plan.json identical: {texts[0] == texts[1]}")


if __name__ == "__main__":
    main()
