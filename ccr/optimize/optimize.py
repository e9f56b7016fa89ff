"""The optimize stage: ``optimize(timeline) -> Motions``.

Each segment gets a geometric :class:`~ccr.ir.Path` from :func:`fit_path` and each
robot's chain of segments gets its speed profiles from :func:`profile_chain` (profiles of one
robot depend on each other through ``=`` hand-overs and barriers).
"""

from __future__ import annotations

from dataclasses import dataclass

from ccr.diagnostics import Diagnostic
from ccr.ir import Motion, Path
from ccr.optimize.cache import PathCache
from ccr.optimize.paths import fit_path
from ccr.optimize.profiles import profile_chain
from ccr.progress import NoProgress, Progress
from ccr.timeline import Timeline


@dataclass(frozen=True)
class Motions:
    """Per robot, one motion per segment, plus what fitting and profiling had to say."""

    by_robot: dict[str, tuple[Motion, ...]]
    diagnostics: tuple[Diagnostic, ...]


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
        paths: list[Path | None] = []
        for seg in segments:
            if seg.is_wait:
                paths.append(None)
            else:
                path, notes = fit_path(seg, decl.type, cache)
                paths.append(path)
                diagnostics.extend(notes)
            done += 1
            progress.update("fitting paths", done, total)
        stops_after = [(decl.name, seg.index) in stop_points for seg in segments]
        profiles, notes = profile_chain(segments, paths, decl.type, stops_after)
        diagnostics.extend(notes)
        by_robot[decl.name] = tuple(
            Motion(seg, path, profile) for seg, path, profile in zip(segments, paths, profiles, strict=True)
        )
    return Motions(by_robot, tuple(diagnostics))
