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

from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ccr.diagnostics import Diagnostic

if TYPE_CHECKING:
    from ccr.compile import CompileResult
    from ccr.verify.timing import TimingReport


@dataclass(frozen=True)
class Verdict:
    """What ``--verify`` found: diagnostics (sorted by time) and the printed summary."""

    diagnostics: tuple[Diagnostic, ...]
    summary: str
    #: The summary as data, for ``--report``: counts, show time (planned and under drift) and
    #: per barrier the release and each robot's wait.
    summary_data: dict[str, Any] = field(default_factory=dict)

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
    from ccr.verify.summary import barrier_waits, format_summary
    from ccr.verify.timing import analyze_timing

    plan = result.plan
    found: list[Diagnostic] = []
    found.extend(check_geometry(plan, clearance=clearance))
    found.extend(check_limits(plan))
    timing = analyze_timing(plan, result.timeline, drift=drift, clearance=clearance)
    found.extend(timing.diagnostics)
    if uppaal is not None or tchecker is not None:
        _export(result, timing, uppaal, tchecker)
    found.sort(key=lambda d: (d.t_start if d.t_start is not None else -1.0, d.code))
    timing_lines = timing.summary_lines()
    # The first line bounds the whole show; the rest are per barrier and read as its details.
    timing_lines = timing_lines[:1] + ["  " + line for line in timing_lines[1:]]
    everything = list(plan.diagnostics) + found
    summary = format_summary(plan, everything, timing_lines)
    net = timing.network
    data: dict[str, Any] = {
        "counts": {sev: Counter(d.severity for d in everything).get(sev, 0) for sev in ("error", "warning")},
        "duration": plan.duration,
        "duration_under_drift": [net.earliest.finish, net.latest.finish],
        "drift": drift,
        "barriers": [
            {
                "src": bw.src.to_json() if bw.src else None,
                "release": bw.release,
                "waited_for": list(bw.last),
                "waits": {name: wait for name, _, wait in bw.waits},
            }
            for bw in barrier_waits(plan)
        ],
    }
    return Verdict(tuple(found), summary, data)


def _export(
    result: CompileResult, timing: TimingReport, uppaal: Path | None, tchecker: Path | None
) -> None:
    """Write the exports from the network the analysis already built (built once for both)."""
    from ccr.fileio import write_atomic
    from ccr.verify.tchecker import tchecker_text
    from ccr.verify.uppaal import build_ta_model, uppaal_xml

    model = build_ta_model(timing.network, timing.conflicts)
    if uppaal is not None:
        write_atomic(uppaal, uppaal_xml(model))
    if tchecker is not None:
        write_atomic(tchecker, tchecker_text(model))
