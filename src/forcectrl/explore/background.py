"""Runs in a worker thread for a served explorer: how a thread's result reaches the page
(:func:`_scheduler`), a run stopped by a newer change (:class:`_Superseded`), and when a
change goes to a thread at all (:data:`_LONG`)."""

from __future__ import annotations

from typing import Any

#: joint-samples of a run (samples x joints) past which a served change runs in a thread
_LONG = 200_000


def _scheduler(doc: Any) -> Any:
    """``schedule(fn)``: ``fn`` runs on the page's next tick, from any thread. For a served
    page it is handed to the page's event loop first (``IOLoop.add_callback``, thread-safe,
    wakes the loop), which puts it on the document's next tick; a document without a
    session (a test's) takes it directly. Call this on the loop's own thread (where the
    page's callbacks run), so that it finds the page's loop."""
    if getattr(doc, "session_context", None) is None:
        return doc.add_next_tick_callback
    from tornado.ioloop import IOLoop

    loop = IOLoop.current()
    return lambda fn: loop.add_callback(doc.add_next_tick_callback, fn)


class _Superseded(Exception):
    """A run stopped in flight: a newer change came."""


#: what the page says while a change of the compiled structure compiles
_COMPILING = ("compiling the closed loop for this structure (once: later runs of it reuse "
              "it) ...")
