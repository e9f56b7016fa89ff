"""Finding the user's line: the innermost stack frame outside the ``ccr`` package."""

from __future__ import annotations

import os
import sys
import sysconfig
import types

from ccr.diagnostics import SrcLoc

_CCR_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def is_ccr_file(filename: str) -> bool:
    """True for files of the ``ccr`` package itself (never the user's)."""
    try:
        path = os.path.abspath(filename)
    except (TypeError, ValueError):
        return False
    return path == _CCR_DIR or path.startswith(_CCR_DIR + os.sep)


def _library_dirs() -> tuple[str, ...]:
    """Where Python's standard library and installed packages live (never the user's code)."""
    names = ("stdlib", "platstdlib", "purelib", "platlib")
    found = {os.path.abspath(path) for path in (sysconfig.get_path(name) for name in names) if path}
    return tuple(sorted(found))


_LIBRARY_DIRS = _library_dirs()


def is_library_file(filename: str) -> bool:
    """True for the standard library's and installed packages' files."""
    try:
        path = os.path.abspath(filename)
    except (TypeError, ValueError):
        return False
    return any(path == lib or path.startswith(lib + os.sep) for lib in _LIBRARY_DIRS)


def is_user_file(filename: str) -> bool:
    """True for the user's own files: neither CCR's, nor Python's plumbing, nor a library's."""
    return _is_user_frame(filename)


def _is_user_frame(filename: str) -> bool:
    # Frozen importlib and other "<...>" pseudo-files are Python's plumbing, never the user's; an
    # error raised inside json or another library belongs at the user's line that called it.
    return not is_ccr_file(filename) and not filename.startswith("<frozen") and not is_library_file(filename)


def display_name(filename: str) -> str:
    """A file name as a director reads it: relative to the working directory when inside it."""
    try:
        rel = os.path.relpath(filename)
    except ValueError:
        return filename
    return filename if rel.startswith("..") else rel


def user_srcloc(skip: int = 1) -> SrcLoc | None:
    """The innermost caller outside ``ccr/``: where the director wrote the instruction."""
    frame: types.FrameType | None = sys._getframe(skip)
    while frame is not None:
        filename = frame.f_code.co_filename
        if _is_user_frame(filename):
            return SrcLoc(display_name(filename), frame.f_lineno, frame.f_code.co_name)
        frame = frame.f_back
    return None


def traceback_srcloc(tb: types.TracebackType | None) -> SrcLoc | None:
    """The innermost user frame of a traceback (where a script's own exception came from)."""
    found: SrcLoc | None = None
    while tb is not None:
        filename = tb.tb_frame.f_code.co_filename
        if _is_user_frame(filename):
            found = SrcLoc(display_name(filename), tb.tb_lineno, tb.tb_frame.f_code.co_name)
        tb = tb.tb_next
    return found
