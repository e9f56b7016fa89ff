"""One source-location type and one diagnostic type, shared by every stage of CCR.

Every stage reports problems as :class:`Diagnostic` values; a stage that cannot go on raises
:class:`CCRError` carrying them.  The CLI prints them compiler-style and maps them to exit codes.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

Severity = Literal["error", "warning"]

#: The stable diagnostic codes. Tools may match on these; never rename one.
CODES = frozenset(
    {
        "collision",
        "forbidden-area",
        "outside-scene",
        "drift-collision",
        "limit",
        "script-error",
        "path",
        "internal-error",
    }
)


@dataclass(frozen=True, slots=True)
class CallSite:
    """One enclosing call of a user function: the line that called it, and which call it was.

    ``call`` numbers the calls of one recording (two runs of the same line in a loop get
    different numbers), so a tool can group everything a single call produced.
    """

    file: str
    line: int
    call: int


@dataclass(frozen=True, slots=True)
class SrcLoc:
    """A place in the user's script: the innermost frame outside the ``ccr`` package.

    ``callers`` is the chain of user-function calls that led there, innermost first (empty for
    an instruction written at module level, and for locations not recorded by an instruction).
    It is left out of comparison and hashing, so two runs of one line are still the same place.
    """

    file: str
    line: int
    function: str | None = None
    callers: tuple[CallSite, ...] = field(default=(), compare=False, repr=False)

    def __str__(self) -> str:
        return f"{self.file}:{self.line}"

    def to_json(self) -> dict[str, Any]:
        """The plan/report form: ``{"file": ..., "line": ...}``."""
        return {"file": self.file, "line": self.line}


@dataclass(frozen=True, slots=True)
class Diagnostic:
    """A finding of any stage: what, how bad, who, when (seconds of show time) and where."""

    severity: Severity
    code: str
    message: str
    robots: tuple[str, ...] = ()
    t_start: float | None = None
    t_end: float | None = None
    src: tuple[SrcLoc, ...] = field(default=())

    def __post_init__(self) -> None:
        if self.code not in CODES:
            raise ValueError(f"unknown diagnostic code {self.code!r}")

    def format(self) -> str:
        """``show.py:14: warning[forbidden-area]: message`` (the first location leads)."""
        where = f"{self.src[0]}: " if self.src else ""
        return one_line(f"{where}{self.severity}[{self.code}]: {self.message}")

    def to_json(self) -> dict[str, Any]:
        """The ``--report`` form of one diagnostic."""
        return {
            "severity": self.severity,
            "code": self.code,
            "message": self.message,
            "robots": list(self.robots),
            "t_start": self.t_start,
            "t_end": self.t_end,
            "src": [loc.to_json() for loc in self.src],
        }


def one_line(text: str) -> str:
    """``text`` with every unprintable character escaped (``\\n`` for a newline).

    A diagnostic is one line a tool may match on; a robot name or a file name (from a script or a
    plan file) with a newline in it must not be able to start a forged line of its own.
    """
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text)


def error(
    code: str,
    message: str,
    src: SrcLoc | Sequence[SrcLoc] | None = None,
    robots: Iterable[str] = (),
    t_start: float | None = None,
    t_end: float | None = None,
) -> Diagnostic:
    """Shorthand for an error diagnostic."""
    return Diagnostic("error", code, message, tuple(robots), t_start, t_end, _locs(src))


def warning(
    code: str,
    message: str,
    src: SrcLoc | Sequence[SrcLoc] | None = None,
    robots: Iterable[str] = (),
    t_start: float | None = None,
    t_end: float | None = None,
) -> Diagnostic:
    """Shorthand for a warning diagnostic."""
    return Diagnostic("warning", code, message, tuple(robots), t_start, t_end, _locs(src))


def _locs(src: SrcLoc | Sequence[SrcLoc] | None) -> tuple[SrcLoc, ...]:
    if src is None:
        return ()
    if isinstance(src, SrcLoc):
        return (src,)
    return tuple(src)


class CCRError(Exception):
    """A stage could not go on; the diagnostics say why and where."""

    def __init__(self, diagnostics: Diagnostic | Sequence[Diagnostic]) -> None:
        self.diagnostics: tuple[Diagnostic, ...] = (
            (diagnostics,) if isinstance(diagnostics, Diagnostic) else tuple(diagnostics)
        )
        super().__init__("\n".join(d.format() for d in self.diagnostics))


class ScriptError(CCRError):
    """The script is wrong: raised at the user's line by the vocabulary functions."""

    def __init__(self, message: str, src: SrcLoc | None) -> None:
        super().__init__(error("script-error", message, src))
        self.src = src
        self.plain_message = message


def report_json(diagnostics: Iterable[Diagnostic], **extra: Any) -> str:
    """The ``--report FILE`` document."""
    doc: dict[str, Any] = {"diagnostics": [d.to_json() for d in diagnostics]}
    doc.update(extra)
    return json.dumps(doc, indent=2, allow_nan=False)
