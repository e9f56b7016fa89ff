"""Back ends that consume ``plan.json`` (see DESIGN.md): simulator, EV3, MCAP, web view.

None is implemented yet; each subpackage's docstring says what it will own. The plan format they
will read is fixed and documented in ``docs/plan-format.md``.
"""
