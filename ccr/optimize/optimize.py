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

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import TYPE_CHECKING

from ccr.diagnostics import Diagnostic
from ccr.ir import Motion, Path, PoseSpec, RobotType, Segment
from ccr.optimize.cache import CachedFit, Chain, PathCache, chain_key
from ccr.optimize.parallel import Workers
from ccr.optimize.paths import (
    FitRequest,
    Joins,
    end_pin,
    fit_path,
    fit_request,
    load_fit,
    pose_path,
    pose_request,
    standing_path,
    start_pin,
)
from ccr.optimize.profiles import profile_chain_by_segment
from ccr.progress import NoProgress, Progress

if TYPE_CHECKING:
    from ccr.timeline import Timeline  # a type only: lowering (and networkx) load where they run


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


def fit_batch(requests: Sequence[FitRequest]) -> list[CachedFit]:
    """Fit a batch of requests (a work unit: pure, so it may run in any process or machine)."""
    return [fit_request(r) for r in requests]


def fit_and_store_batch(requests: Sequence[FitRequest], cache: PathCache) -> list[CachedFit]:
    """:func:`fit_batch`, each fit also written to ``cache`` (a work unit for workers that share
    this machine's files: writing the entries there takes that work off the serial part)."""
    fits = fit_batch(requests)
    for request, fit in zip(requests, fits, strict=True):
        cache.store(request.key, fit)
    return fits


#: One robot's profile chain as a work unit: its segments, their paths, its type, where it stops.
ChainJob = tuple[tuple[Segment, ...], tuple[Path | None, ...], RobotType, tuple[bool, ...]]


def profile_batch(chains: Sequence[ChainJob]) -> list[Chain]:
    """Profile a batch of robots' chains (a work unit, like :func:`fit_batch`)."""
    return [profile_chain_by_segment(*chain) for chain in chains]


def profile_and_store_batch(chains: Sequence[tuple[str, ChainJob]], cache: PathCache) -> list[Chain]:
    """:func:`profile_batch` of keyed chains, each also written to ``cache`` under its key (as
    :func:`fit_and_store_batch`: the store's round-trip check costs about as much as profiling)."""
    done = profile_batch([job for _, job in chains])
    for (key, job), chain in zip(chains, done, strict=True):
        cache.store_chain(key, chain, job[0])
    return done


def _profile_chains(robots: Sequence[_Robot], cache: PathCache | None, workers: Workers) -> list[Chain]:
    """Every robot's profiles and per-segment warnings, from the cache where it has them."""
    jobs: list[ChainJob] = [(r.segments, tuple(r.paths), r.rtype, tuple(r.stops_after)) for r in robots]
    keys = [chain_key(*job) for job in jobs] if cache is not None else []
    chains: list[Chain | None] = [None] * len(jobs)
    if cache is not None:
        chains = [cache.load_chain(key, job[0]) for key, job in zip(keys, jobs, strict=True)]
    missing = [n for n, chain in enumerate(chains) if chain is None]
    if cache is not None and workers.local:
        done = workers.map(partial(profile_and_store_batch, cache=cache), [(keys[n], jobs[n]) for n in missing])
    else:
        done = workers.map(profile_batch, [jobs[n] for n in missing])
        if cache is not None:
            for n, chain in zip(missing, done, strict=True):
                cache.store_chain(keys[n], chain, jobs[n][0])
    for n, chain in zip(missing, done, strict=True):
        chains[n] = chain
    return [chain for chain in chains if chain is not None]


@dataclass
class _Robot:
    """One robot's fitting in progress: the paths so far and the segments still without one."""

    segments: tuple[Segment, ...]
    rtype: RobotType
    stops_after: list[bool]
    paths: list[Path | None]
    notes: list[list[Diagnostic]]
    todo: list[int]
    pending: dict[int, FitRequest] = field(default_factory=dict)


def _walk(robot: _Robot, cache: PathCache | None, wave: dict[str, FitRequest]) -> int:
    """Give ``robot`` every path that needs no fit or is cached, and queue the fits it needs into
    ``wave`` (by key); a move whose start ``=`` joins a move still without its path waits for a
    later wave.  Returns the number of segments done."""
    done = 0
    segments = robot.segments
    waiting: list[int] = []
    for i in robot.todo:
        seg = segments[i]
        if isinstance(seg.spec, PoseSpec):
            before = i - 1
            if (
                i > 0
                and (before in robot.pending or (waiting and waiting[-1] == before))
                and _hands_over(segments[before], seg, robot.stops_after[before])
            ):
                waiting.append(i)  # its start curvature is that move's end curvature
                continue
            joins = join_curvatures(segments, robot.paths, i, robot.rtype, robot.stops_after)
            request = pose_request(seg, seg.spec, robot.rtype, joins)
            fit = None
            if request is None:
                robot.paths[i] = standing_path(seg)
            elif cache is not None and request.key not in wave and (fit := load_fit(cache, request)) is not None:
                robot.paths[i], robot.notes[i] = pose_path(seg, seg.spec, fit)
            else:
                robot.pending[i] = request
                wave.setdefault(request.key, request)
                continue
        elif not seg.is_wait:
            robot.paths[i], robot.notes[i] = fit_path(seg, robot.rtype)
        done += 1
    robot.todo = waiting
    return done


def _fit_waves(
    robots: Sequence[_Robot], cache: PathCache | None, workers: Workers, advance: Callable[[int], None]
) -> None:
    """Give every robot its paths, wave after wave of independent fits."""
    while True:
        wave: dict[str, FitRequest] = {}
        advance(sum(_walk(robot, cache, wave) for robot in robots))
        if not wave:
            return
        stored = cache is not None and workers.local
        unit = fit_batch if cache is None or not stored else partial(fit_and_store_batch, cache=cache)
        fits = dict(zip(wave, workers.map(unit, list(wave.values())), strict=True))
        for robot in robots:
            for i, request in robot.pending.items():
                seg = robot.segments[i]
                assert isinstance(seg.spec, PoseSpec)
                robot.paths[i], robot.notes[i] = pose_path(seg, seg.spec, fits[request.key])
            advance(len(robot.pending))
            robot.pending.clear()
        if cache is not None and not stored:
            for key, fit in fits.items():
                cache.store(key, fit)


def optimize(
    timeline: Timeline,
    cache: PathCache | None = None,
    progress: Progress | None = None,
    workers: Workers | None = None,
) -> Motions:
    """Fit a path and a speed profile to every segment of the timeline.

    Fits run in waves: each wave holds every fit whose inputs are known (all of them, but for a
    move whose start ``=`` joins a fitted move of the same wave: it waits for the next), so the
    fits of a wave are independent and ``workers`` may run them anywhere.  Identical fits of a
    wave are made once.  The result does not depend on ``workers``.
    """
    progress = progress or NoProgress()
    workers = workers or Workers()
    total = sum(len(segs) for segs in timeline.segments.values())
    done = 0
    # A robot must stand still after its n-th segment when a barrier follows it there.
    stop_points = {(r, b.segments_before(r) - 1) for b in timeline.barriers for r in b.robots}
    robots: list[_Robot] = []
    for decl in timeline.robots:
        segments = tuple(timeline.segments[decl.name])
        n = len(segments)
        stops = [(decl.name, seg.index) in stop_points for seg in segments]
        robots.append(_Robot(segments, decl.type, stops, [None] * n, [[] for _ in range(n)], list(range(n))))

    def advance(n: int) -> None:
        nonlocal done
        if n:  # a report without news would end the line twice
            done += n
            progress.update("fitting paths", done, total)

    _fit_waves(robots, cache, workers, advance)
    diagnostics: list[Diagnostic] = []
    by_robot: dict[str, tuple[Motion, ...]] = {}
    for decl, robot, (profiles, notes) in zip(
        timeline.robots, robots, _profile_chains(robots, cache, workers), strict=True
    ):
        for seg_notes in robot.notes:
            diagnostics.extend(seg_notes)
        for seg_notes in notes:
            diagnostics.extend(seg_notes)
        by_robot[decl.name] = tuple(
            Motion(seg, path, profile)
            for seg, path, profile in zip(robot.segments, robot.paths, profiles, strict=True)
        )
    return Motions(by_robot, tuple(diagnostics))
