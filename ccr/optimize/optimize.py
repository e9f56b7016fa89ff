"""The optimize stage: ``optimize(timeline) -> Motions``.

Each segment gets a geometric :class:`~ccr.ir.Path` from :func:`fit_path` and each
robot's chain of segments gets its speed profiles from :func:`profile_chain` (profiles of one
robot depend on each other through ``=`` hand-overs and barriers).

Paths are fitted in chain order: a ``moveTo`` joined by ``=`` to the move before it starts with
the curvature that move ends with, so that one must be fitted first; one joined by ``=`` to an
exact move after it (``move``, a circle) ends with that move's curvature.  Two fitted moves
joined by ``=`` meet at whatever curvature the first one ends with.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from ccr.diagnostics import Diagnostic
from ccr.ir import Motion, Path, PoseSpec, RobotType, Segment
from ccr.optimize.cache import PathCache
from ccr.optimize.paths import Joins, end_pin, fit_path, start_pin
from ccr.optimize.profiles import profile_chain
from ccr.progress import NoProgress, Progress
from ccr.timeline import Timeline


@dataclass(frozen=True)
class Motions:
    """Per robot, one motion per segment, plus what fitting and profiling had to say."""

    by_robot: dict[str, tuple[Motion, ...]]
    diagnostics: tuple[Diagnostic, ...]


def _hands_over(before: Segment, after: Segment, stops_between: bool) -> bool:
    """Whether ``before`` hands its speed over to ``after`` with ``=`` (as profile_chain does)."""
    return (
        not stops_between
        and not before.is_wait
        and not after.is_wait
        and before.control.end == "handover"
        and after.control.start == "carry"
    )


def join_curvatures(
    segments: Sequence[Segment],
    paths: Sequence[Path | None],
    index: int,
    rtype: RobotType,
    stops_after: Sequence[bool],
) -> Joins:
    """The curvatures a fitted move ``segments[index]`` should meet at its ``=`` joins.

    ``paths`` holds the paths fitted so far (those before ``index``).  The start is pinned to
    the previous path's end; the end to the next move's start if that move is exact (its
    geometry does not depend on this one).  Everything else is free.
    """
    seg = segments[index]
    if not isinstance(seg.spec, PoseSpec):
        return Joins()
    start = end = None
    if index > 0 and _hands_over(segments[index - 1], seg, stops_after[index - 1]):
        before = paths[index - 1]
        start = end_pin(before) if before is not None else None
    if index + 1 < len(segments) and _hands_over(seg, segments[index + 1], stops_after[index]):
        nxt = segments[index + 1]
        if not isinstance(nxt.spec, PoseSpec):
            end = start_pin(fit_path(nxt, rtype)[0])
    return Joins(start, end)


def optimize(
    timeline: Timeline, cache: PathCache | None = None, progress: Progress | None = None
) -> Motions:
    """Fit a path and a speed profile to every segment of the timeline."""
    progress = progress or NoProgress()
    total = sum(len(segs) for segs in timeline.segments.values())
    done = 0
    diagnostics: list[Diagnostic] = []
    by_robot: dict[str, tuple[Motion, ...]] = {}
    # A robot must stand still after its n-th segment when a barrier follows it there.
    stop_points = {(r, b.segments_before(r) - 1) for b in timeline.barriers for r in b.robots}
    for decl in timeline.robots:
        segments = timeline.segments[decl.name]
        stops_after = [(decl.name, seg.index) in stop_points for seg in segments]
        paths: list[Path | None] = []
        for i, seg in enumerate(segments):
            if seg.is_wait:
                paths.append(None)
            else:
                joins = join_curvatures(segments, paths, i, decl.type, stops_after)
                path, notes = fit_path(seg, decl.type, cache, joins)
                paths.append(path)
                diagnostics.extend(notes)
            done += 1
            progress.update("fitting paths", done, total)
        profiles, notes = profile_chain(segments, paths, decl.type, stops_after)
        diagnostics.extend(notes)
        by_robot[decl.name] = tuple(
            Motion(seg, path, profile) for seg, path, profile in zip(segments, paths, profiles, strict=True)
        )
    return Motions(by_robot, tuple(diagnostics))
