"""The on-disk cache of compiled step loops, keyed by diagram structure.

An entry is a folder ``<root>/compiled/<key>/`` holding the generated ``step.py``, numba's
cache files of its ``chunk`` function (``__pycache__/``) and, written last, ``meta.json`` with
the key and the sha256 of every file. ``key`` is a hash of everything the machine code depends
on (``structure_key``): the generated source, the byte code of every kernel it calls (and
the source of the modules with numba forms, ``jit.FORM_MODULES``, which the byte code does
not show), the numba types of the arguments, the versions and the CPU; never the parameter
values, which are arguments. So a second run and every parameter variant of a sweep load the entry instead of
compiling.

* ``root``: ``$FMULOOP_CACHE_DIR``, else ``$XDG_CACHE_HOME/fmuloop``, else
  ``~/.cache/fmuloop``; never inside the repository. Deleting it is always safe.
* An entry whose ``meta.json`` is missing or unreadable, names another key, or whose files do
  not match their hashes (corrupted, half written, edited, stale) is rebuilt, never used.
* Building holds an exclusive lock (``<key>.lock``, ``fcntl.flock``): a second process
  compiling the same diagram waits, then loads what the first one built.
"""
from __future__ import annotations

import hashlib
import importlib.util
import json
import platform
import shutil
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from fmuloop.cachedir import ENV_DIR, cache_root  # noqa: F401 (the engine's names for them)
from fmuloop.runner.engine.compiled import codegen, numba_internals
from fmuloop.runner.results.atomic import write_json_atomic, write_text_atomic

SOURCE = "step.py"
META = "meta.json"
FORMAT = 1                        #: bumped when the entry layout changes


def structure_key(source: str, code_digest: str, signature: str) -> str:
    """sha256 of the generated source, the kernels' byte code, the argument types, and the
    versions and CPU the machine code is for."""
    import llvmlite.binding as ll
    import numba
    import numpy

    from fmuloop.runner.engine.compiled import jit
    own = "".join(Path(m.__file__).read_text()
                  for m in (codegen, jit, numba_internals, *jit.FORM_MODULES,
                            sys.modules[__name__]))
    parts = [f"format {FORMAT}", source, code_digest, signature, own,
             f"python {platform.python_version()} {sys.implementation.cache_tag}",
             f"numba {numba.__version__} numpy {numpy.__version__} opt {jit.opt_level()}",
             f"cpu {ll.get_host_cpu_name()} {ll.get_host_cpu_features().flatten()}"]
    return hashlib.sha256("\0".join(parts).encode()).hexdigest()


@dataclass
class Loaded:
    """A loaded ``chunk`` function and how it was obtained."""

    chunk: object
    key: str
    entry: Path
    built: bool              # compiled in this process (False: loaded from the cache)
    seconds: float           # wall time of loading or building


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _files(entry: Path) -> list[Path]:
    """The files meta.json covers: all but itself and Python's own (self-checking) .pyc."""
    return sorted(p for p in entry.rglob("*")
                  if p.is_file() and p.name != META and p.suffix != ".pyc")


def valid(entry: Path, key: str, source: str) -> bool:
    """True when ``entry`` is complete and unchanged: meta.json names ``key``, ``step.py`` is
    ``source`` and every file matches its hash (numba's cache files included)."""
    try:
        meta = json.loads((entry / META).read_text())
        files = meta["files"]
        if meta.get("key") != key or meta.get("format") != FORMAT:
            return False
        if (entry / SOURCE).read_text() != source:
            return False
        present = {p.relative_to(entry).as_posix() for p in _files(entry)}
        if present != set(files) or not any(f.endswith(".nbc") for f in files):
            return False
        return all(_sha(entry / f) == h for f, h in files.items())
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return False


@contextmanager
def _lock(path: Path):
    """An exclusive advisory lock on ``path`` (no-op where fcntl is missing)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+") as f:
        try:
            import fcntl
        except ImportError:            # pragma: no cover - not on POSIX
            yield
            return
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def _import(entry: Path, key: str):
    """Import ``entry/step.py`` as a module of its own; return its ``chunk``."""
    name = f"fmuloop_step_{key[:24]}"
    mod = sys.modules.get(name)
    if mod is not None and Path(mod.__file__) == entry / SOURCE:
        return getattr(mod, codegen.FUNCTION)
    spec = importlib.util.spec_from_file_location(name, entry / SOURCE)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        sys.modules.pop(name, None)
        raise
    return getattr(mod, codegen.FUNCTION)


def load_or_build(key: str, source: str, warm_up) -> Loaded:
    """The ``chunk`` of entry ``key``: loaded when the entry is valid, else (re)built under
    the lock. ``warm_up(chunk)`` calls it once on the run's arguments (zero steps), which makes
    numba load its cached machine code, or compile and save it."""
    root = cache_root() / "compiled"
    entry = root / key
    t0 = time.perf_counter()
    if valid(entry, key, source):
        try:
            chunk = _import(entry, key)
            warm_up(chunk)
            if not chunk.stats.cache_misses:
                return Loaded(chunk, key, entry, False, time.perf_counter() - t0)
        except Exception:  # noqa: BLE001 -- a broken entry is rebuilt below
            pass
    with _lock(root / f"{key}.lock"):
        if valid(entry, key, source):             # built meanwhile by another process
            chunk = _import(entry, key)
            warm_up(chunk)
            return Loaded(chunk, key, entry, False, time.perf_counter() - t0)
        shutil.rmtree(entry, ignore_errors=True)
        sys.modules.pop(f"fmuloop_step_{key[:24]}", None)
        write_text_atomic(entry / SOURCE, source)
        chunk = _import(entry, key)
        warm_up(chunk)                            # compiles; numba writes __pycache__/
        files = {p.relative_to(entry).as_posix(): _sha(p) for p in _files(entry)}
        write_json_atomic(entry / META, {"format": FORMAT, "key": key, "files": files,
                                         "built": time.strftime("%Y-%m-%d %H:%M:%S")})
    return Loaded(chunk, key, entry, True, time.perf_counter() - t0)
