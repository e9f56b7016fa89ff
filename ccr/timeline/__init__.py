"""The lowering stage: ``lower(script) -> Timeline``, one chain of segments per robot joined by
barrier nodes (a networkx DiGraph), with every pose computed exactly."""

from ccr.timeline.lower import lower
from ccr.timeline.timeline import Timeline

__all__ = ["Timeline", "lower"]
