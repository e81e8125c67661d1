"""Where an imported system's files come from: an .ssp archive, or a folder on disk.

A ``Container`` answers for the files a system description references: ``resolve`` turns a
reference (relative to the file that makes it) into a name inside the container, ``read``
gives a small file (an XML document), ``copy`` streams a large one (an FMU) to disk under a
size cap. In an archive every reference must stay inside it (no absolute path, no ``..``
above its root, no URI scheme); the archive may have at most :data:`MAX_MEMBERS` members, no
two of one name. On disk a reference is a path relative to the referencing file (``..``
allowed, as libcosim's own examples use it); every file opened is checked to be a regular file
first (a FIFO or ``/dev/zero`` never blocks or streams forever).
"""
from __future__ import annotations

import os
import stat
import zipfile
import zlib
from pathlib import Path, PurePosixPath

from .xmlsafe import MAX_XML_BYTES, SSPError

#: members of an .ssp archive (a real one holds tens)
MAX_MEMBERS = 10_000
#: default cap on one file copied out (an FMU), in MB; ``ssp import --max-mb`` changes it
MAX_COPY_MB = 2048
_CHUNK = 1 << 20
#: what reading a damaged, encrypted or oddly compressed member raises
_ZIP_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, EOFError, ValueError,
               NotImplementedError, RuntimeError, OSError)


def regular_file(path: Path, what: str) -> os.stat_result:
    """``os.stat`` of ``path``, refusing anything but an existing regular file."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise SSPError(f"{path}: no such {what}") from None
    except OSError as err:
        raise SSPError(f"{path}: cannot read the {what}: {err.strerror or err}") from None
    if stat.S_ISDIR(st.st_mode):
        raise SSPError(f"{path}: is a folder, expected the {what}")
    if not stat.S_ISREG(st.st_mode):
        raise SSPError(f"{path}: is not a regular file (a device, FIFO or socket), expected "
                       f"the {what}")
    return st


def _open_regular(path: Path, what: str):
    """A binary file object of the regular file ``path`` (opened without blocking, checked
    again after opening, so a FIFO swapped in meanwhile is refused too)."""
    regular_file(path, what)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as err:
        raise SSPError(f"{path}: cannot read the {what}: {err.strerror or err}") from None
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise SSPError(f"{path}: is not a regular file, expected the {what}")
    return os.fdopen(fd, "rb")


def _too_big(name: str, size: int, cap: int, what: str) -> SSPError:
    return SSPError(f"{name}: the {what} has {size} bytes or more, more than the cap of "
                    f"{cap} bytes (ssp import --max-mb raises it)")


class Container:
    """The files of one imported system; see the module docstring."""

    label: str          # the archive's or folder's name, for messages

    def resolve(self, base: str, ref: str, what: str) -> str:
        raise NotImplementedError

    def read(self, name: str, what: str, cap: int = MAX_XML_BYTES) -> bytes:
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
    """An .ssp (zip) archive; member names are its namelist's."""

    def __init__(self, path: Path):
        self.path, self.label = path, path.name
        self._f = _open_regular(path, "SSP archive")
        try:
            self.zf = zipfile.ZipFile(self._f)
        except (zipfile.BadZipFile, OSError, ValueError) as err:
            self._f.close()
            raise SSPError(f"{path}: not an SSP archive (not a readable zip file: {err})") \
                from None
        infos = self.zf.infolist()
        if len(infos) > MAX_MEMBERS:
            self.close()
            raise SSPError(f"{path}: the archive has {len(infos)} members, more than "
                           f"{MAX_MEMBERS}")
        self.members: dict[str, zipfile.ZipInfo] = {}
        for info in infos:
            if info.filename in self.members:
                self.close()
                raise SSPError(f"{path}: the archive holds two members named "
                               f"{info.filename!r}; which one is meant is ambiguous")
            self.members[info.filename] = info

    def close(self) -> None:
        self.zf.close()
        self._f.close()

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

    def read(self, name: str, what: str, cap: int = MAX_XML_BYTES) -> bytes:
        info = self.members[name]
        where = f"{self.label}: {name}"
        if info.file_size > cap:
            raise _too_big(where, info.file_size, cap, what)
        try:
            with self.zf.open(info) as f:
                data = f.read(cap + 1)
        except _ZIP_ERRORS as err:
            raise SSPError(f"{where}: cannot read the {what} from the archive: {err}") from None
        if len(data) > cap:
            raise _too_big(where, len(data), cap, what)
        return data

    def copy(self, name: str, dest: Path, cap: int, what: str) -> int:
        info = self.members[name]
        where = f"{self.label}: {name}"
        if info.file_size > cap:
            raise _too_big(where, info.file_size, cap, what)
        n = 0
        try:
            with self.zf.open(info) as src, open(dest, "xb") as out:
                while chunk := src.read(_CHUNK):
                    n += len(chunk)
                    if n > cap:
                        raise _too_big(where, n, cap, what)
                    out.write(chunk)
        except _ZIP_ERRORS as err:
            raise SSPError(f"{where}: cannot extract the {what}: {err}") from None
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

    def read(self, name: str, what: str, cap: int = MAX_XML_BYTES) -> bytes:
        path = self.root / name
        try:
            with _open_regular(path, what) as f:
                data = f.read(cap + 1)
        except OSError as err:
            raise SSPError(f"{path}: cannot read the {what}: {err.strerror or err}") from None
        if len(data) > cap:
            raise _too_big(str(path), len(data), cap, what)
        return data

    def copy(self, name: str, dest: Path, cap: int, what: str) -> int:
        path = self.root / name
        n = 0
        try:
            with _open_regular(path, what) as src, open(dest, "xb") as out:
                while chunk := src.read(_CHUNK):
                    n += len(chunk)
                    if n > cap:
                        raise _too_big(str(path), n, cap, what)
                    out.write(chunk)
        except OSError as err:
            raise SSPError(f"{path}: cannot copy the {what}: {err.strerror or err}") from None
        return n
