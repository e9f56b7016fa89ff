"""The whole compiler as one call: script file -> Script -> Timeline -> Motions -> Plan.

This is the driver: the one module (with the CLI) that knows every stage. Stages never import it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from ccr.defaults import DEFAULT_DT
from ccr.diagnostics import CCRError, Diagnostic
from ccr.frontend.runner import run_script, run_source
from ccr.ir import Script
from ccr.optimize import Motions, PathCache, Workers, optimize
from ccr.progress import Progress
from ccr.schedule import Plan, PlanFileError, load_plan, schedule
from ccr.timeline import Timeline, lower


@dataclass(frozen=True)
class CompileResult:
    """Everything a compilation produced, stage by stage."""

    script: Script
    timeline: Timeline
    motions: Motions
    plan: Plan

    @property
    def diagnostics(self) -> tuple[Diagnostic, ...]:
        """Warnings from every stage so far (errors stop compilation with CCRError)."""
        return self.plan.diagnostics


def compile_script(
    script: Script,
    dt: float = DEFAULT_DT,
    cache: PathCache | None = None,
    progress: Progress | None = None,
    workers: Workers | None = None,
) -> CompileResult:
    """Lower, optimise and schedule a recorded script.

    Raises :class:`CCRError` when a stage finds an error (for example a circle tighter than the
    robot can drive); warnings travel on ``plan.diagnostics``.  ``workers`` says where the
    path fits and speed profiles run (this process by default); the plan is the same anywhere.
    """
    timeline = lower(script)
    motions = optimize(timeline, cache=cache, progress=progress, workers=workers)
    diagnostics: list[Diagnostic] = list(script.warnings)
    diagnostics.extend(motions.diagnostics)
    errors = [d for d in diagnostics if d.severity == "error"]
    if errors:
        raise CCRError(sorted(diagnostics, key=_order))
    plan = schedule(timeline, motions.by_robot, dt=dt, diagnostics=sorted(diagnostics, key=_order))
    return CompileResult(script, timeline, motions, plan)


def compile_file(
    path: str | os.PathLike[str],
    dt: float = DEFAULT_DT,
    cache_dir: str | os.PathLike[str] | None = None,
    progress: Progress | None = None,
    jobs: int = 1,
    scheduler: str | None = None,
) -> CompileResult:
    """Compile the script file at ``path``; ``cache_dir`` keeps path fits between runs.

    ``jobs`` processes fit paths in parallel, or the Dask cluster at ``scheduler`` does
    (:class:`ccr.optimize.Workers`); the plan is byte-identical to ``jobs=1``.  Raises
    :class:`ccr.optimize.WorkersError` when the scheduler cannot be used (checked before the
    script runs).
    """
    cache = PathCache(Path(cache_dir)) if cache_dir is not None else None
    with Workers(jobs, scheduler) as workers:
        return compile_script(run_script(path), dt=dt, cache=cache, progress=progress, workers=workers)


def compile_source(source: str, filename: str = "<script>", dt: float = DEFAULT_DT) -> CompileResult:
    """Compile CCRScript given as text (tests, notebooks)."""
    return compile_script(run_source(source, filename), dt=dt)


def _order(d: Diagnostic) -> tuple[str, int, float]:
    loc = d.src[0] if d.src else None
    return (loc.file if loc else "", loc.line if loc else 0, d.t_start or 0.0)


def plan_of(
    path: str | os.PathLike[str],
    cache_dir: str | os.PathLike[str] | None = None,
    dt: float = DEFAULT_DT,
    jobs: int = 1,
) -> Plan:
    """The plan of a script (compiled) or of a plan file (``.json``, loaded): what every target reads.

    A script's paths are fitted in ``jobs`` processes (as :func:`compile_file`): the same plan.

    Raises :class:`CCRError` with a located diagnostic when the script or the file is wrong.
    """
    if os.fspath(path).endswith(".json"):
        try:
            return load_plan(path)
        except PlanFileError as exc:
            raise CCRError([Diagnostic("error", "script-error", str(exc))]) from None
    return compile_file(path, dt=dt, cache_dir=cache_dir, jobs=jobs).plan
