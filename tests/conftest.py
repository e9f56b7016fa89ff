"""Test-wide settings: Hypothesis profiles.

- ``dev`` (the default locally): new random examples every run, which is how properties find
  bugs; no per-example deadline (compiles vary with the machine's load).
- ``ci`` (chosen when ``CI`` is set, as .ci/run's runner does): derandomised, so a landing never
  depends on luck, and failing examples are printed as blobs to reproduce them.
- ``thorough``: ten times the examples of every property (``max_examples`` 1000 instead of 100;
  the script-generating properties scale with it through ``tests.scripts_gen.examples``), for a
  run before a release: ``pytest --hypothesis-profile=thorough`` (add ``-m ''`` for the slow ones).

``HYPOTHESIS_PROFILE=NAME`` chooses a profile as well; ``--hypothesis-profile`` wins over both.
"""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("dev", deadline=None, max_examples=100)
settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True, max_examples=100)
settings.register_profile("thorough", deadline=None, max_examples=1000)
settings.load_profile("ci" if os.environ.get("CI") else os.environ.get("HYPOTHESIS_PROFILE", "dev"))
