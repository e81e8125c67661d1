"""Zip archives (FMUs, SSPs, ``.npz`` data) read within the limits of ``limits.current()``.

``Archive(path)`` opens the file through ``input_files.open_input`` (a regular file under its
cap) and reads the archive's end record before anything else, so an archive of a million
members is refused without parsing its directory. Then every member that is read is checked
before a byte is decompressed, against what the directory declares, and counted while it
streams (``zipfile`` never returns more than the declared size):

* at most ``members`` entries, each named once, with a relative name that stays inside the
  archive (no absolute path, no ``..``, no backslash or control character) and no symbolic
  link entries;
* stored or deflated only (the compression methods FMI 2.0 and 3.0 allow; bzip2 and LZMA
  decompress without a bound per call);
* each member at most ``member_mb`` uncompressed, at most ``ratio`` times its compressed size
  (members above 1 MB), and all members read from one archive at most ``total_mb``.

``read`` returns one member's bytes (a cap of the caller's, e.g. ``xml_mb``), ``chunks``
streams it, ``extract`` writes the members a filter selects into a fresh folder, each file
created new (never through a link). Every refusal is an ``InputFileError`` of one line naming
the archive and the member.
"""
from __future__ import annotations

import os
import struct
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path

from fmuloop.errors import InputFileError
from fmuloop.input_files import open_input, shown
from fmuloop.limits import RATIO_FLOOR_BYTES, Limits, current, limit_hint

__all__ = ["Archive", "member_problem"]

_CHUNK = 1 << 16
_DIRECTORY_BYTES = 64_000_000      # the central directory: 10 000 members of long names
_METHODS = {zipfile.ZIP_STORED: "stored", zipfile.ZIP_DEFLATED: "deflated"}
_LINK = 0o120000


def member_problem(name: str) -> str | None:
    """What is wrong with ``name`` as a member to extract (None if nothing): an absolute path,
    ``..``, a backslash, a control character, an empty or overlong component."""
    if not name or name.startswith("/") or "\\" in name or ":" in name.split("/", 1)[0]:
        return "is not a relative path inside the archive"
    if any(ord(c) < 32 or ord(c) == 127 for c in name):
        return "holds a control character"
    parts = name.rstrip("/").split("/")
    if any(p in ("", ".", "..") for p in parts):
        return "has an empty, '.' or '..' component"
    if any(len(p.encode("utf-8")) > 255 for p in parts) or len(name) > 4096:
        return "is too long for a file system"
    return None


def _end_record(f) -> tuple[int, int]:
    """(entries, central directory bytes) from the end-of-central-directory record (zip64
    too); ``ValueError`` if there is none."""
    f.seek(0, os.SEEK_END)
    size = f.tell()
    back = min(size, 22 + 65535)
    f.seek(size - back)
    tail = f.read(back)
    i = tail.rfind(b"PK\x05\x06")
    if i < 0 or len(tail) - i < 22:
        raise ValueError("no end-of-central-directory record")
    _, _, _, _, entries, cd_size, cd_off, _ = struct.unpack("<4s4H2LH", tail[i:i + 22])
    if (entries == 0xFFFF or cd_size == 0xFFFFFFFF or cd_off == 0xFFFFFFFF) and i >= 20 \
            and tail[i - 20:i - 16] == b"PK\x06\x07":
        (offset,) = struct.unpack("<Q", tail[i - 12:i - 4])
        f.seek(offset)
        rec = f.read(56)
        if rec[:4] == b"PK\x06\x06" and len(rec) == 56:
            entries, cd_size = struct.unpack("<QQ", rec[32:48])
    return entries, cd_size


class Archive:
    """A zip archive opened within the limits (module docstring); a context manager."""

    def __init__(self, path: str | os.PathLike, what: str = "an archive",
                 limits: Limits | None = None):
        self.path, self.what = Path(path), what
        self.limits = limits or current()
        self._zf = None
        self._f = open_input(path, what)
        try:
            self._open()
        except BaseException:
            self.close()
            raise
        self._left = self.limits.bytes("total_mb")

    def _open(self) -> None:
        lim, where = self.limits, shown(self.path)
        try:
            entries, cd_size = _end_record(self._f)
        except (OSError, ValueError) as err:
            raise InputFileError(where, f"is not {self.what} file (not a zip archive)") \
                from err
        if entries > lim.members:
            raise InputFileError(where, f"the archive has {entries} members, more than the "
                                 f"limit of {lim.members} ({limit_hint('members')})")
        if cd_size > _DIRECTORY_BYTES:
            raise InputFileError(where, f"the archive's directory is {cd_size / 1e6:.4g} MB "
                                 f"(more than {_DIRECTORY_BYTES / 1e6:g} MB)")
        self._f.seek(0)
        try:
            self._zf = zipfile.ZipFile(self._f)
        except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, EOFError, ValueError,
                NotImplementedError) as err:
            raise InputFileError(where, f"is a corrupt zip archive: {err}") from err
        infos = self._zf.infolist()
        if len(infos) > lim.members:
            raise InputFileError(where, f"the archive has {len(infos)} members, more than "
                                 f"the limit of {lim.members} ({limit_hint('members')})")
        seen: set[str] = set()
        for info in infos:
            if info.filename in seen:
                raise InputFileError(where, f"the archive holds {info.filename!r} twice")
            seen.add(info.filename)

    # ------------------------------------------------------------------ access
    def __enter__(self) -> "Archive":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._zf is not None:
            self._zf.close()
            self._zf = None
        if self._f is not None:
            self._f.close()
            self._f = None

    def names(self) -> list[str]:
        """The members' names, in the archive's order."""
        return [i.filename for i in self._zf.infolist()]

    def has(self, name: str) -> bool:
        return name in self._zf.NameToInfo

    def size(self, name: str) -> int:
        """The declared uncompressed size of a member."""
        return self._zf.getinfo(name).file_size

    def _refuse(self, name: str, problem: str, hint: str = "") -> InputFileError:
        return InputFileError(shown(self.path), f"member {shown(name, 80)!r} {problem}"
                              + (f" ({hint})" if hint else ""))

    def _check(self, info: zipfile.ZipInfo, cap: int | None, cap_name: str | None) -> int:
        """Refuse ``info`` before it is read (module docstring); return its byte cap."""
        lim = self.limits
        name = info.filename
        if info.compress_type not in _METHODS:
            raise self._refuse(name, f"uses compression method {info.compress_type}; "
                                     "expected stored or deflated")
        if (info.external_attr >> 16) & 0o170000 == _LINK:
            raise self._refuse(name, "is a symbolic link entry")
        member_cap = lim.bytes("member_mb") if cap is None else min(cap, lim.bytes("member_mb"))
        size = info.file_size
        if size > member_cap:
            which = "member_mb" if cap is None or cap >= lim.bytes("member_mb") else cap_name
            raise self._refuse(name, f"expands to {size / 1e6:.4g} MB, more than the limit of "
                                     f"{member_cap / 1e6:.4g} MB",
                               limit_hint(which) if which else "")
        if size > RATIO_FLOOR_BYTES and size > lim.ratio * max(info.compress_size, 1):
            raise self._refuse(name, f"expands {size / max(info.compress_size, 1):.4g} times "
                                     f"(to {size / 1e6:.4g} MB), more than the limit of "
                                     f"{lim.ratio:g} times (a zip bomb?)", limit_hint("ratio"))
        if size > self._left:
            raise self._refuse(name, f"would take what is read from the archive past the "
                                     f"limit of {lim.total_mb:g} MB", limit_hint("total_mb"))
        return member_cap

    def chunks(self, name: str, max_bytes: int | None = None,
               cap_name: str | None = None) -> Iterator[bytes]:
        """The bytes of member ``name`` in chunks, within the member cap (``max_bytes`` may
        lower it: the limit ``cap_name`` of ``fmuloop.limits``) and the archive's total."""
        try:
            info = self._zf.getinfo(name)
        except KeyError:
            raise InputFileError(shown(self.path), f"has no member {shown(name, 80)!r}") \
                from None
        cap = self._check(info, max_bytes, cap_name)
        got = 0
        try:
            with self._zf.open(info) as src:
                while data := src.read(_CHUNK):
                    got += len(data)
                    if got > cap or got > self._left:
                        raise self._refuse(name, "expands past its limit while it is read")
                    yield data
        except (zipfile.BadZipFile, OSError, EOFError, ValueError, RuntimeError) as err:
            raise self._refuse(name, f"cannot be read: {err}") from err
        finally:
            self._left -= got

    def read(self, name: str, max_bytes: int | None = None,
             cap_name: str | None = None) -> bytes:
        """The bytes of member ``name`` (``chunks``' checks)."""
        return b"".join(self.chunks(name, max_bytes, cap_name))

    def extract(self, dest: str | os.PathLike, include: Callable[[str], bool]) -> list[Path]:
        """Write the members whose name ``include`` accepts into the folder ``dest`` (made by
        the caller, empty); return the files written."""
        root = Path(dest)
        out = []
        for info in self._zf.infolist():
            name = info.filename
            if not include(name):
                continue
            bad = member_problem(name)
            if bad:
                raise self._refuse(name, bad)
            target = root.joinpath(*name.rstrip("/").split("/"))
            if name.endswith("/"):
                _make_dirs(root, target)
                continue
            _make_dirs(root, target.parent)
            flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
            try:
                with os.fdopen(os.open(target, flags, 0o644), "wb") as f:
                    for data in self.chunks(name):
                        f.write(data)
            except OSError as err:
                if isinstance(err, InputFileError):
                    raise
                raise InputFileError(shown(self.path), f"cannot extract {name!r}: "
                                     f"{err.strerror or err}") from err
            out.append(target)
        return out


def _make_dirs(root: Path, folder: Path) -> None:
    """``folder`` and its parents below ``root``, each a real folder (never a link)."""
    rel = folder.relative_to(root)
    here = root
    for part in rel.parts:
        here = here / part
        try:
            os.mkdir(here)
        except FileExistsError:
            if not here.is_dir() or here.is_symlink():
                raise InputFileError(str(here), "exists and is not a folder") from None
