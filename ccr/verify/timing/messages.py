"""Step 5 of the timing analysis: what it tells the user: a ``drift-collision`` error per
episode, naming the robots, lines, gap, closing drift and the fix, and the summary's lines per
barrier."""

from __future__ import annotations

from ccr.diagnostics import Diagnostic, SrcLoc, error
from ccr.schedule import Plan
from ccr.verify.stn import TimingNetwork
from ccr.verify.timing.conflicts import Conflict
from ccr.verify.timing.pieces import RobotPieces

__all__ = ["barrier_lines", "diagnostic"]


def _line(src: SrcLoc | None) -> str:
    return str(src) if src is not None else "?"


def diagnostic(c: Conflict, robots: dict[str, RobotPieces], drift: float) -> Diagnostic:
    mf, ms = robots[c.first], robots[c.second]
    seg_f = mf.plan.segments[c.segments_first[-1]].segment if c.segments_first[-1] >= 0 else None
    seg_s = ms.plan.segments[c.segments_second[0]].segment if c.segments_second[0] >= 0 else None
    src = [s.src for s in (seg_f, seg_s) if s is not None and s.src is not None]
    what_f = f"{seg_f.kind} at {_line(seg_f.src)}" if seg_f else "its start"
    what_s = f"{seg_s.kind} at {_line(seg_s.src)}" if seg_s else "its start"
    if c.sync_after is not None:
        after = mf.plan.segments[c.sync_after[1]].segment
        before_idx = min(c.sync_before[1], len(ms.plan.segments) - 1)
        before = ms.plan.segments[before_idx].segment
        fix = f"add synchronize({c.first}, {c.second}) after line {after.src.line if after.src else '?'}"
        if (
            after.src is not None
            and before.src is not None
            and before.src.file == after.src.file
            and before.src.line <= after.src.line
        ):
            fix += f" and move {c.second}'s line {before.src.line} after it"
    else:
        fix = f"no synchronize helps: {c.first} stays there after its last instruction"
    msg = (
        f"{c.first} and {c.second} can collide under timing drift: {c.first} ({what_f}) is "
        f"planned to leave the place {c.gap:.2f} s before {c.second} ({what_s}) arrives, and a "
        f"drift of {c.min_drift:.1%} closes that gap (allowed: {drift:.1%}); {fix}"
    )
    return error("drift-collision", msg, src, (c.first, c.second), c.t_start, c.t_end)


def barrier_lines(net: TimingNetwork, plan: Plan) -> list[str]:
    lines = []
    by_index = {pb.barrier.index: pb.barrier for pb in plan.barriers}
    for b in net.order:
        bar = by_index.get(b)
        waits = [(net.max_wait(b, r), r) for r in net.participants[b]]
        w, who = max(waits)
        where = _line(bar.src) if bar is not None else f"barrier {b}"
        lines.append(
            f"synchronize at {where} ({', '.join(net.participants[b])}): released between "
            f"{net.earliest.release[b]:.2f} s and {net.latest.release[b]:.2f} s "
            f"(planned {net.nominal.release[b]:.2f} s); longest wait {w:.2f} s ({who})"
        )
    return lines
