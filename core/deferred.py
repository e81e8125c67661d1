"""Holding Ctrl-C and the stop signals back while a write completes.

``sigint_deferred()`` defers SIGINT (Ctrl-C), SIGTERM (a supervisor, a batch scheduler,
``timeout``) and SIGHUP (a closed terminal) for the duration of the block: a chunk of rows, a
manifest, a lock is written whole, and the signal is taken right after. In the main thread
the handlers themselves are swapped for one that only notes the signal: blocking a signal
(``pthread_sigmask``) holds it back from the calling thread only, and the kernel may hand it
to any other thread of the process (numpy's, a library's), whose delivery still makes Python
run the handler in the main thread. The noted signal is then passed to the handler that was
installed before, once the block ends. ``STOP_SIGNALS`` are those signals.

The calls go to ``_signal``, the C module under ``signal``: ``signal``'s wrappers turn every
number and handler into an enum and back, which made one deferral cost ~35 us, and a recorder
defers once per chunk of rows (~4 us now).
"""
from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

try:
    import _signal as _sig           # CPython's C module: no enum round trips
except ImportError:                  # pragma: no cover - other interpreters
    _sig = signal

__all__ = ["STOP_SIGNALS", "sigint_deferred"]

#: the signals that stop a run as Ctrl-C does (a batch scheduler, ``timeout``, a closed terminal)
STOP_SIGNALS = frozenset(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP")
                         if hasattr(signal, n))
_NUMBERS = frozenset(int(s) for s in STOP_SIGNALS)

_depth = 0
_pending: list = []


def _note(signum, frame) -> None:
    _pending.append((signum, frame))


@contextmanager
def sigint_deferred():
    """Defer SIGINT, SIGTERM and SIGHUP while the block runs, so the bookkeeping of what was
    written stays consistent; the first of them is handled right after (its handler raises
    ``KeyboardInterrupt``, a ``StopSignal``, ...). Nested blocks defer to the outermost."""
    global _depth
    mask = getattr(_sig, "pthread_sigmask", None)
    old_mask = mask(_sig.SIG_BLOCK, _NUMBERS) if mask is not None else None
    if threading.current_thread() is not threading.main_thread() or _depth:
        _depth += threading.current_thread() is threading.main_thread()
        try:
            yield
        finally:
            if threading.current_thread() is threading.main_thread():
                _depth -= 1
            if old_mask is not None:
                mask(_sig.SIG_SETMASK, old_mask)
        return
    old = {}
    for sig in _NUMBERS:
        handler = _sig.getsignal(sig)
        if callable(handler):
            old[sig] = _sig.signal(sig, _note)
    _depth = 1
    try:
        yield
    finally:
        _depth = 0
        for sig, handler in old.items():
            _sig.signal(sig, handler)
        if old_mask is not None:
            mask(_sig.SIG_SETMASK, old_mask)         # a blocked signal arrives here (noted)
        pending = _pending[:1]
        _pending.clear()
        for signum, frame in pending:
            handler = old.get(signum)
            if callable(handler):
                handler(signum, frame)
