"""Verification: ``verify(result) -> Verdict``: geometry, physical limits and timing drift.

- geometry (``geometry.py``, python-fcl): robot against robot at the same time (``collision``,
  error), forbidden areas (``forbidden-area``) and stage edges (``outside-scene``), warnings;
- limits (``limits.py``): speeds, accelerations and curvature beyond the robot type (``limit``);
- timing (``timing.py``, temporal networks and zones): places where robots that miss each other
  in the plan can meet when segments run early or late (``drift-collision``), and show-time bounds;
- exports of the timing model for UPPAAL and TChecker.

Heavy dependencies are imported inside :func:`verify`, so importing this package stays cheap.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from ccr.diagnostics import Diagnostic

if TYPE_CHECKING:
    from ccr.compile import CompileResult


@dataclass(frozen=True)
class Verdict:
    """What ``--verify`` found: diagnostics (sorted by time) and the printed summary."""

    diagnostics: tuple[Diagnostic, ...]
    summary: str

    @property
    def ok(self) -> bool:
        """True when nothing is an error."""
        return not any(d.severity == "error" for d in self.diagnostics)


def verify(
    result: CompileResult,
    clearance: float = 0.0,
    drift: float = 0.05,
    uppaal: Path | None = None,
    tchecker: Path | None = None,
) -> Verdict:
    """Check a compiled show; optionally export the timing model for outside model checkers."""
    from ccr.verify.geometry import check_geometry
    from ccr.verify.limits import check_limits
    from ccr.verify.summary import format_summary
    from ccr.verify.timing import analyze_timing

    plan = result.plan
    found: list[Diagnostic] = []
    found.extend(check_geometry(plan, clearance=clearance))
    found.extend(check_limits(plan))
    timing = analyze_timing(plan, result.timeline, drift=drift, clearance=clearance)
    found.extend(timing.diagnostics)
    if uppaal is not None or tchecker is not None:
        _export(result, timing, drift, uppaal, tchecker)
    found.sort(key=lambda d: (d.t_start if d.t_start is not None else -1.0, d.code))
    timing_lines = timing.summary_lines()
    # The first line bounds the whole show; the rest are per barrier and read as its details.
    timing_lines = timing_lines[:1] + ["  " + line for line in timing_lines[1:]]
    summary = format_summary(plan, list(plan.diagnostics) + found, timing_lines)
    return Verdict(tuple(found), summary)


def _export(
    result: CompileResult, timing: object, drift: float, uppaal: Path | None, tchecker: Path | None
) -> None:
    from ccr.verify.tchecker import export_tchecker
    from ccr.verify.uppaal import export_uppaal

    conflicts = getattr(timing, "conflicts", ())
    if uppaal is not None:
        export_uppaal(result.plan, result.timeline, drift, conflicts, uppaal)
    if tchecker is not None:
        export_tchecker(result.plan, result.timeline, drift, conflicts, tchecker)
