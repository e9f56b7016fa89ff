"""The timed script (``ccr annotate``): the script with each line's planned times as a comment.

``annotate_source(source, plan, file)`` returns the annotated text; ``strip_annotations(source)``
removes the comments again. See ``docs/annotate.md``.
"""

from ccr.targets.annotate.annotate import MARK, annotate_source, format_timing, line_timings, strip_annotations

__all__ = ["MARK", "annotate_source", "format_timing", "line_timings", "strip_annotations"]
