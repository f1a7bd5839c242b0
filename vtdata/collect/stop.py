"""A Ctrl-C that cannot be lost while recording.

Python raises ``KeyboardInterrupt`` wherever the main thread is when SIGINT lands. One that lands in a
``__del__`` method or a weakref callback (LeRobot's dataset writers close themselves in ``__del__``, run
by the garbage collector at any allocation) is printed as "Exception ignored" and dropped, and the
recording would go on. Inside :func:`catching`, the SIGINT handler also records the request, and
:func:`check`, called between frames and between episodes, raises it again.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

_requested = False


def _handle(_signum: int, _frame: object) -> None:
    global _requested
    _requested = True
    raise KeyboardInterrupt


@contextmanager
def catching() -> Iterator[None]:
    """Record SIGINT while the block runs (main thread only; elsewhere the block runs as it is)."""
    global _requested
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _requested = False
    previous = signal.signal(signal.SIGINT, _handle)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        _requested = False


def check() -> None:
    """Raise ``KeyboardInterrupt`` if a SIGINT arrived inside :func:`catching` (even one that was lost)."""
    if _requested:
        raise KeyboardInterrupt
