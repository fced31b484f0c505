"""Ctrl-C / SIGTERM as a request to stop at the next safe point.

Python's default turns Ctrl-C into a ``KeyboardInterrupt`` wherever the main thread happens to be: halfway
through storing an episode, a counter already raised and its progress row not yet written, and the checkpoint
saved on the way out then holds that torn state. Here a signal only sets an event; the loop that owns the
work checks it between units of work (an episode, a callback, a message). A second signal stops at once
(``KeyboardInterrupt``) where ``second_forces``: a stuck loop is still stoppable from the keyboard.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextmanager
def stop_on_signals(stop: threading.Event | None = None, *, second_forces: bool = True) -> Iterator[threading.Event]:
    """SIGINT / SIGTERM set the yielded event while the block runs; the previous handlers come back after.
    Handlers can only be set from the main thread: elsewhere the event is only set by whoever else holds it.
    SIGINT is caught even where the process started with it ignored (a shell's background job)."""
    stop = stop if stop is not None else threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return

    def request(signum: int, frame: object) -> None:
        if stop.is_set() and second_forces:
            raise KeyboardInterrupt
        stop.set()

    previous = {sig: signal.signal(sig, request) for sig in STOP_SIGNALS}
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
