"""Holding Ctrl-C and the stop signals back while a write completes.

``sigint_deferred()`` blocks SIGINT (Ctrl-C), SIGTERM (a supervisor, a batch scheduler,
``timeout``) and SIGHUP (a closed terminal) in the calling thread for the duration of the
block: a chunk of rows, a manifest, a lock is written whole, and the signal is taken right
after. ``STOP_SIGNALS`` are those signals.
"""
from __future__ import annotations

import signal
from contextlib import contextmanager

__all__ = ["STOP_SIGNALS", "sigint_deferred"]

#: the signals that stop a run as Ctrl-C does (a batch scheduler, ``timeout``, a closed terminal)
STOP_SIGNALS = frozenset(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP")
                         if hasattr(signal, n))


@contextmanager
def sigint_deferred():
    """Defer SIGINT, SIGTERM and SIGHUP while the block runs, so the bookkeeping of what was
    written stays consistent; the exception is raised right after. No-op where
    ``pthread_sigmask`` does not exist."""
    mask = getattr(signal, "pthread_sigmask", None)
    if mask is None:
        yield
        return
    old = mask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        mask(signal.SIG_SETMASK, old)
