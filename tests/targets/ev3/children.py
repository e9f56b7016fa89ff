"""Child processes that a test interrupts the way a terminal does (SIGINT: Ctrl-C)."""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator


@contextlib.contextmanager
def interruptible_children() -> Iterator[None]:
    """Children started in the block take SIGINT as Ctrl-C in a terminal (KeyboardInterrupt).

    A child inherits an *ignored* SIGINT: a test run started in the background by a
    non-interactive shell (``cmd &``), under ``nohup`` or by some CI runners has it so, and Python
    then installs no KeyboardInterrupt handler, so a test's SIGINT would do nothing and the child
    would play its show to the end. A signal with a handler is reset to its default at ``exec``:
    a Python handler here, for the time of the ``Popen``, gives the child the default.
    """
    if threading.current_thread() is not threading.main_thread():
        yield  # only the main thread may set handlers; its children inherit what it has
        return
    previous = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        if previous is not None:  # None: a handler set outside Python, which cannot be put back
            signal.signal(signal.SIGINT, previous)
