"""Atomic file writes: a temporary file in the target's folder, then ``os.replace``.

Readers see the old file or the complete new one, never a partial one. ``write_atomic`` is the
one writer (``write_bytes_atomic``, ``write_text_atomic``, ``write_json_atomic``, the NPZ/MAT
exports of the recorder and the figures of ``plots.py``/``drawing.py`` all go through it);
``temp_next_to`` gives the temporary file; ``sigint_deferred`` holds Ctrl-C back while a
bookkeeping-critical write runs.
"""
from __future__ import annotations

import json
import math
import os
import signal
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, BinaryIO, Callable

import numpy as np

from fmuloop.errors import OutputError

__all__ = ["write_atomic", "write_bytes_atomic", "write_text_atomic", "write_json_atomic",
           "temp_next_to", "unlink_quiet", "sigint_deferred", "remove_temp_files", "create_new",
           "STOP_SIGNALS"]

#: the signals that stop a run as Ctrl-C does (a batch scheduler, ``timeout``, a closed terminal)
STOP_SIGNALS = frozenset(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP")
                         if hasattr(signal, n))

_UMASK = os.umask(0o022)
os.umask(_UMASK)


def temp_next_to(path: Path, suffix: str = ".part") -> tuple[int, str]:
    """``mkstemp`` in the folder of ``path`` (same file system, so ``os.replace`` is atomic),
    with the usual permissions (0666 & ~umask, not mkstemp's 0600)."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)
    except (AttributeError, OSError):
        pass
    return fd, tmp


def create_new(path: Path) -> BinaryIO:
    """A new, empty file at ``path`` open for binary writing: whatever was there is removed
    first (a symbolic link is removed, never written through)."""
    unlink_quiet(path)
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
    return os.fdopen(os.open(path, flags, 0o666), "wb")


def unlink_quiet(p: str | os.PathLike) -> None:
    """``os.unlink``, ignoring a file that is already gone (or cannot be removed)."""
    try:
        os.unlink(p)
    except OSError:
        pass


def remove_temp_files(folder: str | os.PathLike) -> list[Path]:
    """Remove the temporary files ``temp_next_to`` made in ``folder`` (``.<name>.*.part``)
    that a process which died mid-write left behind; return them."""
    gone = []
    for p in Path(folder).glob(".*.part"):
        unlink_quiet(p)
        gone.append(p)
    return gone


def write_atomic(path: str | os.PathLike, writer: Callable[[BinaryIO], Any]) -> Path:
    """Create the folder of ``path``, call ``writer(f)`` on a binary temporary file next to it,
    fsync, and ``os.replace`` it onto ``path``. On any failure (also Ctrl-C) the temporary file
    is removed and ``path`` is left as it was; an ``OSError`` (folder not creatable, disk
    full, name too long, ...) becomes an ``OutputError`` naming the file."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = temp_next_to(path)
    except OSError as err:
        raise _output_error(path, err) from err
    try:
        with os.fdopen(fd, "wb") as f:
            writer(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OutputError:
        unlink_quiet(tmp)
        raise
    except OSError as err:
        unlink_quiet(tmp)
        raise _output_error(path, err) from err
    except BaseException:
        unlink_quiet(tmp)
        raise
    return path


def _output_error(path: Path, err: OSError) -> OutputError:
    return OutputError(f"cannot write {path}: {err.strerror or err}")


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and ``os.replace``:
    readers see the old file or the complete new one, never a partial one."""
    return write_atomic(path, lambda f: f.write(data))


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Atomically write UTF-8 ``text`` to ``path`` (see ``write_bytes_atomic``)."""
    return write_bytes_atomic(path, text.encode("utf-8"))


def _jsonable(obj: Any) -> Any:
    """numpy scalars/arrays to Python, non-finite floats to None (strict JSON has no NaN)."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json_atomic(path: str | os.PathLike, obj: Any, indent: int = 2) -> Path:
    """Atomically write ``obj`` as strict JSON (numpy values converted, NaN/Inf written as
    ``null``)."""
    text = json.dumps(_jsonable(obj), indent=indent, allow_nan=False) + "\n"
    return write_text_atomic(path, text)


@contextmanager
def sigint_deferred():
    """Defer SIGINT (Ctrl-C), SIGTERM (a supervisor or a batch scheduler stopping a run) and
    SIGHUP while a chunk is written, so the bookkeeping of complete rows stays consistent; the
    exception is raised right after. No-op where ``pthread_sigmask`` does not exist."""
    mask = getattr(signal, "pthread_sigmask", None)
    if mask is None:
        yield
        return
    old = mask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        mask(signal.SIG_SETMASK, old)
