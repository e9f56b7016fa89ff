"""Test-wide settings.

Under CI (``CI`` set, as .ci/run's runner does) Hypothesis is derandomised: the same examples
every run, so a landing never depends on luck, and no per-example deadline on a shared machine.
Locally it explores new examples each run, which is how it finds bugs.
"""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
settings.register_profile("dev", deadline=None)
settings.load_profile("ci" if os.environ.get("CI") else os.environ.get("HYPOTHESIS_PROFILE", "dev"))
