"""SIGTERM and SIGHUP stop fmuloop as Ctrl-C does.

A batch scheduler or ``timeout`` sends SIGTERM, a closed terminal SIGHUP; by default either
ends Python at once, leaving half-written results. Inside ``stop_signals()`` (the command line
around every command, ``RunSession.run`` around a run of the Python API) each raises
``StopSignal``, a ``KeyboardInterrupt``: whatever handles Ctrl-C (a run publishing complete
files with status ``interrupted``, a sweep stopping its variants and writing its summary, a
tune keeping its history) handles them too. A signal whose handler is not the default (ignored
under ``nohup``, or a host's own handler, e.g. a Dask worker's) is left alone.
"""
from __future__ import annotations

import os
import signal
import threading
from contextlib import contextmanager

__all__ = ["StopSignal", "put_off", "signal_name", "stop_signals"]

_HANDLED = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n))


class StopSignal(KeyboardInterrupt):
    """A stop signal (SIGTERM, SIGHUP) received as an interrupt; ``name`` is its name."""

    def __init__(self, signum: int):
        super().__init__(signal_name(signum))
        self.signum, self.name = signum, signal_name(signum)


def signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def put_off(signum: int, frame) -> bool:
    """Inside the import machinery an exception raised by a signal handler can land in one of
    its callbacks, which Python ignores (printing it), and the stop would be lost: there, send
    the signal again a moment later, to be taken outside it, and say so (True)."""
    if frame is not None and frame.f_code.co_filename.startswith("<frozen importlib"):
        threading.Timer(0.02, os.kill, (os.getpid(), signum)).start()
        return True
    return False


def _raise(signum, frame):
    """Raise ``StopSignal`` (outside the import machinery: ``put_off``)."""
    if not put_off(signum, frame):
        raise StopSignal(signum)


@contextmanager
def stop_signals():
    """SIGTERM and SIGHUP raise ``StopSignal`` inside the block (main thread only; nested
    uses keep the outer one)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {}
    for sig in _HANDLED:
        if signal.getsignal(sig) is signal.SIG_DFL:
            old[sig] = signal.signal(sig, _raise)
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def how_interrupted(err: BaseException | None) -> str:
    """' by SIGTERM' for a ``StopSignal``, '' for Ctrl-C: the words after 'interrupted'."""
    return f" by {err.name}" if isinstance(err, StopSignal) else ""
