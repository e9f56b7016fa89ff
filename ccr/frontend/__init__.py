"""The CCRScript frontend: the vocabulary, the recorder, and running a script into a ``Script``."""

from ccr.frontend.runner import run_script, run_source

__all__ = ["run_script", "run_source"]
