"""The child of a supervised run (supervise.py forks it): dies with its parent, ends at once
with the status an FMU's ``exit()`` gave, takes Ctrl-C, SIGTERM (its supervisor stopping it)
and SIGHUP once each (so the stop that follows, publishing the results, is not cut short),
writes its Python stack to the fault pipe on a crash, runs the diagram and reports the result
or the exception through the pipe."""
from __future__ import annotations

import faulthandler
import os
import signal
import sys
import tempfile

from fmuloop.errors import FmuloopError
from fmuloop.runner.app.run_pipe import Heartbeat, packed, send
from fmuloop.runner.app.stop_signals import StopSignal, put_off

__all__ = ["Terminated", "child_main"]

_ON_EXIT = []          # the child's on_exit callback, kept alive


class Terminated(FmuloopError):
    """The child was asked to stop (SIGTERM from its supervisor)."""


_SIGNALLED = set()


def _once(make):
    """A handler raising ``make(signum)`` at the first signal and ignoring later ones (so the
    stop that follows, publishing the results, is not cut short)."""
    def handler(signum, frame):
        if signum not in _SIGNALLED and not put_off(signum, frame):
            _SIGNALLED.add(signum)
            raise make(signum)
    return handler


def die_with_parent(parent: int, sig: int = signal.SIGKILL) -> None:
    """Linux: ``sig`` to this process when its parent ``parent`` dies (no orphaned, hung
    runs); gone at once if the parent died already."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            ctypes.CDLL(None, use_errno=True).prctl(1, int(sig))  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:
        os._exit(1)


def _exit_as_asked() -> None:
    """glibc: an ``exit(n)`` inside an FMU ends the child at once with status ``n`` (C stdio
    flushed first): the exit handlers the child inherited from its parent run no more, since
    some abort in a forked process (a PythonFMU's C++ destructors throw), which would turn the
    exit code into SIGABRT. Handlers of libraries loaded in the child (the FMU's) run before."""
    import ctypes
    try:
        libc = ctypes.CDLL(None)
        on_exit, fflush = libc.on_exit, libc.fflush
    except (OSError, AttributeError):
        return

    @ctypes.CFUNCTYPE(None, ctypes.c_int, ctypes.c_void_p)
    def handler(status, arg):
        fflush(None)
        os._exit(status)
    _ON_EXIT.append(handler)
    on_exit(handler, None)


def child_main(session, c, rows, w: int, fw: int, tmp: str, parent: int) -> None:
    """The forked child of a supervised run of the compiled diagram ``c`` (``session`` a
    ``RunSession``): run it into ``rows`` (the shared chunk), report through the pipe ``w``,
    faulthandler into ``fw``; never returns."""
    code = 1
    try:
        die_with_parent(parent)
        _exit_as_asked()
        signal.signal(signal.SIGINT, _once(lambda sig: KeyboardInterrupt()))
        signal.signal(signal.SIGTERM, _once(lambda sig: Terminated(
            "stopped by its supervisor (SIGTERM)")))
        if hasattr(signal, "SIGHUP") and signal.getsignal(signal.SIGHUP) is not \
                signal.SIG_IGN:
            signal.signal(signal.SIGHUP, _once(StopSignal))
        os.set_blocking(fw, False)   # a full fault pipe loses text, never hangs the child
        faulthandler.enable(file=fw, all_threads=False)
        tempfile.tempdir = tmp
        hb = Heartbeat(w)
        try:
            res = session.run_compiled(c, hb, rows)
            data = (res.t, res.signals) if session.out is None else None
            send(w, ("done", {"metrics": res.metrics, "files": [str(f) for f in res.files],
                               "wall": res.wall_time, "steps": res.steps, "t_end": res.t_end,
                               "events": res.events, "notes": res.notes,
                               "terminated": res.terminated, "data": data,
                               "backend": res.backend, "profile": res.profile,
                               "plots": res.plots, "solve": res.solve}))
            code = 0
        except BaseException as err:  # noqa: BLE001 -- reported to the parent
            send(w, ("failed", packed(err)))
            code = 0
    except BaseException:  # noqa: BLE001 -- the pipe is gone: nothing left to tell
        pass
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)
