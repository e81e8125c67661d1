"""The lock of an output a command writes: a file next to it, held with ``flock`` while the
command runs (the kernel lets go when the process dies), naming its owner (command, pid,
host, start time). A second command is refused with one line naming the first; a lock whose
owner died is taken over, with a note. ``OutputFile`` is one file's lock (``export -o``,
``fmu build -o X.fmu``, ``ssp import -o``); ``output_folder.OutputFolder`` takes a folder's.
"""
from __future__ import annotations

import errno
import fcntl
import json
import os
import socket
import sys
import time
from pathlib import Path

from fmuloop.deferred import sigint_deferred
from fmuloop.errors import OutputError
from fmuloop.input_files import shown

__all__ = ["OutputFile", "take_lock", "drop_lock", "owner_info", "path_error"]

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)


def _command() -> str:
    args = [Path(sys.argv[0]).name] + sys.argv[1:] if sys.argv and sys.argv[0] else ["python"]
    text = " ".join(args)
    return text if len(text) <= 200 else text[:200] + "..."


def path_error(what: str, path: Path, err: OSError) -> OutputError:
    why = err.strerror or str(err)
    if err.errno in (errno.EEXIST, errno.ENOTDIR):
        why = "a part of the path is a file, not a folder"
    elif err.errno == errno.ENAMETOOLONG:
        why = "the path is too long for the file system"
    return OutputError(f"{what} {shown(path)}: {why}")


def owner_info() -> dict:
    return {"command": _command(), "pid": os.getpid(), "host": socket.gethostname(),
            "started": time.strftime("%Y-%m-%d %H:%M:%S")}


def take_lock(lock: Path, what: Path, info: dict, notes: list[str]) -> int:
    """Hold ``lock`` (``flock``, its file naming the owner ``info``) for the output ``what``;
    return its descriptor. Held by another process: ``OutputError`` naming it. Left by a
    process that died: taken over, with a note in ``notes``."""
    for _ in range(20):
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | _NOFOLLOW, 0o644)
        except OSError as err:
            raise path_error("cannot lock", what, err) from err
        if not _flock(fd):
            holder = _read_fd(fd)
            os.close(fd)
            raise OutputError(f"{shown(what)} is in use by another fmuloop command"
                              f"{_describe(holder)}; wait for it to end or choose another "
                              "output") from None
        try:
            same = os.fstat(fd).st_ino == os.lstat(lock).st_ino
        except OSError:
            same = False
        if not same:                      # removed by its owner meanwhile: take a new one
            os.close(fd)
            continue
        dead = _read_fd(fd)
        if dead:
            notes.append(f"{shown(what)}: took over the lock of a fmuloop command that ended "
                         f"without releasing it{_describe(dead)}")
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(info).encode("utf-8"), 0)
        return fd
    raise OutputError(f"cannot lock {shown(what)}: its lock keeps changing")


def _flock(fd: int, grace: float = 5.0) -> bool:
    """Take the lock of ``fd``. Held by a process other than the owner the file names, when
    that owner died on this host (a child it forked, killed with it, still exiting), wait up
    to ``grace`` s for it to let go."""
    deadline = time.monotonic() + grace
    while True:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return True
        except OSError:
            holder = _read_fd(fd)
            if holder.get("host") != socket.gethostname() or _alive(holder.get("pid")) \
                    or time.monotonic() > deadline:
                return False
            time.sleep(0.05)


def _alive(pid) -> bool:
    try:
        os.kill(int(pid), 0)
    except (ProcessLookupError, ValueError, TypeError, OverflowError):
        return False
    except PermissionError:
        pass
    return True


def drop_lock(lock: Path, fd: int) -> None:
    """Remove the lock file, then let go of it (no one takes a removed file)."""
    try:
        os.unlink(lock)
    except OSError:
        pass
    os.close(fd)


class OutputFile:
    """One file a command writes (``export -o``, ``fmu build -o X.fmu``, ``ssp import -o``): a
    lock next to it (``.NAME.fmuloop.lock``) while it is written, so a second command
    writing the same file is refused naming the first; its folder is created (one line if it
    cannot be; ``make_folder=False``: a command that makes it itself, ``ssp import``, takes no
    lock while it does not exist). The file itself is written atomically by the command (a
    temporary file, then a replace: a link at its name is replaced, never written through)."""

    def __init__(self, path: str | os.PathLike, make_folder: bool = True):
        self.path = Path(path)
        self.make_folder = make_folder
        self.notes: list[str] = []
        self._fd: int | None = None

    def __enter__(self) -> "OutputFile":
        try:
            with sigint_deferred():
                return self._enter()
        except BaseException:                # a signal taken after the lock: let go again
            self.__exit__()
            raise

    def _enter(self) -> "OutputFile":
        folder = self.path.parent
        try:
            if os.path.lexists(self.path) and Path(self.path).is_dir():
                raise OutputError(f"{shown(self.path)}: is a folder; expected the name of a "
                                  "file to write")
            if not self.make_folder and not folder.is_dir():
                return self
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            if isinstance(err, OutputError):
                raise
            raise path_error("cannot create the folder of", self.path, err) from err
        self._lock = folder / f".{self.path.name}.fmuloop.lock"
        self._fd = take_lock(self._lock, self.path, owner_info(), self.notes)
        return self

    def __exit__(self, *exc) -> None:
        if self._fd is not None:
            with sigint_deferred():
                fd, self._fd = self._fd, None
                drop_lock(self._lock, fd)


def _read_fd(fd: int) -> dict:
    try:
        data = os.pread(fd, 4096, 0)
        info = json.loads(data) if data.strip() else {}
    except (OSError, ValueError):
        return {}
    return info if isinstance(info, dict) else {}


def _describe(info: dict) -> str:
    """``: `fmuloop run ...` (pid 12, host h, started 2026-...)`` of a lock's owner."""
    if not info:
        return ""
    return (f": `{info.get('command', '?')}` (pid {info.get('pid', '?')} on "
            f"{info.get('host', '?')}, started {info.get('started', '?')})")
