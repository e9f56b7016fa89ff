"""The player must run on the brick's Python 3.5 with nothing but the standard library and ev3dev2."""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from ccr.targets.ev3.table import PLAYER_SOURCE


def test_vermin_says_python_35() -> None:
    vermin = shutil.which("vermin") or str(Path(sys.executable).with_name("vermin"))
    if not Path(vermin).exists():
        pytest.skip("vermin is not installed (pip install vermin)")
    proc = subprocess.run(
        [vermin, "-t=3.5-", "--no-tips", "--violations", str(PLAYER_SOURCE)], capture_output=True, text=True, timeout=60, check=False
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_imports_only_the_standard_library_and_ev3dev2() -> None:
    tree = ast.parse(PLAYER_SOURCE.read_text(encoding="utf-8"))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module.split(".")[0])
    assert names - {"ev3dev2"} <= set(sys.stdlib_module_names), names
    # Nothing CCR-side may leak in: the player is copied alone onto the brick.
    assert "ccr" not in names
