"""Load an older commit's geometric checker next to the current one, for same-run comparisons.

``reference_geometry(rev)`` copies ``ccr/verify/{footprint,motion,episodes,geometry}.py`` of git
revision ``rev`` into a private package and returns its ``check_geometry``.  Everything else
(the IR, plans, the schedule) is the current code, so both checkers read the very same plan
objects: speed figures are ratios measured in one process, and the verdicts can be compared
diagnostic by diagnostic.
"""

from __future__ import annotations

import importlib
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
#: The geometric checker before issue 13 (batched narrow phase, parallel pairs).
BEFORE_ISSUE_13 = "45715f9"
_MODULES = ("footprint", "motion", "episodes", "geometry")
_loaded: dict[str, Callable[..., Any]] = {}


def reference_geometry(rev: str = BEFORE_ISSUE_13) -> Callable[..., Any]:
    """``check_geometry`` as it was at git revision ``rev`` (loaded once per process)."""
    if rev in _loaded:
        return _loaded[rev]
    package = "ccr_reference_" + "".join(c if c.isalnum() else "_" for c in rev)
    folder = Path(tempfile.mkdtemp(prefix="ccr-reference-")) / package
    folder.mkdir()
    (folder / "__init__.py").write_text("", encoding="utf-8")
    for name in _MODULES:
        text = subprocess.run(
            ["git", "-C", str(ROOT), "show", f"{rev}:ccr/verify/{name}.py"],
            check=True, capture_output=True, text=True,
        ).stdout
        for other in _MODULES:
            text = text.replace(f"from ccr.verify.{other} import", f"from {package}.{other} import")
        (folder / f"{name}.py").write_text(text, encoding="utf-8")
    sys.path.insert(0, str(folder.parent))
    check: Callable[..., Any] = importlib.import_module(f"{package}.geometry").check_geometry
    _loaded[rev] = check
    return check


#: The temporal network and timing analysis before the pairwise-barrier work of issue 13.
BEFORE_PAIRWISE_OVERLAPS = "076d211"
_TIMING_MODULES = ("dbm", "precedence", "stn")
_loaded_timing: dict[str, Callable[..., Any]] = {}


def reference_timing(rev: str = BEFORE_PAIRWISE_OVERLAPS) -> Callable[..., Any]:
    """``analyze_timing`` as it was at git revision ``rev``: ``ccr/verify/{dbm,precedence,stn}.py``
    and the ``ccr/verify/timing`` package copied into a private package (loaded once per process;
    the rest, geometry included, is the current code)."""
    if rev in _loaded_timing:
        return _loaded_timing[rev]
    package = "ccr_reference_timing_" + "".join(c if c.isalnum() else "_" for c in rev)
    folder = Path(tempfile.mkdtemp(prefix="ccr-reference-")) / package
    (folder / "timing").mkdir(parents=True)
    (folder / "__init__.py").write_text("", encoding="utf-8")
    listing = subprocess.run(
        ["git", "-C", str(ROOT), "ls-tree", "--name-only", f"{rev}:ccr/verify/timing"],
        check=True, capture_output=True, text=True,
    ).stdout.split()
    files = [f"{name}.py" for name in _TIMING_MODULES] + [f"timing/{n}" for n in listing if n.endswith(".py")]
    for rel in files:
        text = subprocess.run(
            ["git", "-C", str(ROOT), "show", f"{rev}:ccr/verify/{rel}"],
            check=True, capture_output=True, text=True,
        ).stdout
        text = text.replace("ccr.verify.timing", f"{package}.timing")
        for name in _TIMING_MODULES:
            text = text.replace(f"ccr.verify.{name} ", f"{package}.{name} ")
        (folder / rel).write_text(text, encoding="utf-8")
    sys.path.insert(0, str(folder.parent))
    analyze: Callable[..., Any] = importlib.import_module(f"{package}.timing").analyze_timing
    _loaded_timing[rev] = analyze
    return analyze
