"""A folder that one fmuloop command owns while it writes into it.

``OutputFolder(path, kind)`` is what ``run --out``, ``sweep``, ``tune``, ``fmu build -o`` and
``ssp import -o`` write into. Entering it

* creates the folder (one line if it cannot: a file in the way, no permission, a path too
  long) and takes its lock, ``.fmuloop.lock`` (output_lock.py: held until the command ends,
  naming the owner; a second command is refused naming the first, a dead owner's lock is
  taken over with a note);
* reads the manifest an earlier command left, ``.fmuloop-manifest.json``: the files it wrote
  and the temporary files it had in flight. A temporary file listed there was left by a
  command that was killed: it is removed, and nothing else that happens to look temporary.
  The earlier command's results (``written``), and the fixed result names of this kind that
  an older fmuloop wrote without a manifest, are *stale*: with ``existing="replace"`` (the
  default) they are removed before anything new is written, so the folder never mixes two
  runs; with ``existing="refuse"`` their presence is an error. Names in ``keep`` (a resumable
  sweep's variant folders, a tune's history) stay. A folder written by a command of another
  kind is refused either way;
* registers this command's own temporary names (``temp``) before it creates them, and its
  results as it writes them (``wrote``), in the manifest on disk (a forked child writing into
  the folder updates the same file).

Nothing here follows a symbolic link out of the folder: removals unlink a link, never its
target; ``check_subfolder`` refuses a link where a folder of the command's own would be, and an
owned folder nested in another is refused when a link leads to it; the lock
and the manifest are opened without following links. Leaving the ``with`` block writes the
final manifest and removes the lock. ``owner_of(path)`` finds the folder a process owns that
holds ``path`` (atomic writes put their temporary files in its ``temp_dir``).
"""
from __future__ import annotations

import json
import os
import shutil
import stat
import tempfile
from pathlib import Path

from fmuloop.deferred import sigint_deferred
from fmuloop.errors import InputFileError, OutputError
from fmuloop.input_files import read_input, shown
from fmuloop.output_lock import drop_lock, owner_info, path_error, take_lock

__all__ = ["OutputFolder", "LOCK", "MANIFEST", "TEMP_PREFIX", "owner_of", "remove_entry",
           "EXISTING", "owned_temp"]

LOCK = ".fmuloop.lock"
MANIFEST = ".fmuloop-manifest.json"
#: the prefix of a command's temporary folder inside its output folder
TEMP_PREFIX = ".fmuloop-tmp-"
#: what to do with the results of an earlier command of the same kind
EXISTING = ("replace", "refuse")
_OWNED: dict[Path, "OutputFolder"] = {}
_UMASK = os.umask(0o022)
os.umask(_UMASK)


def _write_json(path: Path, obj) -> None:
    """``obj`` as JSON at ``path``, atomically (a temporary file next to it, then replace)."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(obj, f, indent=1)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def remove_entry(path: Path, root: Path | None = None) -> bool:
    """Remove ``path`` without following a link: a link or file is unlinked, a real folder
    removed with its contents; with ``root``, nothing is removed when a folder on the way
    from ``root`` down to ``path`` is a link (it would lead outside). True if something was
    removed."""
    if root is not None:
        here = Path(root)
        for part in Path(path).relative_to(root).parts[:-1]:
            here = here / part
            if os.path.islink(here) or not here.is_dir():
                return False
    try:
        st = os.lstat(path)
    except OSError:
        return False
    try:
        if stat.S_ISDIR(st.st_mode):
            shutil.rmtree(path)
        else:
            os.unlink(path)
    except OSError:
        return False
    return True


def _inside_name(name) -> bool:
    """A manifest entry that names something inside the folder (a tampered manifest cannot
    make a command remove anything elsewhere)."""
    if not isinstance(name, str) or not name or name.startswith("/") or "\\" in name \
            or "\0" in name:
        return False
    return all(p not in ("", ".", "..") for p in name.split("/"))


def owner_of(path: str | os.PathLike) -> "OutputFolder | None":
    """The innermost folder this process owns (or its parent owned when it forked) that
    holds ``path``."""
    p = Path(os.path.abspath(path))
    for folder in [p, *p.parents]:
        if folder in _OWNED:
            return _OWNED[folder]
    return None


class OutputFolder:
    """The folder ``path`` owned by a command of ``kind`` (module docstring)."""

    def __init__(self, path: str | os.PathLike, kind: str, *, existing: str = "replace",
                 results: tuple[str, ...] = (), keep=(), temp: tuple[str, ...] = (),
                 adopt: bool = False):
        if existing not in EXISTING:
            raise ValueError(f"existing must be one of {EXISTING}")
        self.path = Path(path)
        self.kind, self.existing = kind, existing
        self.results, self.keep, self.own_temp = tuple(results), keep, tuple(temp)
        self.adopt = adopt
        self.adopted: list[str] = []
        self.notes: list[str] = []
        self.removed: list[str] = []
        self.temp_dir: Path | None = None
        self._fd: int | None = None
        self._pid = os.getpid()
        self._created = False

    # ------------------------------------------------------------------ acquire
    def __enter__(self) -> "OutputFolder":
        try:
            with sigint_deferred():          # the lock and the manifest are written whole
                self.acquire()
        except BaseException:                # a signal taken after acquire: let go again
            with sigint_deferred():
                self.release()
            raise
        return self

    def __exit__(self, *exc) -> None:
        with sigint_deferred():
            self.release()

    def acquire(self) -> "OutputFolder":
        self._make()
        self.root = Path(os.path.abspath(self.path))
        self._lock()
        try:
            old = self._read_manifest()
            if old.get("kind") not in (None, self.kind) and old.get("written"):
                raise OutputError(f"{shown(self.path)} holds the results of `fmuloop "
                                  f"{old.get('kind')}`; `fmuloop {self.kind}` does not replace "
                                  "them: choose another output folder")
            if self.adopt:                  # what a dead command left is published first
                self.adopted = list(old.get("temp", []))
            else:
                for name in old.get("temp", []):
                    remove_entry(self.path / name, self.path)
                self._stale(old)
            self.temp_dir = Path(tempfile.mkdtemp(prefix=TEMP_PREFIX, dir=self.root))
            self._manifest = {"kind": self.kind, "owner": self._info,
                              "written": list(old.get("written", [])) if self.adopt else [],
                              "temp": [*self.adopted, self.temp_dir.name, *self.own_temp]}
            self._save()
        except BaseException:
            self._unlock()
            raise
        _OWNED[self.root] = self
        return self

    def _make(self) -> None:
        p, here = self.path, Path(os.path.abspath(self.path))
        parent = owner_of(here.parent)
        if parent is not None:              # inside a folder of ours: no link on the way
            _no_links_below(parent.root, here)
        try:
            if os.path.lexists(p) and not p.is_dir():
                raise OutputError(f"{shown(p)}: exists and is not a folder; expected an output "
                                  "folder")
            self._created = not os.path.lexists(p)
            p.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            if isinstance(err, OutputError):
                raise
            raise path_error("cannot create the output folder", p, err) from err

    def _lock(self) -> None:
        self._info = owner_info()
        self._fd = take_lock(self.path / LOCK, self.path, self._info, self.notes)

    def _unlock(self) -> None:
        if self._fd is not None:
            drop_lock(self.path / LOCK, self._fd)
            self._fd = None

    # ------------------------------------------------------------------ manifest
    def _read_manifest(self) -> dict:
        try:
            data = json.loads(read_input(self.path / MANIFEST, "a manifest",
                                         max_bytes=4_000_000, follow=False))
        except (InputFileError, ValueError, UnicodeDecodeError):
            return {}
        if not isinstance(data, dict):
            return {}
        data["written"] = [n for n in data.get("written", []) if _inside_name(n)]
        data["temp"] = [n for n in data.get("temp", []) if _inside_name(n)]
        return data

    def _save(self) -> None:
        try:
            _write_json(self.path / MANIFEST, self._manifest)
        except OSError as err:
            raise OutputError(f"cannot write {shown(self.path / MANIFEST)}: "
                              f"{err.strerror or err}") from err

    def _update(self, written=(), temp=(), done_temp=()) -> None:
        """Read-modify-write of the manifest on disk (a forked child may have added to it)."""
        cur = self._read_manifest() or dict(self._manifest)
        cur.setdefault("kind", self.kind)
        cur["written"] = list(dict.fromkeys([*cur.get("written", []), *written]))
        cur["temp"] = [n for n in dict.fromkeys([*cur.get("temp", []), *temp])
                       if n not in done_temp]
        self._manifest = cur
        self._save()

    def _stale(self, old: dict) -> None:
        """The earlier command's results (listed, or of this kind's fixed names): refused
        (``existing="refuse"``: also those it would keep), else removed but for ``keep``."""
        names = list(old.get("written", [])) if old else []
        names += list(self.results)
        found = [n for n in dict.fromkeys(names) if os.path.lexists(self.path / n)]
        if found and self.existing == "refuse":
            listed = ", ".join(sorted(found)[:5]) + (", ..." if len(found) > 5 else "")
            raise OutputError(f"{shown(self.path)} holds the results of an earlier `fmuloop "
                              f"{self.kind}` ({listed}); choose another output folder, remove "
                              "them, or use --existing replace")
        keep = self.keep
        for n in found:
            if not (keep(n) if callable(keep) else n in keep) and \
                    remove_entry(self.path / n, self.path):
                self.removed.append(n)

    # ------------------------------------------------------------------ while it runs
    def wrote(self, *paths) -> None:
        """Record results written (paths inside the folder, or names relative to it)."""
        names = [self._name(p) for p in paths]
        self._update(written=[n for n in names if n])

    def temp(self, name: str) -> Path:
        """Register a temporary name (removed by the next owner if this command dies before
        ``release``); return its path."""
        self._update(temp=[name])
        return self.path / name

    def check_subfolder(self, name: str) -> Path:
        """The path of the folder ``name`` inside this one, refusing a symbolic link or a
        file there (nothing is created)."""
        p = self.path / name
        if os.path.islink(p) or (os.path.lexists(p) and not p.is_dir()):
            what = f"a symbolic link (to {shown(os.readlink(p), 80)})" if os.path.islink(p) \
                else "a file"
            raise OutputError(f"{shown(p)}: is {what}; fmuloop writes only into folders it "
                              "creates: remove it or choose another output folder")
        return p

    def _name(self, p) -> str | None:
        path = Path(p)
        if not path.is_absolute():
            path = Path(os.path.abspath(path))
        try:
            return path.relative_to(self.root).as_posix()
        except ValueError:
            return None

    def drop_adopted(self) -> None:
        """``adopt=True``: remove the temporary files the dead command left (after what was
        to be published of them was)."""
        for name in self.adopted:
            remove_entry(self.path / name, self.path)
        self._update(done_temp=self.adopted)
        self.adopted = []

    # ------------------------------------------------------------------ release
    def release(self) -> None:
        """Remove this command's temporary folder, write the final manifest, unlock (only in
        the process that acquired it)."""
        if self._fd is None or os.getpid() != self._pid:
            return
        _OWNED.pop(self.root, None)
        try:
            if self.temp_dir is not None:
                shutil.rmtree(self.temp_dir, ignore_errors=True)
            cur = self._read_manifest() or dict(self._manifest)
            leftover = [n for n in cur.get("temp", []) if os.path.lexists(self.path / n)]
            cur["temp"] = leftover
            cur["written"] = [n for n in cur.get("written", [])
                              if os.path.lexists(self.path / n)]
            self._manifest = cur
            try:
                if cur["written"] or cur["temp"]:
                    self._save()
                else:                         # nothing of ours here: no manifest either
                    remove_entry(self.path / MANIFEST)
            except OutputError:
                pass
        finally:
            self._unlock()
        if self._created:                     # a folder made for nothing goes again
            try:
                os.rmdir(self.path)
            except OSError:
                pass


def owned_temp(path: str | os.PathLike) -> tuple[int, str]:
    """``mkstemp`` for a file that will replace ``path``: in the temporary folder of the
    output folder this process owns around it (removed with it, also after a crash), else
    in the folder of ``path``; the usual permissions (0666 & ~umask)."""
    target = Path(path)
    owner = owner_of(target.parent)
    where = owner.temp_dir if owner is not None and owner.temp_dir is not None \
        and owner.temp_dir.is_dir() else target.parent
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part", dir=where)
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)
    except (AttributeError, OSError):
        pass
    return fd, tmp


def _no_links_below(root: Path, p: Path) -> None:
    """Refuse a symbolic link on the way from ``root`` down to ``p``."""
    here = root
    for part in p.relative_to(root).parts:
        here = here / part
        if os.path.islink(here):
            raise OutputError(f"{shown(here)}: is a symbolic link (to "
                              f"{shown(os.readlink(here), 80)}); fmuloop writes only into "
                              "folders it creates: remove it")


