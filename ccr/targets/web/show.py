"""Building what the page shows from a script or a plan file, and knowing which files to watch.

A script is compiled in this process (warm imports, the fit cache) and verified; the files it
read while running (its helper modules, data files it opened) are recorded so that a save to
any of them recompiles. Helper modules are dropped from ``sys.modules`` after each run, or the
next compilation would reuse the old import and never see the edit.
"""

from __future__ import annotations

import contextvars
import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ccr.diagnostics import CCRError, Diagnostic, SrcLoc, error
from ccr.schedule import Plan
from ccr.targets.web.payload import PagePlan, page_plan

#: The ``ccr`` package's own folder: files in it are never the user's.
_CCR_DIR = str(Path(__file__).resolve().parents[2])

_OPENED: contextvars.ContextVar[set[str] | None] = contextvars.ContextVar("ccr_view_opened", default=None)
_HOOKED = False
_WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_APPEND


@dataclass(frozen=True)
class Build:
    """One compilation: the plan and its page form (None when it failed), errors, files read."""

    page: PagePlan | None
    errors: tuple[Diagnostic, ...]
    watched: tuple[Path, ...]
    plan: Plan | None = None


@dataclass(frozen=True)
class ShowSource:
    """A show script (compiled) or a plan.json (loaded); verified unless told not to."""

    path: Path
    #: The driver's loader: script or plan file -> Plan (``ccr.compile.plan_of`` with the fit cache).
    load: Callable[[Path], Plan]
    cache_dir: Path | None = None
    verify: bool = True

    def build(self) -> Build:
        """Compile (or load) the show; never raises for anything the user can fix."""
        failed: CCRError | None = None
        try:
            with _reads() as read:  # filled when the block ends
                try:
                    plan = self.load(self.path)
                except CCRError as exc:
                    failed = exc
            if failed is not None:
                return Build(None, failed.diagnostics, self._watch_list(read))
            return Build(page_plan(plan, verifying=self.verify), (), self._watch_list(read), plan)
        except Exception as exc:  # a bug in CCR: show it in the page, keep serving the last plan
            return Build(None, (_internal(exc, self.path),), (self.path.resolve(),))

    def check(self, plan: Plan) -> tuple[Diagnostic, ...]:
        """Verify a built plan (after the page has it: verification can take longer than compiling)."""
        from ccr.verify import verify

        try:
            return verify(plan).diagnostics
        except Exception as exc:  # a bug in CCR: say so in the diagnostics list
            return (_internal(exc, self.path),)

    def _watch_list(self, read: set[Path]) -> tuple[Path, ...]:
        script = self.path.resolve()
        cache = self.cache_dir.resolve() if self.cache_dir else None
        others = sorted(p for p in read if p != script and (cache is None or cache not in p.parents))
        return (script, *others)


@contextmanager
def _reads() -> Iterator[set[Path]]:
    """Collect the user's files read inside the block (modules imported, files opened)."""
    _install_hook()
    opened: set[str] = set()
    before = set(sys.modules)
    token = _OPENED.set(opened)
    found: set[Path] = set()
    try:
        yield found
    finally:
        _OPENED.reset(token)
        for name in set(sys.modules) - before:
            file = getattr(sys.modules.get(name), "__file__", None)
            if file and _is_users(file):
                found.add(Path(file).resolve())
                del sys.modules[name]
        found.update(Path(p).resolve() for p in opened if _is_users(p))


def _install_hook() -> None:
    global _HOOKED
    if not _HOOKED:
        sys.addaudithook(_audit)
        _HOOKED = True


def _audit(event: str, args: tuple[Any, ...]) -> None:
    if event != "open":
        return
    opened = _OPENED.get()
    if opened is None:
        return
    path, mode, flags = args
    if isinstance(mode, str) and any(c in mode for c in "wax+"):
        return
    if mode is None and isinstance(flags, int) and flags & _WRITE_FLAGS:
        return
    if isinstance(path, (str, os.PathLike)):
        opened.add(os.fspath(path))


def _is_users(file: str | os.PathLike[str]) -> bool:
    path = os.path.abspath(os.fspath(file))
    if path.startswith(_CCR_DIR + os.sep) or not os.path.isfile(path) or path.endswith(".pyc"):
        return False
    installed = {sys.prefix, sys.base_prefix, sys.exec_prefix}
    return not any(path.startswith(os.path.abspath(p) + os.sep) for p in installed)


def _internal(exc: Exception, path: Path) -> Diagnostic:
    return error(
        "internal-error",
        f"CCR failed on this show ({type(exc).__name__}: {exc}); this is a bug in CCR, please report it "
        "with the script (the page keeps the last good plan)",
        SrcLoc(str(path), 1),
    )
