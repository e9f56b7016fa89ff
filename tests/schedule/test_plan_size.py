"""The show-size check: a plan over the documented size is refused before its samples exist."""

from __future__ import annotations

import pytest

from ccr.compile import compile_source
from ccr.defaults import MAX_SAMPLES_PER_ROBOT, MAX_SHOW_SECONDS
from ccr.diagnostics import CCRError
from ccr.schedule.schedule import check_plan_size

SHOW = (
    "from ccr import *\nscene(width=10, depth=5)\n"
    'nille = robot("Nille", color(255, 128, 128))\ninitialPose(nille, 0, 1, north)\nmove(nille, 1)\n'
)


@pytest.mark.parametrize(
    ("duration", "dt", "needle"),
    [
        (100.0, 1e-5, "10,000,002 samples"),
        (5.0, 1e-9, "5,000,000,002 samples"),
        (MAX_SHOW_SECONDS + 1, 0.02, f"at most {MAX_SHOW_SECONDS:g} s"),
        (1e12, 0.02, "1e+12 s"),
    ],
    ids=["small-dt", "tiny-dt", "just-too-long", "far-too-long"],
)
def test_oversized_plans_are_refused_saying_how_big(duration: float, dt: float, needle: str) -> None:
    with pytest.raises(CCRError) as info:
        check_plan_size(duration, dt, {})
    (diag,) = info.value.diagnostics
    assert diag.code == "script-error"
    assert needle in diag.message, diag.message


@pytest.mark.parametrize(
    ("duration", "dt"),
    [(MAX_SHOW_SECONDS, 0.02), ((MAX_SAMPLES_PER_ROBOT - 2) * 0.001, 0.001), (0.0, 0.02)],
    ids=["four-hours", "exactly-the-sample-limit", "empty"],
)
def test_plans_within_the_limits_pass(duration: float, dt: float) -> None:
    check_plan_size(duration, dt, {})


def test_many_robots_share_the_total() -> None:
    """Twenty robots for four hours at the default step: 14.4 million samples, over the total."""
    planned: dict[str, tuple[()]] = {f"R{i}": () for i in range(20)}
    with pytest.raises(CCRError) as info:
        check_plan_size(MAX_SHOW_SECONDS, 0.02, planned)
    assert "20 robots" in info.value.diagnostics[0].message
    check_plan_size(MAX_SHOW_SECONDS, 0.02, dict(list(planned.items())[:10]))


def test_the_check_runs_before_sampling() -> None:
    """With dt = 1e-9 sampling would need 40 GB per array; the refusal must come first and fast."""
    with pytest.raises(CCRError) as info:
        compile_source(SHOW, "show.py", dt=1e-9)
    assert "use a larger --dt" in info.value.diagnostics[0].message
