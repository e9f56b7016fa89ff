"""Foxglove MCAP logs of a plan, and of recorded runs against it (``ccr export mcap``).

``show_of(plan)`` gathers what to draw, ``write_mcap(show, path)`` writes the
file, ``foxglove_layout(show)`` the layout beside it. See ``docs/mcap.md``.
"""

from ccr.targets.mcap.layout import foxglove_layout, layout_text
from ccr.targets.mcap.show import Show, ShowInputError, Track, show_from_document, show_of, with_executed
from ccr.targets.mcap.writer import mcap_bytes, show_messages, write_mcap

__all__ = [
    "Show",
    "ShowInputError",
    "Track",
    "foxglove_layout",
    "layout_text",
    "mcap_bytes",
    "show_from_document",
    "show_messages",
    "show_of",
    "with_executed",
    "write_mcap",
]
