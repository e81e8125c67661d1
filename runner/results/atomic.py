"""Atomic file writes: a temporary file on the target's file system (in the temporary folder
of the output folder that owns the target, ``fmuloop.output_folder``, else next to it), then
``os.replace``.

Readers see the old file or the complete new one, never a partial one. ``write_atomic`` is the
one writer (``write_bytes_atomic``, ``write_text_atomic``, ``write_json_atomic``, the NPZ/MAT
exports of the recorder and the figures of ``plots.py``/``drawing.py`` all go through it);
``temp_next_to`` gives the temporary file; ``sigint_deferred`` holds Ctrl-C back while a
bookkeeping-critical write runs.
"""
from __future__ import annotations

import errno
import json
import math
import os
from pathlib import Path
from typing import Any, BinaryIO, Callable

import numpy as np

from fmuloop.deferred import STOP_SIGNALS, sigint_deferred
from fmuloop.errors import OutputError
from fmuloop.input_files import shown
from fmuloop.output_folder import owned_temp

__all__ = ["write_atomic", "write_bytes_atomic", "write_text_atomic", "write_json_atomic",
           "temp_next_to", "unlink_quiet", "sigint_deferred", "create_new",
           "STOP_SIGNALS"]


def temp_next_to(path: Path, suffix: str = ".part") -> tuple[int, str]:
    """``mkstemp`` for a file that will replace ``path`` (same file system, so ``os.replace``
    is atomic): in the temporary folder of the output folder this process owns
    (``fmuloop.output_folder``), else next to ``path``; the usual permissions (0666 & ~umask,
    not mkstemp's 0600)."""
    return owned_temp(path)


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
    why = err.strerror or str(err)
    if err.errno in (errno.EEXIST, errno.ENOTDIR):
        why = "a part of the path is a file, not a folder"
    return OutputError(f"cannot write {shown(path)}: {why}")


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
