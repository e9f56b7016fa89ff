"""The pipeline's folders import one way: no stage reaches back into an earlier one.

Each stage may import the shared base (diagnostics, defaults, file writing, progress), the IR, and
the stage whose output it consumes; only the driver (``ccr.compile``, ``ccr.cli`` and the targets'
command modules) knows every stage. Imports inside functions count too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import ccr

PACKAGE = Path(ccr.__file__).resolve().parent
BASE = {"ccr.diagnostics", "ccr.defaults", "ccr.fileio", "ccr.progress", "ccr.schemas"}
#: stage -> the stages it may import (besides itself and the base).
ALLOWED: dict[str, set[str]] = {
    "ccr.ir": set(),
    "ccr.frontend": {"ccr.ir"},
    "ccr.timeline": {"ccr.ir"},
    "ccr.optimize": {"ccr.ir", "ccr.timeline"},
    "ccr.schedule": {"ccr.ir", "ccr.timeline"},
    "ccr.verify": {"ccr.ir", "ccr.schedule"},
    "ccr.targets": {"ccr.ir", "ccr.schedule", "ccr.verify", "ccr.targets"},
}
#: Modules that drive the pipeline and may import anything.
DRIVERS = {"ccr", "ccr.compile", "ccr.cli", "ccr.__main__"}


def _module_name(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _stage(module: str) -> str | None:
    for stage in ALLOWED:
        if module == stage or module.startswith(stage + "."):
            return stage
    return None


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("ccr"))
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("ccr") and node.level == 0:
            found.add(node.module)
    return found


def _is_driver(module: str) -> bool:
    return module in DRIVERS or (module.startswith("ccr.targets.") and module.rsplit(".", 1)[-1] == "command")


MODULES = sorted(PACKAGE.rglob("*.py"))


@pytest.mark.parametrize("path", MODULES, ids=_module_name)
def test_imports_flow_one_way(path: Path) -> None:
    module = _module_name(path)
    if _is_driver(module):
        return
    stage = _stage(module)
    allowed = BASE | ({stage} | ALLOWED[stage] if stage else set())
    bad = sorted(
        imp
        for imp in _imports(path)
        if not any(imp == ok or imp.startswith(ok + ".") for ok in allowed)
    )
    assert not bad, f"{module} ({stage or 'base'}) imports {bad}: data flows one way (docs/architecture.md)"


def test_every_module_belongs_somewhere() -> None:
    loose = [
        _module_name(p)
        for p in MODULES
        if _stage(_module_name(p)) is None and not _is_driver(_module_name(p)) and _module_name(p) not in BASE
    ]
    assert loose == [], f"modules outside every stage: {loose}; put each in its stage's folder"


def test_the_checker_sees_a_backward_import(tmp_path: Path) -> None:
    """The check itself can fail: a verify module importing the optimizer is caught."""
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from ccr.optimize.paths import fit_path\n")
    assert "ccr.optimize.paths" in _imports(probe)
    assert not any("ccr.optimize.paths".startswith(ok) for ok in BASE | ALLOWED["ccr.verify"])
