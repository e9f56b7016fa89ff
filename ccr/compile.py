"""The whole compiler as one call: script file -> Script -> Timeline -> Motions -> Plan.

This is the driver: the one module (with the CLI) that knows every stage. Stages never import it.

The stages are imported where they are first needed: a recompile whose plan is already on disk
(:func:`compile_to_file` with a plan record) runs the script and copies the plan, and never
loads the optimizer, the scheduler or networkx.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib
import importlib.util
import json
import math
import os
import platform
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ccr.defaults import DEFAULT_DT
from ccr.diagnostics import CCRError, Diagnostic, SrcLoc

if TYPE_CHECKING:
    from ccr.ir import Script
    from ccr.optimize import Motions, PathCache, Workers
    from ccr.progress import Progress
    from ccr.schedule import Plan
    from ccr.timeline import Timeline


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
    from ccr.schedule import schedule

    timeline, motions, diagnostics = _optimized(script, cache, progress, workers)
    plan = schedule(timeline, motions.by_robot, dt=dt, diagnostics=diagnostics)
    return CompileResult(script, timeline, motions, plan)


def _optimized(
    script: Script, cache: PathCache | None, progress: Progress | None, workers: Workers | None
) -> tuple[Timeline, Motions, list[Diagnostic]]:
    """Lowered and optimised, with every stage's diagnostics in order; :class:`CCRError` if any
    is an error."""
    from ccr.optimize import optimize
    from ccr.timeline import lower

    timeline = lower(script)
    motions = optimize(timeline, cache=cache, progress=progress, workers=workers)
    diagnostics: list[Diagnostic] = list(script.warnings)
    diagnostics.extend(motions.diagnostics)
    errors = [d for d in diagnostics if d.severity == "error"]
    if errors:
        raise CCRError(sorted(diagnostics, key=_order))
    return timeline, motions, sorted(diagnostics, key=_order)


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
    from ccr.frontend.runner import run_script
    from ccr.optimize import PathCache, Workers

    cache = PathCache(Path(cache_dir)) if cache_dir is not None else None
    with Workers(jobs, scheduler) as workers:
        return compile_script(run_script(path), dt=dt, cache=cache, progress=progress, workers=workers)


def compile_source(source: str, filename: str = "<script>", dt: float = DEFAULT_DT) -> CompileResult:
    """Compile CCRScript given as text (tests, notebooks)."""
    from ccr.frontend.runner import run_source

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
        from ccr.schedule import PlanFileError, load_plan

        try:
            return load_plan(path)
        except PlanFileError as exc:
            raise CCRError([Diagnostic("error", "script-error", str(exc))]) from None
    return compile_file(path, dt=dt, cache_dir=cache_dir, jobs=jobs).plan


# --- compiling into a file, and the record that lets an unchanged recompile reuse it -------------
#
# A plan is a pure function of the recorded script (the ``Script`` value: every instruction,
# robot, robot type and scene as the script produced them, file names and lines included), the
# sample period, CCR's code and the libraries that compute fits and profiles.  The plan record
# (``<cache_dir>/plan-record.json``) keeps a hash of exactly those with the size and SHA-256 of
# the plan text it produced, and what the command prints about it (the headline's numbers and
# the diagnostics).  A recompile whose key matches copies the previous plan file, checking its
# hash on the very bytes copied: a plan file edited, truncated or written since by another
# compile is never passed on, the compile then simply runs.  The script itself always runs (what
# it records may depend on any file it reads, or on the clock).

#: The record's layout; CCR's code is covered by :func:`code_fingerprint`, not by this.
PLAN_RECORD_VERSION = "plan-record-1"
#: The record's file name inside the cache folder.
PLAN_RECORD = "plan-record.json"
#: The folders of the ``ccr`` package whose code decides a plan ("" is the package's own
#: modules: this driver, the defaults, the diagnostics); tests/test_compile.py checks that a
#: compile loads no CCR module outside them.
PLAN_SOURCES = ("", "frontend", "ir", "timeline", "optimize", "schedule")
#: The libraries whose numbers end up in a plan: another release may fit or profile differently.
PLAN_LIBRARIES = ("numpy", "networkx", "ruckig", "casadi", "rsplan")


@functools.cache
def code_fingerprint() -> str:
    """A digest of CCR's code that decides a plan (every module of :data:`PLAN_SOURCES`), of the
    Python release and the processor, and of the installed :data:`PLAN_LIBRARIES` (found, not
    imported)."""
    package = Path(__file__).resolve().parent
    digest = hashlib.sha256(PLAN_RECORD_VERSION.encode())
    for folder in PLAN_SOURCES:
        for file in sorted((package / folder).glob("*.py")):
            digest.update(f"\0{folder}/{file.name}\0".encode())
            digest.update(file.read_bytes())
    digest.update(f"\0{sys.version}\0{_machine()}".encode())
    for name in PLAN_LIBRARIES:
        digest.update(f"\0{name}\0{_library_stamp(name)}".encode())
    return digest.hexdigest()


def _machine() -> str:
    """The processor as numpy's kernels see it: where numpy dispatches to other SIMD code (an
    output folder shared between machines), a plan may differ in its last bits."""
    for module in ("numpy._core._multiarray_umath", "numpy.core._multiarray_umath"):  # numpy 2, 1
        try:
            table = importlib.import_module(module).__cpu_features__
        except (ImportError, AttributeError):
            continue
        return f"{platform.machine()}:{','.join(sorted(name for name, on in table.items() if on))}"
    return f"{platform.machine()}:?"


def _library_stamp(name: str) -> str:
    """Where a library is installed, its files' size and time, and its release as the folder of
    its package metadata names it: any reinstall or upgrade changes it (without importing it)."""
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        spec = None
    if spec is None or spec.origin is None:
        return "absent"
    origin = Path(spec.origin)
    try:
        info = origin.stat()
        home = origin.parent.parent if origin.name == "__init__.py" else origin.parent
        releases = sorted(
            entry for entry in os.listdir(home) if entry.endswith(".dist-info") and _dist_name(entry) == name
        )
    except OSError:
        return f"{origin}?"
    return f"{origin}:{info.st_size}:{info.st_mtime_ns}:{','.join(releases)}"


def _dist_name(entry: str) -> str:
    # "python_fcl-0.7.0.dist-info" -> "python_fcl"; distribution names fold "-" and "." into "_".
    return entry.split("-", 1)[0].lower().replace(".", "_")


def plan_key(script: Script, dt: float) -> str:
    """The key of the plan a script compiles to: a hex digest of everything that determines it.

    ``repr`` of the frozen IR dataclasses spells every field (floats exactly); the one field it
    leaves out, ``SrcLoc.callers``, never reaches the plan file or the diagnostics' text, and
    tests/test_compile.py checks that no other field of the script's types is left out.
    """
    digest = hashlib.sha256(code_fingerprint().encode())
    digest.update(f"\0dt={float(dt)!r}\0".encode())
    digest.update(repr(script).encode())
    return digest.hexdigest()


@dataclass(frozen=True)
class WrittenPlan:
    """What :func:`compile_to_file` wrote: the plan text's size and hash, what a report says
    about it, and the plan itself when it was compiled (``None`` when an unchanged previous
    plan file was reused)."""

    plan_bytes: int
    sha256: str
    source: str
    robots: int
    segments: int
    barriers: int
    duration: float
    diagnostics: tuple[Diagnostic, ...]
    plan: Plan | None = None

    @property
    def reused(self) -> bool:
        """Whether the plan text was copied from the previous plan file."""
        return self.plan is None

    @property
    def headline(self) -> str:
        """The ``compiled ...`` line ``ccr compile`` prints."""
        robots = f"{self.robots} robot{'s' if self.robots != 1 else ''}"
        return (
            f"compiled {self.source}: {robots}, {self.segments} segments, {self.barriers} barriers, "
            f"show time {self.duration:.2f} s"
        )


def compile_to_file(
    path: str | os.PathLike[str],
    plan_file: str | os.PathLike[str],
    dt: float = DEFAULT_DT,
    cache_dir: str | os.PathLike[str] | None = None,
    progress: Progress | None = None,
    jobs: int = 1,
    scheduler: str | None = None,
    previous: str | os.PathLike[str] | None = None,
    reuse: bool = True,
    workers: Workers | None = None,
) -> WrittenPlan:
    """Compile the script at ``path`` and write its ``plan.json`` text to ``plan_file``, as
    :func:`compile_file` would compile it.  The file is opened (emptied) only after the script
    has run, so nothing the script wrote there survives.

    With a ``cache_dir``, the plan record there describes the plan last written; ``previous``
    is the file it was written to (the ``plan.json`` this write will replace).  When ``reuse``
    is true and the script, ``dt`` and the code are those of the record, and ``previous`` still
    holds the recorded bytes, those bytes are copied and nothing is compiled.  Otherwise the
    script is compiled and the record rewritten.  ``workers``, if given, are used (and left open)
    instead of workers for ``jobs`` and ``scheduler``.
    """
    from ccr.fileio import write_chunks_into
    from ccr.frontend.runner import run_script

    with contextlib.ExitStack() as stack:
        # A scheduler is checked (and connected to) before the script runs, as compile_file does;
        # local workers cost nothing until a batch is big enough, so they wait for a miss.
        if workers is None and scheduler is not None:
            workers = stack.enter_context(_workers(jobs, scheduler))
        script = run_script(path)
        record = Path(cache_dir) / PLAN_RECORD if cache_dir is not None else None
        key = plan_key(script, dt) if record is not None else ""
        if record is not None and reuse and previous is not None:
            reused = _reuse(record, key, Path(previous), Path(plan_file))
            if reused is not None:
                return reused
        if workers is None:
            workers = stack.enter_context(_workers(jobs, None))
        from ccr.optimize import PathCache

        cache = PathCache(Path(cache_dir)) if cache_dir is not None else None
        digest = hashlib.sha256()
        if workers.parallel and workers.local:
            plan, size = _schedule_in_pool(script, dt, cache, progress, workers, Path(plan_file), digest)
        else:
            plan = compile_script(script, dt=dt, cache=cache, progress=progress, workers=workers).plan
            with open(plan_file, "wb") as handle:
                size = write_chunks_into(handle, plan.json_chunks(), digest)
    written = WrittenPlan(
        plan_bytes=size,
        sha256=digest.hexdigest(),
        source=plan.source,
        robots=len(plan.robots),
        segments=sum(len(rp.segments) for rp in plan.robots),
        barriers=len(plan.barriers),
        duration=plan.duration,
        diagnostics=tuple(plan.diagnostics),
        plan=plan,
    )
    if record is not None:
        _store_record(record, key, written)
    return written


def _schedule_in_pool(
    script: Script,
    dt: float,
    cache: PathCache | None,
    progress: Progress | None,
    workers: Workers,
    plan_file: Path,
    digest: Any,
) -> tuple[Plan, int]:
    """Compile ``script`` and write its plan text to ``plan_file``, sampling and rendering the
    robots in the pool (:func:`ccr.schedule.sample_and_render`), a group at a time.

    Sampling and rendering are a tenth of a cold compile and all of a recompile after an edit;
    in one process they are its serial tail.  The text is the same as ``Plan.json_chunks``'s: the
    head and tail come from the same plan, the robots' texts from :func:`ccr.schedule.robot_text`.
    A group is as many robots as the pool takes in one map, so the text in memory is that of a
    few robots, never the whole plan's.
    """
    from dataclasses import replace

    from ccr.fileio import write_chunks_into
    from ccr.optimize.parallel import MIN_PARALLEL
    from ccr.schedule import Plan, RobotPlan, place, sample_and_render

    timeline, motions, diagnostics = _optimized(script, cache, progress, workers)
    placement = place(timeline, motions.by_robot, dt)
    jobs = [(decl, tuple(placement.planned[decl.name]), placement.duration, dt) for decl in timeline.robots]
    robots: list[RobotPlan] = []

    def texts() -> Any:
        group = max(MIN_PARALLEL, workers.jobs)
        for start in range(0, len(jobs), group):
            chunk = jobs[start : start + group]
            for (decl, segs, _, _), (samples, text) in zip(chunk, workers.map(sample_and_render, chunk), strict=True):
                robots.append(RobotPlan(decl, segs, samples))
                yield text

    frame = Plan(
        source=timeline.source,
        dt=dt,
        duration=placement.duration,
        scene=timeline.scene,
        robots=(),
        barriers=placement.barriers,
        diagnostics=tuple(diagnostics),
    )
    with open(plan_file, "wb") as handle:
        size = write_chunks_into(handle, frame.json_chunks(robot_texts=texts()), digest)
    return replace(frame, robots=tuple(robots)), size


def _workers(jobs: int, scheduler: str | None) -> Workers:
    from ccr.optimize import Workers

    return Workers(jobs, scheduler)


def _reuse(record: Path, key: str, previous: Path, plan_file: Path) -> WrittenPlan | None:
    """The recorded plan if the record is ``key``'s and ``previous`` holds its bytes (then copied
    to ``plan_file``), else ``None``."""
    from ccr.fileio import copy_if_digest

    written = read_record(record, key)
    if written is None:
        return None
    with open(plan_file, "wb") as handle:
        if copy_if_digest(previous, handle, written.plan_bytes, written.sha256):
            return written
    return None  # the compile that follows writes plan_file anew


def _diagnostic_row(d: Diagnostic) -> list[Any]:
    # SrcLoc.function too (the JSON report leaves it out): a reused diagnostic equals the original.
    src = [[loc.file, loc.line, loc.function] for loc in d.src]
    return [d.severity, d.code, d.message, list(d.robots), d.t_start, d.t_end, src]


def _diagnostic(row: object) -> Diagnostic:
    """A diagnostic from its record row; ``ValueError`` when the row is not one."""
    if not isinstance(row, list) or len(row) != 7:
        raise ValueError("not a diagnostic")
    severity, code, message, robots, t_start, t_end, src = row
    if severity not in ("error", "warning") or not isinstance(message, str):
        raise ValueError("not a diagnostic")
    if not isinstance(robots, list) or not all(isinstance(r, str) for r in robots):
        raise ValueError("not a list of robots")
    times = [t if t is None else _number(t) for t in (t_start, t_end)]
    if not isinstance(src, list):
        raise ValueError("not a list of places")
    places = []
    for place in src:
        if not isinstance(place, list) or len(place) != 3:
            raise ValueError("not a place")
        file, line, function = place
        if not isinstance(file, str) or not _whole(line) or not (function is None or isinstance(function, str)):
            raise ValueError("not a place")
        places.append(SrcLoc(file, line, function))
    return Diagnostic(severity, code, message, tuple(robots), times[0], times[1], tuple(places))


def _number(value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"not a finite number: {value!r}")
    return float(value)


def _whole(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _record_body(key: str, written: WrittenPlan) -> str:
    return json.dumps(
        {
            "key": key,
            "plan_bytes": written.plan_bytes,
            "sha256": written.sha256,
            "source": written.source,
            "robots": written.robots,
            "segments": written.segments,
            "barriers": written.barriers,
            "duration": written.duration,
            "diagnostics": [_diagnostic_row(d) for d in written.diagnostics],
        },
        allow_nan=False,
    )


def _store_record(record: Path, key: str, written: WrittenPlan) -> None:
    """Write the record atomically; failing to write it only costs the next recompile's reuse."""
    from ccr.fileio import write_atomic

    body = _record_body(key, written)
    header = json.dumps({"v": PLAN_RECORD_VERSION, "sum": hashlib.sha256(body.encode()).hexdigest()})
    with contextlib.suppress(OSError, ValueError):
        write_atomic(record, header + "\n" + body)


def read_record(record: str | os.PathLike[str], key: str) -> WrittenPlan | None:
    """What the plan record at ``record`` says was written for ``key``; ``None`` when it is absent,
    damaged (its digest does not match), of another layout, or of another key."""
    try:
        header_text, _, body = Path(record).read_text(encoding="utf-8").partition("\n")
        header = json.loads(header_text)
        if not isinstance(header, dict) or header.get("v") != PLAN_RECORD_VERSION:
            return None
        if header.get("sum") != hashlib.sha256(body.encode()).hexdigest():
            return None
        doc = json.loads(body)
        if not isinstance(doc, dict) or doc.get("key") != key:
            return None
        counts = [doc.get(name) for name in ("plan_bytes", "robots", "segments", "barriers")]
        text = [doc.get(name) for name in ("sha256", "source")]
        if not all(_whole(n) for n in counts) or not all(isinstance(t, str) for t in text):
            return None
        diagnostics = doc.get("diagnostics")
        if not isinstance(diagnostics, list):
            return None
        return WrittenPlan(
            plan_bytes=doc["plan_bytes"],
            sha256=doc["sha256"],
            source=doc["source"],
            robots=doc["robots"],
            segments=doc["segments"],
            barriers=doc["barriers"],
            duration=_number(doc.get("duration")),
            diagnostics=tuple(_diagnostic(row) for row in diagnostics),
        )
    except (OSError, UnicodeDecodeError, ValueError):  # ValueError: JSON, or a row that is not one
        return None
