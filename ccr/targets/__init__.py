"""Back ends that read a Plan (see DESIGN.md): simulator, EV3, MCAP, web view, the timed script.

Implemented: ``mcap`` (``ccr export mcap``: Foxglove logs, docs/mcap.md) and ``annotate``
(``ccr annotate``: the script with its timing, docs/annotate.md). Each subpackage's docstring says
what it owns; its ``command`` module holds its command-line side.
"""
