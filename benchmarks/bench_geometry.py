"""The geometric checker against an older revision of itself, in the same run: verdict and speed.

    nice -n 15 python benchmarks/bench_geometry.py [--reference 45715f9] [--quick] [--only TEXT] [--no-jobs]

For every example, generated sparse and crowded shows (``bench_compile.generate_show``,
``bench_timing.show_source``) and synthetic plans of up to 300 robots (``bench_verify``), at
clearance 0 and 5 cm, ``check_geometry`` of the reference revision (loaded by
``reference_code.reference_geometry``) and of the current code run on the same plan object, one
after the other.  Printed: the number of diagnostics, whether both lists are identical
(``repr`` of every diagnostic: codes, messages, robots, windows to the last bit), the CPU
seconds of each and their ratio, and the wall-time speed-up of ``jobs=2`` over ``jobs=1``.
Exits with status 1 if any verdict differs.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

from bench_compile import generate_show  # noqa: E402
from bench_timing import show_source  # noqa: E402
from bench_verify import synthetic_plan  # noqa: E402
from reference_code import BEFORE_ISSUE_13, reference_geometry  # noqa: E402

from ccr.compile import compile_file  # noqa: E402
from ccr.diagnostics import Diagnostic  # noqa: E402
from ccr.schedule import Plan  # noqa: E402
from ccr.verify.geometry import check_geometry  # noqa: E402


def _cpu(check: Callable[..., list[Diagnostic]], plan: Plan, clearance: float) -> tuple[list[str], float]:
    """The diagnostics (as ``repr``) and CPU seconds of one geometric check."""
    start = time.process_time()
    out = [repr(d) for d in check(plan, clearance=clearance)]
    return out, time.process_time() - start


def _wall(plan: Plan, clearance: float, jobs: int) -> float:
    start = time.perf_counter()
    check_geometry(plan, clearance=clearance, jobs=jobs)
    return time.perf_counter() - start


def cases(quick: bool, cache: Path) -> list[tuple[str, Callable[[], Plan]]]:
    """(name, plan maker) for every show compared."""
    root = HERE.parent
    out: list[tuple[str, Callable[[], Plan]]] = []

    def compiled(name: str, text: str | None, path: Path | None = None) -> Callable[[], Plan]:
        def make() -> Plan:
            file = path
            if file is None:
                file = cache / f"{name.replace(' ', '_')}.py"
                file.parent.mkdir(parents=True, exist_ok=True)
                file.write_text(text or "", encoding="utf-8")
            return compile_file(file, cache_dir=cache / "fits").plan

        return make

    for p in sorted((root / "examples").glob("*.py")):
        out.append((p.name, compiled(p.stem, None, p)))
    shows = [("sparse", 8, 50), ("crowded", 8, 50)] if quick else [
        ("sparse", 8, 200), ("sparse", 16, 100), ("sparse", 32, 50), ("sparse", 8, 800),
        ("crowded", 8, 200), ("crowded", 16, 100), ("crowded", 8, 800),
    ]
    for kind, n, m in shows:
        text = generate_show(n, m, 1)[0] if kind == "sparse" else show_source(n, m)
        out.append((f"{kind} {n} x {m}", compiled(f"{kind}_{n}x{m}", text)))
    for n, m in ([(50, 10), (300, 10)] if quick else [(50, 50), (300, 50), (300, 200)]):
        out.append((f"synthetic {n} x {m}", lambda n=n, m=m: synthetic_plan(n, m)))  # type: ignore[misc]
    return out


def main() -> None:
    """Compare and print."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reference", default=BEFORE_ISSUE_13, help="git revision of the reference checker")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--cache", type=Path, default=Path("/tmp/ccr-bench-geometry"))
    ap.add_argument("--only", action="append", default=[], metavar="TEXT",
                    help="run only the shows whose name contains TEXT (repeatable)")
    ap.add_argument("--no-jobs", action="store_true", help="skip the jobs=2 wall-time comparison")
    args = ap.parse_args()
    reference = reference_geometry(args.reference)
    print(f"reference {args.reference}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print("| show | clearance | diagnostics | identical | reference CPU s | new CPU s | ref / new | jobs 2 speed-up |")
    print("|---|---|---|---|---|---|---|---|")
    differ = 0
    for name, make in cases(args.quick, args.cache):
        if args.only and not any(text in name for text in args.only):
            continue
        plan = make()
        for clearance in (0.0, 0.05):
            old, t_old = _cpu(reference, plan, clearance)
            new, t_new = _cpu(check_geometry, plan, clearance)
            same = old == new
            differ += not same
            speedup = float("nan") if args.no_jobs else _wall(plan, clearance, 1) / _wall(plan, clearance, 2)
            ratio = t_old / t_new if t_new > 0 else float("nan")
            print(f"| {name} | {clearance * 100:.0f} cm | {len(new)} | {'yes' if same else '**NO**'} | "
                  f"{t_old:.2f} | {t_new:.2f} | {ratio:.1f} | {speedup:.2f} |", flush=True)
    print(f"\nload average at the end {os.getloadavg()[0]:.1f}")
    if differ:
        print(f"{differ} verdicts differ from the reference")
        sys.exit(1)


if __name__ == "__main__":
    main()
