"""Finding the user's line: the innermost stack frame outside the ``ccr`` package."""

from __future__ import annotations

import os
import sys
import sysconfig
import types

from ccr.diagnostics import CallSite, SrcLoc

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


class CallTracker:
    """Numbers the calls of user functions while one script records its instructions.

    Two instructions come from the same call of a function exactly when they were recorded
    under the same frame object of that function.  The tracker keeps the previous chain's
    frames alive so that a new call (a new frame) can never reuse a finished frame's identity;
    calls run one after another, so comparing with the previous chain is enough.
    """

    __slots__ = ("_frames", "_next", "_serials")

    def __init__(self) -> None:
        self._frames: list[types.FrameType] = []
        self._serials: list[int] = []
        self._next = 0

    def number(self, frames: list[types.FrameType]) -> list[int]:
        """A call number per frame of ``frames`` (outermost first); equal frames, equal numbers."""
        serials: list[int] = []
        same = True
        for depth, frame in enumerate(frames):
            same = same and depth < len(self._frames) and self._frames[depth] is frame
            if same:
                serials.append(self._serials[depth])
            else:
                serials.append(self._next)
                self._next += 1
        self._frames = frames
        self._serials = serials
        return serials

    def release(self) -> None:
        """Let go of the frames kept for comparison (their locals), once recording is over."""
        self._frames = []
        self._serials = []


def user_srcloc(skip: int = 1, calls: CallTracker | None = None) -> SrcLoc | None:
    """The innermost caller outside ``ccr/``: where the director wrote the instruction.

    With ``calls``, the location also carries the chain of user-function calls that led to it
    (:attr:`SrcLoc.callers`), numbered by that tracker.
    """
    frame: types.FrameType | None = sys._getframe(skip)
    while frame is not None:
        filename = frame.f_code.co_filename
        if _is_user_frame(filename):
            callers = _callers(frame, calls) if calls is not None else ()
            return SrcLoc(display_name(filename), frame.f_lineno, frame.f_code.co_name, callers)
        frame = frame.f_back
    return None


def _callers(innermost: types.FrameType, calls: CallTracker) -> tuple[CallSite, ...]:
    """The user frames that called ``innermost``'s function, innermost first, with call numbers."""
    chain: list[types.FrameType] = []
    frame: types.FrameType | None = innermost
    # The script's frames sit above CCR's runner; whatever is below it (a test runner, a
    # notebook) is not the script.
    while frame is not None and not is_ccr_file(frame.f_code.co_filename):
        if _is_user_frame(frame.f_code.co_filename):
            chain.append(frame)
        frame = frame.f_back
    outermost_first = chain[::-1]
    serials = calls.number(outermost_first)
    # The call made at caller frame k is identified by its callee, frame k + 1 (outermost first).
    sites = [
        CallSite(display_name(caller.f_code.co_filename), caller.f_lineno, serials[k + 1])
        for k, caller in enumerate(outermost_first[:-1])
    ]
    return tuple(reversed(sites))


def traceback_srcloc(tb: types.TracebackType | None) -> SrcLoc | None:
    """The innermost user frame of a traceback (where a script's own exception came from)."""
    found: SrcLoc | None = None
    while tb is not None:
        filename = tb.tb_frame.f_code.co_filename
        if _is_user_frame(filename):
            found = SrcLoc(display_name(filename), tb.tb_lineno, tb.tb_frame.f_code.co_name)
        tb = tb.tb_next
    return found
