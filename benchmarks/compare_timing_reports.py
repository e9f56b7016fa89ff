"""Whole ``verify`` reports with the current timing analysis against the reference revision's.

For each plan: compile, ``verify(plan)`` with the current ``analyze_timing`` and with
``reference_code.reference_timing()`` swapped in, in one process; prints whether every
diagnostic's repr, the summary text and the summary data are identical, and both CPU times.

    python benchmarks/compare_timing_reports.py files   # examples/*.py and the tests' scripts
    python benchmarks/compare_timing_reports.py gen     # generated pairwise, crowded, sparse shows
"""

from __future__ import annotations

import glob
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_barriers import _report_key, _timed_verify, pairwise_source
from bench_compile import generate_show
from bench_timing import show_source
from reference_code import reference_timing

import ccr.verify.timing as timing_package
from ccr.compile import compile_source


def check(name: str, source: str) -> bool:
    """Print and return whether both analyses give the same report for ``source``."""
    plan = compile_source(source, name).plan
    if plan is None:
        print(f"{name}: no plan")
        return True
    new, new_s, _ = _timed_verify(plan, timing_package.analyze_timing)
    ref, ref_s, _ = _timed_verify(plan, reference_timing())
    same = _report_key(new) == _report_key(ref)
    print(f"{name}: same={same} new={new_s:.2f}s ref={ref_s:.2f}s diagnostics={len(new.diagnostics)}", flush=True)
    return same


def main() -> None:
    """Compare on the chosen set of plans; exit 1 if any report differs."""
    which = sys.argv[1] if len(sys.argv) > 1 else "files"
    ok = True
    if which == "files":
        for f in sorted(glob.glob("examples/*.py") + glob.glob("tests/**/scripts/*.py", recursive=True)):
            ok &= check(f, Path(f).read_text(encoding="utf-8"))
    else:
        for seed in (1, 2, 3):
            for n in (2, 5, 9):
                ok &= check(f"pairwise 4x40x{n} seed {seed}", pairwise_source(4, 40, n, seed))
            ok &= check(f"pairwise 8x60x14 seed {seed}", pairwise_source(8, 60, 14, seed))
            ok &= check(f"crowded 4x60 seed {seed}", show_source(4, 60, seed=seed))
            ok &= check(f"sparse 4x30 seed {seed}", generate_show(4, 30, seed)[0])
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
