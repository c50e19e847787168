"""SIGTERM / SIGINT for the platform's server processes.

A handler must not call ``threading.Event.set()`` (or anything that takes a lock) itself:
Python runs it in the main thread between two bytecodes, and when that thread is inside
``Event.wait()`` with the event's condition lock held (entering or leaving the wait) the
``set()`` blocks on that lock forever -- a server that no longer stops on SIGTERM (seen:
the stand-in robot, gdb: the main thread in ``lock.acquire`` inside the signal handler).
:func:`on_stop_signals` runs the stop in a thread of its own instead.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable

__all__ = ["on_stop_signals"]


def on_stop_signals(stop: Callable[[], None]) -> None:
    """Call ``stop()`` from a new thread on SIGTERM and SIGINT (main thread only)."""

    def handler(signum, _frame) -> None:
        threading.Thread(target=stop, name=f"stop-on-{signum}", daemon=True).start()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
