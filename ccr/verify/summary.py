"""The closing summary of ``ccr compile --verify``: counts, show time and barrier waits."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from ccr.diagnostics import Diagnostic, SrcLoc
from ccr.schedule import Plan

__all__ = ["BarrierWait", "barrier_waits", "format_summary"]

#: Waits shorter than this (s) are rounding, not waiting.
_WAIT_EPS = 1e-6


@dataclass(frozen=True, slots=True)
class BarrierWait:
    """One ``synchronize`` in show time: who arrived last and how long each other robot waited.

    ``waits`` lists ``(robot, arrival time, seconds waited)`` in the barrier's robot order;
    ``last`` are the robots everyone waited for (the latest arrivals, ties included).
    """

    index: int
    src: SrcLoc | None
    release: float
    last: tuple[str, ...]
    waits: tuple[tuple[str, float, float], ...]


def barrier_waits(plan: Plan) -> list[BarrierWait]:
    """Per planned barrier, in show order: arrivals, the release time and every robot's wait."""
    out: list[BarrierWait] = []
    for pb in plan.barriers:
        arrivals = tuple(pb.arrivals)
        release = max((t for _, t in arrivals), default=pb.t)
        release = max(release, pb.t)
        last = tuple(name for name, t in arrivals if release - t <= _WAIT_EPS)
        waits = tuple((name, t, max(0.0, release - t)) for name, t in arrivals)
        out.append(BarrierWait(pb.barrier.index, pb.barrier.src, release, last, waits))
    out.sort(key=lambda b: (b.release, b.index))
    return out


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def format_summary(
    plan: Plan, diagnostics: Sequence[Diagnostic], extra_lines: Iterable[str] = ()
) -> str:
    """The summary block printed after the diagnostics (no trailing newline).

    ``extra_lines`` are appended as they are (timing verification adds its drift bounds).
    """
    by_sev = Counter(d.severity for d in diagnostics)
    by_code = Counter(d.code for d in diagnostics)
    codes = ", ".join(f"{code}: {n}" for code, n in sorted(by_code.items()))
    head = (
        f"verify: {_plural(by_sev.get('error', 0), 'error')}, "
        f"{_plural(by_sev.get('warning', 0), 'warning')}"
    )
    lines = [head + (f" ({codes})" if codes else "")]
    humans = sum(1 for rp in plan.robots if rp.decl.type.simulated_only)
    cast = _plural(len(plan.robots) - humans, "robot")
    if humans:
        cast += f" and {_plural(humans, 'human performer')}"
    lines.append(f"show time: {plan.duration:.2f} s ({cast})")
    waits = barrier_waits(plan)
    if waits:
        lines.append(f"barriers: {len(waits)}")
    for bw in waits:
        where = f"{bw.src}" if bw.src else f"barrier {bw.index}"
        waiting = [f"{name} waits {w:.2f} s" for name, _, w in bw.waits if w > _WAIT_EPS]
        who = " and ".join(bw.last)
        detail = f"{', '.join(waiting)} for {who}" if waiting else "all arrive together"
        lines.append(f"  {where}: synchronize({', '.join(n for n, _, _ in bw.waits)}) "
                     f"released at {bw.release:.2f} s; {detail}")
    lines.extend(extra_lines)
    return "\n".join(lines)
