"""An import checked before it is written: everything goes to a staging folder first.

``Staging(diagram, overwrite)`` makes a fresh hidden folder inside the diagram's folder (the
same file system, so moving a file out of it is a rename). The importer extracts the FMUs
there and writes the diagram there; ``check`` runs the compile step on that diagram (blocks
built, FMUs instantiated, then stopped: what ``fmuloop validate`` does), so whatever
``fmuloop run`` would refuse is refused by the import, with run's message; ``publish`` then
moves the files to their names. Without ``overwrite`` an existing file of one of those names
is refused before anything is extracted (and a file that appears meanwhile is never
replaced: publishing links the file to its name, which fails if the name is taken); with it
the old files are replaced, but a name that is a symbolic link is refused either way (nothing
is written through one). On any failure the staging folder, the files published so far and
the folders the import created are removed (replaced files are restored): a failed import
leaves nothing behind.
"""
from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from fmuloop.errors import FmuloopError

from .xmlsafe import SSPError


class Staging:
    """See the module docstring; use as a context manager around the whole import."""

    def __init__(self, diagram: Path, overwrite: bool):
        self.diagram, self.overwrite = diagram, overwrite
        self.out = diagram.parent
        self.created: list[Path] = []
        self.published: list[tuple[Path, Path | None]] = []     # (name, backup of the old)
        self.tmp: Path | None = None

    def __enter__(self) -> "Staging":
        folder = self.out
        missing = []
        while not folder.exists() and not folder.is_symlink():
            missing.append(folder)
            folder = folder.parent
        if not folder.is_dir():
            raise SSPError(f"{self.diagram}: cannot write the diagram: {folder} is not a folder")
        try:
            for f in reversed(missing):
                f.mkdir()
                self.created.append(f)
            self.tmp = Path(tempfile.mkdtemp(prefix=".fmuloop-import-", dir=self.out))
        except OSError as err:
            self._remove_created()
            raise SSPError(f"{self.diagram}: cannot write the diagram: "
                           f"{err.strerror or err}") from None
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self._roll_back()
        if self.tmp is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
        if exc_type is not None:
            self._remove_created()

    def path(self, name: str) -> Path:
        """Where the file ``name`` is staged."""
        return self.tmp / name

    def check_targets(self, names: list[str]) -> None:
        """Refuse names that are taken (without ``overwrite``) or symbolic links."""
        for name in names:
            target = self.out / name
            if target.is_symlink():
                raise SSPError(f"{target} is a symbolic link; the import writes no file "
                               "through one (remove it, or choose another -o)")
            if target.exists() and not self.overwrite:
                raise SSPError(f"{target} exists; the import does not overwrite files "
                               "(--overwrite replaces them, or choose another -o)")
            if target.is_dir():
                raise SSPError(f"{target} is a folder; the import would write a file there")

    def check(self, display: str) -> None:
        """The compile step on the staged diagram (its blocks started and stopped), in a
        forked child where the system has one (the FMUs' native code runs there: one that
        crashes takes only the child with it). Its errors are run's, with ``display`` (the
        diagram's name as the user gave it) for the staged path."""
        staged = str(self.path(self.diagram.name))
        failure = _checked_in_child(staged) if hasattr(os, "fork") else _checked(staged)
        if failure is not None:
            msg = failure.replace(staged, display).replace(str(self.tmp), str(self.out))
            raise SSPError(f"{msg} (fmuloop run would refuse the diagram this import writes; "
                           "nothing was written)")

    def publish(self, names: list[str]) -> None:
        """Move the staged ``names`` to the output folder, in order (the diagram last)."""
        self.check_targets(names)
        for name in names:
            src, target = self.path(name), self.out / name
            try:
                if self.overwrite and target.exists():
                    backup = self.tmp / f".old.{name}"
                    os.replace(target, backup)
                    self.published.append((target, backup))
                    os.replace(src, target)
                else:
                    try:
                        os.link(src, target)
                    except FileExistsError:
                        raise SSPError(f"{target} appeared while the import ran; not "
                                       "overwritten (nothing was written)") from None
                    except OSError:             # a file system without hard links
                        if target.exists() or target.is_symlink():
                            raise SSPError(f"{target} appeared while the import ran; not "
                                           "overwritten (nothing was written)") from None
                        os.replace(src, target)
                    self.published.append((target, None))
            except OSError as err:
                raise SSPError(f"cannot write {target}: {err.strerror or err}") from None

    def _roll_back(self) -> None:
        for target, backup in reversed(self.published):
            try:
                if backup is not None:
                    os.replace(backup, target)
                else:
                    os.unlink(target)
            except OSError:
                pass
        self.published = []

    def _remove_created(self) -> None:
        for folder in reversed(self.created):
            try:
                folder.rmdir()
            except OSError:
                pass


def _checked(staged: str) -> str | None:
    """What the compile step refuses in the diagram ``staged`` (its message), or None."""
    from fmuloop.runner.app.compile import check_diagram
    from fmuloop.runner.frontend.diagram import load_diagram

    try:
        check_diagram(load_diagram(staged), plots=False)
    except FmuloopError as err:
        return str(err)
    return None


def _checked_in_child(staged: str) -> str | None:
    """``_checked`` in a forked child; a child that dies says how (a crash in an FMU's code
    while it was instantiated or initialized)."""
    import traceback

    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:                                        # pragma: no cover - the child
        os.close(r)
        try:
            text = "ok" if (m := _checked(staged)) is None else "refused:" + m
        except BaseException:                           # noqa: BLE001 - a defect: say it all
            text = "bug:" + traceback.format_exc()
        with os.fdopen(w, "wb") as f:
            f.write(text.encode("utf-8", "backslashreplace"))
        os._exit(0)
    os.close(w)
    try:
        with os.fdopen(r, "rb") as f:
            text = f.read().decode("utf-8")
        _, status = os.waitpid(pid, 0)
    except BaseException:
        _kill_and_reap(pid)
        raise
    if text == "ok":
        return None
    if text.startswith("refused:"):
        return text[len("refused:"):]
    if text.startswith("bug:"):
        raise RuntimeError(f"checking the imported diagram failed:\n{text[4:]}")
    how = f"signal {os.WTERMSIG(status)}" if os.WIFSIGNALED(status) else \
        f"exit code {os.WEXITSTATUS(status)}"
    return (f"{staged}: checking the diagram, an FMU's native code ended the process "
            f"({how}) while its blocks were built and started")


def _kill_and_reap(pid: int) -> None:
    import signal
    try:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
    except OSError:
        pass
