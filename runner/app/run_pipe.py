"""The pipe between a supervised run's child and its parent (supervise.py): length-prefixed
pickles, written whole (Ctrl-C and SIGTERM wait), read back in order: ``published``, then
``done`` or ``failed``. What each flush wrote travels in shared memory (``Heartbeat.flushed``)."""
from __future__ import annotations

import os
import pickle
import struct
import traceback

from fmuloop.runner.results.atomic import sigint_deferred

__all__ = ["Heartbeat", "frames", "packed", "read_rest", "send"]

_HEADER = struct.Struct("<Q")


def send(fd: int, msg) -> None:
    """One length-prefixed pickle; Ctrl-C and SIGTERM wait until it is whole in the pipe."""
    data = pickle.dumps(msg, protocol=pickle.HIGHEST_PROTOCOL)
    view = memoryview(_HEADER.pack(len(data)) + data)
    with sigint_deferred():
        while view:
            view = view[os.write(fd, view):]


def frames(buf: bytearray):
    """Pop the complete messages off the front of ``buf`` (a garbled stream ends it)."""
    while len(buf) >= _HEADER.size:
        (n,) = _HEADER.unpack_from(buf)
        if len(buf) < _HEADER.size + n:
            return
        try:
            msg = pickle.loads(bytes(buf[_HEADER.size:_HEADER.size + n]))
        except Exception:  # noqa: BLE001 -- cannot happen with whole frames; stop reading
            buf.clear()
            return
        del buf[:_HEADER.size + n]
        yield msg


def packed(err: BaseException) -> tuple:
    """An exception for the parent: itself if it survives pickling (every ``FmuloopError``
    does), its type name, message and traceback text."""
    text = "".join(traceback.format_exception(type(err), err, err.__traceback__))
    try:
        blob = pickle.dumps(err)
        pickle.loads(blob)
    except Exception:  # noqa: BLE001 -- an unpicklable exception travels as text
        blob = None
    return blob, type(err).__name__, str(err), text


class Heartbeat:
    """The child's side of the pipe, handed to ``run_compiled``."""

    def __init__(self, fd: int):
        self.fd = fd

    def flushed(self, rec, metrics) -> None:
        """After a flush of ``rec``: what reached the file, and the state of ``metrics``
        (from which the parent continues over the rows it finds after the child died), as
        the flush mark in the memory shared with the parent (``StepRows.mark``), not through
        the pipe: a pickle and a pipe write per flush took 0.5-4.6 ms a flush of 2000
        compiled steps on a busy 2-core machine (the write wakes the parent, which takes the
        child's core), the mark ~30 us."""
        rec.step_rows.mark(rec.steps, rec.last_step, rec.last_t, rec.rows_written,
                           metrics.state())

    def published(self, files) -> None:
        send(self.fd, ("published", [str(f) for f in files]))


def read_rest(fd: int) -> str:
    """What the child's faulthandler wrote (the pipe's writers are gone)."""
    os.set_blocking(fd, False)
    chunks = []
    try:
        while data := os.read(fd, 1 << 16):
            chunks.append(data)
    except BlockingIOError:
        pass
    return b"".join(chunks).decode("utf-8", "replace")
