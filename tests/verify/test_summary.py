"""The --verify summary: counts, show time, barrier waits, extra lines."""

from __future__ import annotations

import pytest

from ccr.diagnostics import error, warning
from ccr.ir.robot_types import HUMAN
from ccr.schedule import Plan
from ccr.verify.summary import barrier_waits, format_summary
from tests.verify.plan_builder import barrier, make_plan, robot


def _plan() -> Plan:
    a = robot("Nille", (0.0, 1.0, 0.0), [("move", 0.9, 0.3), ("wait", 2.0)])
    b = robot("Frederik", (1.0, 1.0, 0.0), [("move", 1.65, 0.3)])
    h = robot("Mette", (-1.0, 1.0, 0.0), [("wait", 5.5)], rtype=HUMAN)
    bars = [
        barrier(0, {"Nille": 3.0, "Frederik": 5.5}, line=50),
        barrier(1, {"Nille": 7.0, "Frederik": 7.0, "Mette": 6.0}, line=60),
    ]
    return make_plan([a, b, h], barriers=bars)


def test_barrier_waits() -> None:
    first, second = barrier_waits(_plan())
    assert first.release == pytest.approx(5.5)
    assert first.last == ("Frederik",)
    assert {n: w for n, _, w in first.waits} == pytest.approx({"Nille": 2.5, "Frederik": 0.0})
    assert second.last == ("Nille", "Frederik")
    assert {n: w for n, _, w in second.waits} == pytest.approx({"Nille": 0.0, "Frederik": 0.0, "Mette": 1.0})


def test_format_summary() -> None:
    plan = _plan()
    diags = [
        error("collision", "x"),
        warning("outside-scene", "y"),
        warning("outside-scene", "z"),
    ]
    text = format_summary(plan, diags, extra_lines=["drift: Nille +/- 0.40 s"])
    lines = text.splitlines()
    assert lines[0] == "verify: 1 error, 2 warnings (collision: 1, outside-scene: 2)"
    assert lines[1] == f"show time: {plan.duration:.2f} s (2 robots and 1 human performer)"
    assert lines[2] == "barriers: 2"
    assert lines[3] == (
        "  show.py:50: synchronize(Nille, Frederik) released at 5.50 s; "
        "Nille waits 2.50 s for Frederik"
    )
    assert lines[4].endswith("Mette waits 1.00 s for Nille and Frederik")
    assert lines[-1] == "drift: Nille +/- 0.40 s"


def test_clean_summary() -> None:
    plan = make_plan([robot("Nille", (0.0, 1.0, 0.0), [("wait", 1.0)])])
    assert format_summary(plan, []) == "verify: 0 errors, 0 warnings\nshow time: 1.00 s (1 robot)"
