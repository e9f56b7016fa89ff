"""The schedule stage: ``schedule(timeline, motions) -> Plan``: absolute times, barrier releases,
uniform samples and wheel tables; ``Plan`` is the hand-over every later stage and target reads,
in memory or loaded back from ``plan.json`` with :func:`load_plan`."""

from ccr.schedule.load import PlanFileError, load_plan, plan_from_json
from ccr.schedule.plan import (
    PLAN_FORMAT,
    PLAN_VERSION,
    Plan,
    PlannedBarrier,
    PlannedSegment,
    RobotPlan,
    Samples,
    evaluate_robot,
    sample_times,
)
from ccr.schedule.schedule import event_times, schedule

__all__ = [
    "PLAN_FORMAT",
    "PLAN_VERSION",
    "Plan",
    "PlanFileError",
    "PlannedBarrier",
    "PlannedSegment",
    "RobotPlan",
    "Samples",
    "evaluate_robot",
    "event_times",
    "load_plan",
    "plan_from_json",
    "sample_times",
    "schedule",
]
