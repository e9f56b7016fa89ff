"""The one progress facility: long work reports through it, the CLI decides how to show it."""

from __future__ import annotations

import sys
import time
from typing import Protocol, TextIO


class Progress(Protocol):
    """Receives ``(stage, done, total)`` updates."""

    def update(self, stage: str, done: int, total: int) -> None:
        """Report that ``done`` of ``total`` units of ``stage`` are finished."""


class NoProgress:
    """Says nothing (library use, tests)."""

    def update(self, stage: str, done: int, total: int) -> None:
        """Ignore the update."""


class TerminalProgress:
    """A single updating line on a terminal, shown only once work has taken a while."""

    def __init__(self, stream: TextIO | None = None, delay: float = 1.0) -> None:
        # None means "sys.stderr at the time of writing": it may be swapped after construction.
        self._fixed_stream = stream
        self._start = time.monotonic()
        self._delay = delay
        self._shown = False
        self._last = 0.0

    def update(self, stage: str, done: int, total: int) -> None:
        """Redraw the line at most ten times a second, and end it when the stage is done."""
        now = time.monotonic()
        if now - self._start < self._delay and done < total:
            return
        if done < total and now - self._last < 0.1:
            return
        self._last = now
        stream = self._fixed_stream or sys.stderr
        if not stream.isatty():
            if done >= total and self._shown is False and now - self._start >= self._delay:
                stream.write(f"{stage}: {total}/{total}\n")
            return
        self._shown = True
        end = "\n" if done >= total else ""
        stream.write(f"\r{stage}: {done}/{total}{end}")
        stream.flush()
