"""A user's Ctrl-C is never lost.

Python turns SIGINT into a ``KeyboardInterrupt`` raised in the main thread, where any code
on the way could swallow it (a library that catches it and retries, a ``finally`` that
raises something else). The command lines install :func:`watching`: SIGINT still raises
``KeyboardInterrupt``, and it is also remembered, so that :func:`check` refuses to commit
outputs (:func:`forcectrl.io.outputs.write_folder` calls it before anything is put in
place) and the command still exits 130 however the exception fared.

Examples
--------
>>> from forcectrl.io import interrupt
>>> with interrupt.watching():
...     interrupt.interrupted()
False
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType

__all__ = ["check", "interrupted", "watching"]

_SEEN = threading.Event()


def _handler(signum: int, frame: FrameType | None) -> None:
    _SEEN.set()
    raise KeyboardInterrupt


def interrupted() -> bool:
    """Whether a SIGINT arrived while :func:`watching`."""
    return _SEEN.is_set()


def check() -> None:
    """Raise ``KeyboardInterrupt`` if a SIGINT arrived (and was swallowed since)."""
    if _SEEN.is_set():
        raise KeyboardInterrupt


@contextlib.contextmanager
def watching() -> Iterator[None]:
    """Within the block (main thread only; elsewhere a no-op), SIGINT raises
    ``KeyboardInterrupt`` and is remembered; the previous handler is restored after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _SEEN.clear()
    previous = signal.getsignal(signal.SIGINT)
    if previous is signal.SIG_IGN:  # a parent asked for SIGINT to be ignored: keep that
        yield
        return
    signal.signal(signal.SIGINT, _handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
