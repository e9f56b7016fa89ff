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
    robot_text,
    sample_times,
)
from ccr.schedule.schedule import Placement, SampleJob, event_times, place, sample_and_render, schedule

__all__ = [
    "PLAN_FORMAT",
    "PLAN_VERSION",
    "Placement",
    "Plan",
    "PlanFileError",
    "PlannedBarrier",
    "PlannedSegment",
    "RobotPlan",
    "SampleJob",
    "Samples",
    "evaluate_robot",
    "event_times",
    "load_plan",
    "place",
    "plan_from_json",
    "robot_text",
    "sample_and_render",
    "sample_times",
    "schedule",
]
