"""The script written back with its timing: a trailing comment on each line that did something.

- an instruction's line gets its planned times: ``moveTo(nille, 2, 3, north)  # ⏱ 4.20–9.86 s``;
- a ``synchronize`` gets its release and who waits: ``# ⏱ released 12.40 s; Nille waits 2.10 s``;
- a call of a user function gets the span of everything that call produced;
- a line run several times (a loop, a function body) lists its runs, shortened past a few:
  ``# ⏱ ×14: 2.11–2.93, 2.93–3.76, 3.76–4.58, …, 12.56–13.40 s``.

Annotations start with :data:`MARK`, so they can be found again exactly: annotating replaces them,
and every other byte of the file stays as it was. The comment goes at the end of the statement's
last line (never inside a bracket, a string or after a backslash), after any comment of the user's.
"""

from __future__ import annotations

import io
import os
import tokenize
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field

from ccr.diagnostics import SrcLoc
from ccr.schedule import Plan, PlannedBarrier

#: What every annotation starts with (after two spaces): a stopwatch, unlikely in a user's comment.
MARK = "# ⏱ "
#: Runs of one line listed in full; past this, the first few, an ellipsis and the last.
MAX_RUNS = 4
#: Waits shorter than this (s) are not worth a word.
MIN_WAIT = 0.005


@dataclass(frozen=True, order=True)
class Span:
    """One run of a line: an instruction's segment, or a user-function call's whole output."""

    start: float
    end: float
    robots: tuple[str, ...]


@dataclass(frozen=True, order=True)
class Release:
    """One run of a ``synchronize`` line: when it released and who waited how long (s)."""

    t: float
    waits: tuple[tuple[str, float], ...]


@dataclass
class LineTiming:
    """Everything that happened because of one line of the script."""

    spans: list[Span] = field(default_factory=list)
    releases: list[Release] = field(default_factory=list)


class _CallSpans:
    """What each user-function call produced: its line, the times it covers and its robots."""

    def __init__(self, here: Callable[[str], bool]) -> None:
        self.here = here
        self.calls: dict[int, tuple[int, list[float], set[str]]] = {}

    def credit(self, src: SrcLoc, times: tuple[float, float], robots: tuple[str, ...], own_line: int | None) -> None:
        for site in src.callers:
            # A comprehension or lambda on the instruction's own line is a call from that line
            # into itself: the instruction's run already says it. Recursion calls from one line
            # several times, each its own call with its own span.
            if not self.here(site.file) or site.line == own_line:
                continue
            _, bounds, names = self.calls.setdefault(site.call, (site.line, [], set()))
            bounds.extend(times)
            names.update(robots)


def line_timings(plan: Plan, file: str) -> dict[int, LineTiming]:
    """Per line of ``file`` (1-based): the runs of its instructions, calls and synchronizes.

    A call's span covers its segments and its synchronize releases; a location's ``callers``
    chain (recorded by the frontend) says which call each instruction came from.
    """
    here = _same_file(file)
    timings: dict[int, LineTiming] = defaultdict(LineTiming)
    calls = _CallSpans(here)
    for rp in plan.robots:
        for ps in rp.segments:
            src = ps.segment.src
            if src is None:
                continue
            own = src.line if here(src.file) else None
            if own is not None:
                timings[own].spans.append(Span(ps.t_start, ps.t_end, (rp.name,)))
            calls.credit(src, (ps.t_start, ps.t_end), (rp.name,), own)
    for pb in plan.barriers:
        _add_release(timings, calls, pb)
    for line, bounds, names in calls.calls.values():
        timings[line].spans.append(Span(min(bounds), max(bounds), tuple(sorted(names))))
    for timing in timings.values():
        timing.spans.sort()
        timing.releases.sort()
    return dict(timings)


def _add_release(timings: dict[int, LineTiming], calls: _CallSpans, pb: PlannedBarrier) -> None:
    src = pb.barrier.src
    if src is None:
        return
    own = src.line if calls.here(src.file) else None
    if own is not None:
        waits = tuple((name, pb.t - t) for name, t in pb.arrivals if pb.t - t >= MIN_WAIT)
        timings[own].releases.append(Release(pb.t, waits))
    calls.credit(src, (pb.t, pb.t), pb.barrier.robots, own)


def format_timing(timing: LineTiming) -> str:
    """The annotation's text after :data:`MARK`."""
    parts: list[str] = []
    if timing.spans:
        robots = {s.robots for s in timing.spans}
        named = len(robots) > 1
        items = [(f"{_names(s.robots)} " if named else "") + f"{s.start:.2f}–{s.end:.2f}" for s in timing.spans]
        parts.append(_runs(items) + " s")
    if timing.releases:
        if len(timing.releases) == 1:
            (rel,) = timing.releases
            parts.append(f"released {rel.t:.2f} s" + "".join(f"; {w}" for w in _waits(rel.waits)))
        else:
            items = [
                f"{rel.t:.2f} s" + (f" ({', '.join(_waits(rel.waits))})" if rel.waits else "")
                for rel in timing.releases
            ]
            parts.append("released " + _runs(items))
    return "; ".join(parts)


def strip_annotations(source: str) -> str:
    """``source`` without CCR's timing comments; everything else byte for byte."""
    lines = _lines(source)
    for row, col, text in reversed(_comments(source)):
        line = lines[row - 1]
        body, ending = _split_ending(line)
        before = body[:col]
        if text.startswith(MARK) and before.strip():
            cut = col - 2 if before.endswith("  ") else col
        elif f"  {MARK}" in text:
            cut = col + text.index(f"  {MARK}")
        else:
            continue
        lines[row - 1] = body[:cut] + ending
    return "".join(lines)


def annotate_source(source: str, plan: Plan, file: str) -> str:
    """``source`` (the script ``file`` that compiled to ``plan``) with fresh timing comments."""
    clean = strip_annotations(source)
    timings = line_timings(plan, file)
    ends = _statement_ends(clean)
    per_end: dict[int, LineTiming] = defaultdict(LineTiming)
    for line in sorted(timings):
        end = ends.get(line)
        if end is None:
            continue
        per_end[end].spans.extend(timings[line].spans)
        per_end[end].releases.extend(timings[line].releases)
    lines = _lines(clean)
    for end, timing in per_end.items():
        timing.spans.sort()
        timing.releases.sort()
        body, ending = _split_ending(lines[end - 1])
        lines[end - 1] = f"{body}  {MARK}{format_timing(timing)}{ending}"
    return "".join(lines)


def _runs(items: list[str]) -> str:
    if len(items) <= MAX_RUNS:
        return ", ".join(items)
    return f"×{len(items)}: " + ", ".join([*items[: MAX_RUNS - 1], "…", items[-1]])


def _names(robots: tuple[str, ...]) -> str:
    return "+".join(robots)


def _waits(waits: tuple[tuple[str, float], ...]) -> list[str]:
    """``Nille waits 2.10 s``; robots that wait equally long share one phrase, longest first."""
    by_value: dict[str, list[str]] = {}
    for name, seconds in sorted(waits, key=lambda w: -w[1]):
        by_value.setdefault(f"{seconds:.2f}", []).append(name)
    return [
        f"{names[0]} waits {value} s" if len(names) == 1 else f"{', '.join(names)} wait {value} s"
        for value, names in by_value.items()
    ]


def _same_file(file: str) -> Callable[[str], bool]:
    target = os.path.normcase(os.path.abspath(file))

    def here(other: str) -> bool:
        return os.path.normcase(os.path.abspath(other)) == target

    return here


def _lines(text: str) -> list[str]:
    """Physical lines with their endings, split the way ``tokenize`` counts rows."""
    return io.StringIO(text, newline="").readlines() if text else []


def _split_ending(line: str) -> tuple[str, str]:
    for ending in ("\r\n", "\n", "\r"):
        if line.endswith(ending):
            return line[: -len(ending)], ending
    return line, ""


def _tokens(text: str) -> list[tokenize.TokenInfo]:
    return list(tokenize.generate_tokens(io.StringIO(text, newline="").readline))


def _comments(text: str) -> list[tuple[int, int, str]]:
    return [(tok.start[0], tok.start[1], tok.string) for tok in _tokens(text) if tok.type == tokenize.COMMENT]


def _statement_ends(text: str) -> dict[int, int]:
    """Physical line -> the line where its logical line (statement) ends."""
    ends: dict[int, int] = {}
    first: int | None = None
    for tok in _tokens(text):
        if tok.type in (tokenize.NL, tokenize.COMMENT, tokenize.INDENT, tokenize.DEDENT, tokenize.ENCODING):
            continue
        if tok.type == tokenize.NEWLINE:
            if first is not None:
                for row in range(first, tok.start[0] + 1):
                    ends[row] = tok.start[0]
            first = None
        elif tok.type != tokenize.ENDMARKER and first is None:
            first = tok.start[0]
    return ends
