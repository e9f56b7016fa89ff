"""The Ctrl-C tests' children take SIGINT whatever disposition the test run inherited."""

from __future__ import annotations

import signal
import subprocess
import sys

from tests.targets.ev3.children import interruptible_children

_SHOW = "import signal; print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)"


def _child_handles_sigint() -> bool:
    done = subprocess.run([sys.executable, "-c", _SHOW], capture_output=True, text=True, timeout=60, check=True)
    return done.stdout.strip() == "True"


def test_a_child_takes_sigint_even_when_the_test_run_ignores_it() -> None:
    # A run started in the background by a non-interactive shell ignores SIGINT, and so would
    # every child it starts: the Ctrl-C tests' SIGINT then did nothing (they exited 0).
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        assert not _child_handles_sigint()  # what the Ctrl-C tests' children used to inherit
        with interruptible_children():
            assert _child_handles_sigint()
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN  # put back as it was
    finally:
        signal.signal(signal.SIGINT, previous)
