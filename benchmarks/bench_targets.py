"""Cost of the MCAP export and of the timed script, as ratios against references in the same run.

    python benchmarks/bench_targets.py [--repeat 3] [SCRIPT ...]

For each script (default: every example) the plan is compiled once, then timed, best of
``--repeat``:

* ``plan.json``: ``plan.dumps()``, writing the plan's own file: the reference for the export;
* ``mcap``: ``mcap_bytes(show_of(plan))``, the whole MCAP file in memory (messages, JSON, zstd chunks,
  indexes); ``read``: reading every message back with mcap's reader;
* ``frontend``: running the script into a ``Script`` (``run_source``): the reference for annotating;
* ``annotate``: ``annotate_source`` (stripping, line timings, tokenizing, writing comments).

Sizes are in bytes: the MCAP file against plan.json.
"""

from __future__ import annotations

import argparse
import io
import sys
import time
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from mcap.reader import make_reader

from ccr.compile import compile_file
from ccr.frontend.runner import run_source
from ccr.targets.annotate import annotate_source
from ccr.targets.mcap import mcap_bytes, show_of

ROOT = Path(__file__).resolve().parent.parent


def best(repeat: int, work: Callable[[], object]) -> float:
    """The shortest of ``repeat`` wall-clock runs of ``work`` (s)."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        work()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("scripts", nargs="*", type=Path)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    scripts = args.scripts or sorted((ROOT / "examples").glob("*.py"))
    print("| script | robots | show s | messages | plan.json s | mcap s | mcap/plan.json | read s | "
          "MCAP KiB | plan.json KiB | size ratio | frontend s | annotate s | annotate/frontend |")
    print("|---|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|")
    for script in scripts:
        print(row(script, args.repeat))


def row(script: Path, repeat: int) -> str:
    """One table row: the measurements of ``script``."""
    plan = compile_file(script).plan
    source = script.read_text(encoding="utf-8")
    data = mcap_bytes(show_of(plan))
    messages = sum(1 for _ in make_reader(io.BytesIO(data)).iter_messages())
    t_plan = best(repeat, plan.dumps)
    t_mcap = best(repeat, lambda: mcap_bytes(show_of(plan)))
    t_read = best(repeat, lambda: sum(1 for _ in make_reader(io.BytesIO(data)).iter_messages()))
    t_front = best(repeat, lambda: run_source(source, str(script)))
    t_annot = best(repeat, lambda: annotate_source(source, plan, str(script)))
    plan_size = len(plan.dumps().encode())
    return (
        f"| {script.name} | {len(plan.robots)} | {plan.duration:.1f} | {messages} | {t_plan:.3f} | "
        f"{t_mcap:.3f} | {t_mcap / t_plan:.1f} | {t_read:.3f} | {len(data) / 1024:.0f} | "
        f"{plan_size / 1024:.0f} | {len(data) / plan_size:.2f} | {t_front:.4f} | {t_annot:.4f} | "
        f"{t_annot / t_front:.1f} |"
    )

if __name__ == "__main__":
    main()
