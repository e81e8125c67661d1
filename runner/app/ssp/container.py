"""Where an imported system's files come from: an .ssp archive, or a folder on disk.

A ``Container`` answers for the files a system description references: ``resolve`` turns a
reference (relative to the file that makes it) into a name inside the container, ``read``
gives a small file (an XML document), ``copy`` streams a large one (an FMU) to disk under a
size cap. In an archive every reference must stay inside it (no absolute path, no ``..``
above its root, no URI scheme); the archive is read within the limits of ``fmuloop.archives``
(members, no two of one name, sizes, compression ratio and methods). On disk a reference is a
path relative to the referencing file (``..`` allowed, as libcosim's own examples use it);
every file opened is a regular file under its cap (``fmuloop.input_files``: a FIFO or
``/dev/zero`` never blocks or streams forever).
"""
from __future__ import annotations

import os
from pathlib import Path, PurePosixPath

from fmuloop.archives import Archive as ZipArchive
from fmuloop.errors import InputFileError
from fmuloop.input_files import open_input
from fmuloop.limits import current, limit_hint

from .xmlsafe import SSPError

#: default cap on one file copied out (an FMU), in MB; ``ssp import --max-mb`` changes it
MAX_COPY_MB = 2048
_CHUNK = 1 << 20


def open_regular(path: Path, what: str):
    """A binary file object of the regular file ``path`` (``fmuloop.input_files.open_input``:
    opened without blocking, checked after opening, so a FIFO or a device is refused at
    once)."""
    what = what.removesuffix(" file")
    article = "an" if what[:1] in "aeiouAEIOU" or what.startswith(("SSP", "OSP", "FMU")) \
        else "a"
    try:
        return open_input(path, f"{article} {what}")
    except InputFileError as err:
        raise SSPError(str(err)) from None


def _too_big(name: str, size: int, cap: int, what: str,
             hint: str = "ssp import --max-mb raises it") -> SSPError:
    return SSPError(f"{name}: the {what} has {size} bytes or more, more than the cap of "
                    f"{cap} bytes ({hint})")


def _read_cap(cap: int | None) -> tuple[int, str]:
    """The cap of a document read whole (default: the ``xml_mb`` limit) and how to raise it."""
    if cap is None:
        return current().bytes("xml_mb"), limit_hint("xml_mb")
    return cap, "ssp import --max-mb raises it"


class Container:
    """The files of one imported system; see the module docstring."""

    label: str          # the archive's or folder's name, for messages

    def resolve(self, base: str, ref: str, what: str) -> str:
        raise NotImplementedError

    def read(self, name: str, what: str, cap: int | None = None) -> bytes:
        raise NotImplementedError

    def copy(self, name: str, dest: Path, cap: int, what: str) -> int:
        raise NotImplementedError

    def close(self) -> None:
        pass

    def __enter__(self) -> "Container":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _bad_reference(ref: str) -> str | None:
    if not ref or not ref.strip():
        return "is empty"
    if "\\" in ref or "\x00" in ref:
        return "has a backslash or NUL (references use /)"
    if ref.startswith("/") or (len(ref) > 1 and ref[1] == ":"):
        return "is an absolute path"
    if ":" in ref.split("/", 1)[0]:
        return "is a URI with a scheme (only relative references are imported)"
    return None


class Archive(Container):
    """An .ssp (zip) archive read within the limits of ``fmuloop.archives`` (members, their
    names, sizes, compression ratio and methods); member names are its namelist's."""

    def __init__(self, path: Path):
        self.path, self.label = path, path.name
        try:
            self._arc = ZipArchive(path, "an SSP")
        except InputFileError as err:
            raise SSPError(str(err)) from None
        self.members = dict.fromkeys(self._arc.names())

    def close(self) -> None:
        self._arc.close()

    def resolve(self, base: str, ref: str, what: str) -> str:
        """``ref`` relative to the member ``base`` (``""``: the archive root)."""
        bad = _bad_reference(ref)
        parts: list[str] = list(PurePosixPath(base).parent.parts) if base else []
        if bad is None:
            for p in PurePosixPath(ref).parts:
                if p == "..":
                    if not parts:
                        bad = "leaves the archive (..)"
                        break
                    parts.pop()
                elif p != ".":
                    parts.append(p)
        name = "/".join(parts)
        if bad is None and name not in self.members:
            bad = "is not a file in the archive"
        if bad is not None:
            raise SSPError(f"{what}: {ref!r} {bad}")
        return name

    def _chunks(self, name: str, cap: int, what: str, hint: str | None = None):
        where = f"{self.label}: {name}"
        if self._arc.size(name) > cap:
            raise _too_big(where, self._arc.size(name), cap, what, *([hint] if hint else []))
        try:
            yield from self._arc.chunks(name, cap)
        except InputFileError as err:
            raise SSPError(str(err)) from None

    def read(self, name: str, what: str, cap: int | None = None) -> bytes:
        cap, hint = _read_cap(cap)
        return b"".join(self._chunks(name, cap, what, hint))

    def copy(self, name: str, dest: Path, cap: int, what: str) -> int:
        n = 0
        try:
            with open(dest, "xb") as out:
                for chunk in self._chunks(name, cap, what):
                    n += len(chunk)
                    out.write(chunk)
        except OSError as err:
            raise SSPError(f"{self.label}: {name}: cannot extract the {what}: "
                           f"{err.strerror or err}") from None
        return n


class Folder(Container):
    """Files on disk; names are paths relative to ``root`` (``..`` allowed)."""

    def __init__(self, root: Path):
        self.root, self.label = root, root.name or str(root)

    def resolve(self, base: str, ref: str, what: str) -> str:
        bad = _bad_reference(ref)
        if bad is not None:
            raise SSPError(f"{what}: {ref!r} {bad}")
        name = os.path.normpath(str(PurePosixPath(base).parent / ref) if base else ref)
        path = self.root / name
        if not path.exists():
            raise SSPError(f"{what}: {ref!r} is not a file (looked for {path})")
        return name

    def read(self, name: str, what: str, cap: int | None = None) -> bytes:
        path, (cap, hint) = self.root / name, _read_cap(cap)
        try:
            with open_regular(path, what) as f:
                data = f.read(cap + 1)
        except OSError as err:
            raise SSPError(f"{path}: cannot read the {what}: {err.strerror or err}") from None
        if len(data) > cap:
            raise _too_big(str(path), len(data), cap, what, hint)
        return data

    def copy(self, name: str, dest: Path, cap: int, what: str) -> int:
        path = self.root / name
        n = 0
        try:
            with open_regular(path, what) as src, open(dest, "xb") as out:
                while chunk := src.read(_CHUNK):
                    n += len(chunk)
                    if n > cap:
                        raise _too_big(str(path), n, cap, what)
                    out.write(chunk)
        except OSError as err:
            raise SSPError(f"{path}: cannot copy the {what}: {err.strerror or err}") from None
        return n
