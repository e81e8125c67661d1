"""Opening an input file: a regular file under a size cap, or one line saying why not.

Every file fmuloop reads (an FMU, an SSP, a diagram and its ``extends:`` parents, LTI data, a
sweep or tune file, results read back) is opened here. ``open_input`` opens without blocking
(a FIFO would otherwise wait for a writer forever), then checks what it opened: a folder, a
FIFO, a device (``/dev/zero``) or a socket is refused, as is a file larger than its cap
(``limits.current().file_mb`` unless the caller gives another); ``follow=False`` also refuses a
symbolic link (files of an output folder). Every refusal is an ``InputFileError`` of one
line naming the file (a path of thousands of characters is shortened in the message).
"""
from __future__ import annotations

import errno
import os
import stat
from pathlib import Path
from typing import BinaryIO

from fmuloop.errors import InputFileError
from fmuloop.limits import current, limit_hint

__all__ = ["open_input", "read_input", "shown", "file_kind", "is_regular", "exists_quiet"]

_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a named pipe (FIFO)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"), (stat.S_ISLNK, "a symbolic link"))


def shown(path: str | os.PathLike, width: int = 120) -> str:
    """``path`` for a message: itself, or its start and end around the number of characters
    when it is longer than ``width``."""
    text = str(path)
    if len(text) <= width:
        return text
    return f"{text[:width // 2]}...{text[-width // 4:]} ({len(text)} characters)"


def file_kind(mode: int) -> str:
    """What a file of ``st_mode`` is, for a message ('a folder', 'a named pipe (FIFO)')."""
    for test, name in _KINDS:
        if test(mode):
            return name
    return "not a regular file"


def _refusal(path, err: OSError, what: str, follow: bool) -> InputFileError:
    if err.errno == errno.ENOENT:
        text = "no such file"
    elif err.errno == errno.ENAMETOOLONG:
        text = "the path is too long for the file system"
    elif err.errno == errno.ELOOP and not follow:
        text = f"is a symbolic link; expected {what} file written here, not a link"
    elif err.errno == errno.ENOTDIR:
        text = "a component of the path is not a folder"
    else:
        text = f"cannot be read: {err.strerror or err}"
    return InputFileError(shown(path), text, file_level=True)


def open_input(path: str | os.PathLike, what: str = "an input", *,
               max_bytes: int | None = None, follow: bool = True) -> BinaryIO:
    """``path`` open for binary reading, checked to be a regular file of at most
    ``max_bytes`` (default: the ``file_mb`` limit). ``what`` names the kind of file in
    messages ('an FMU', 'a diagram'). Raises ``InputFileError``."""
    cap = current().bytes("file_mb") if max_bytes is None else int(max_bytes)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    if not follow:
        flags |= getattr(os, "O_NOFOLLOW", 0)
    try:
        fd = os.open(path, flags)
    except (OSError, ValueError) as err:
        if isinstance(err, ValueError):        # an embedded NUL
            raise InputFileError(shown(path), f"not a valid path ({err})", True) from err
        raise _refusal(path, err, what, follow) from err
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise InputFileError(shown(path), f"is {file_kind(st.st_mode)}, expected {what} "
                                 "file (a regular file)", True)
        if st.st_size > cap:
            raise InputFileError(shown(path), f"{st.st_size / 1e6:.4g} MB, larger than the "
                                 f"limit of {cap / 1e6:.4g} MB for {what} file "
                                 f"({limit_hint('file_mb')})", True)
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_input(path: str | os.PathLike, what: str = "an input", *,
               max_bytes: int | None = None, follow: bool = True) -> bytes:
    """The bytes of ``path`` (``open_input``'s checks), never more than ``max_bytes``: a file
    that grows while it is read is refused at the cap."""
    cap = current().bytes("file_mb") if max_bytes is None else int(max_bytes)
    with open_input(path, what, max_bytes=cap, follow=follow) as f:
        try:
            data = f.read(cap + 1)
        except OSError as err:
            raise _refusal(path, err, what, follow) from err
    if len(data) > cap:
        raise InputFileError(shown(path), f"larger than the limit of {cap / 1e6:.4g} MB for "
                             f"{what} file", True)
    return data


def is_regular(path: str | os.PathLike) -> bool:
    """A regular file that is not a symbolic link (never raises)."""
    try:
        return stat.S_ISREG(os.lstat(path).st_mode)
    except (OSError, ValueError):
        return False


def exists_quiet(path: str | os.PathLike) -> bool:
    """``Path.exists`` that is False for a path the system refuses (too long, a NUL)."""
    try:
        return Path(path).exists()
    except (OSError, ValueError):
        return False
