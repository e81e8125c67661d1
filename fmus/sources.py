"""FMUs that ship their C sources: compiled with this machine's C compiler when the FMU has no
binary for this platform, cached by content.

The sources are what the model description lists (FMI 2.0: ``<SourceFiles>`` of the
ModelExchange/CoSimulation element, FMI 2.0 section 2.3; FMI 3.0: ``sources/
buildDescription.xml``, section 2.4.9), read by fmpy into ``buildConfigurations``. The build is
fmpy's: ``fmpy.build.create_cmake_settings`` turns the build configuration (source files,
preprocessor definitions, language standard) into a CMake cache for the CMakeLists.txt fmpy
ships beside the FMI headers, and CMake (the ``cmake`` package fmpy depends on, or one on
PATH) builds it with the system's C compiler. The library is cached under
``<cache root>/fmu-binaries/<sha256 of the .fmu, the platform and fmpy's version>/``
(``fmuloop.cachedir``); an entry is published by renaming a complete folder, under a lock, so
parallel runs of a sweep build it once and never see half of it.
"""
from __future__ import annotations

import fcntl
import hashlib
import os
import shutil
import subprocess
import tempfile
from contextlib import contextmanager
from pathlib import Path

from fmuloop.cachedir import cache_root
from fmuloop.archives import Archive
from fmuloop.errors import FMUError, InputFileError

FORMAT = 1          #: bumped when the build or the entry layout changes


def source_files(md, model_identifier: str | None = None) -> list[str]:
    """The C source files (relative to ``sources/``) of the FMU's build configuration for
    ``model_identifier`` (default: the first); ``[]`` if it ships none."""
    for bc in md.buildConfigurations:
        if model_identifier is None or bc.modelIdentifier in (None, model_identifier):
            return [f for s in bc.sourceFileSets for f in s.sourceFiles]
    return []


def missing_sources(path: str | os.PathLike, files: list[str]) -> list[str]:
    """Those of ``files`` (``source_files``) that the archive does not hold under ``sources/``:
    binary exports often keep a ``<SourceFiles>`` list without shipping the files."""
    with Archive(path, "an FMU") as zf:        # its members checked (fmuloop.archives)
        names = set(zf.names())
    return [f for f in files if f"sources/{f.lstrip('/')}" not in names]


def _key(path: Path, platform: str) -> str:
    import fmpy
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    h.update(f"\0{platform}\0fmpy {fmpy.__version__}\0format {FORMAT}".encode())
    return h.hexdigest()


def _cmake() -> str:
    """The cmake program: the one on PATH, else the ``cmake`` package's (an fmpy dependency)."""
    found = shutil.which("cmake")
    if found:
        return found
    try:
        import cmake
        exe = Path(cmake.CMAKE_BIN_DIR) / "cmake"
        if exe.exists():
            return str(exe)
    except ImportError:
        pass
    return ""


@contextmanager
def _locked(lock: Path):
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def compiled_library(path: str | os.PathLike, md, model_identifier: str, platform: str,
                     name: str = "fmu") -> Path:
    """This platform's shared library ``<model_identifier><ext>`` built from the FMU's sources
    (cached; see the module docstring). Raises ``FMUError`` naming the FMU and the compiler's
    last lines if the build fails."""
    from fmpy import sharedLibraryExtension
    p = Path(path)
    files = source_files(md, model_identifier)
    if not files:
        raise FMUError(name, f"{p.name}: ships no C sources for {model_identifier}")
    missing = missing_sources(p, files)
    if missing:
        raise FMUError(name, f"{p.name}: its model description lists C sources that the "
                             f"archive does not hold: {', '.join('sources/' + f for f in missing)}")
    root = cache_root() / "fmu-binaries"
    entry = root / _key(p, platform)
    lib = entry / (model_identifier + sharedLibraryExtension)
    if lib.is_file():
        return lib
    try:
        with _locked(root / f"{entry.name}.lock"):
            if lib.is_file():                     # built by another process meanwhile
                return lib
            with tempfile.TemporaryDirectory(prefix=".build-", dir=root) as tmp:
                built = _build(p, md, Path(tmp), platform, model_identifier, name)
                stage = Path(tmp) / "entry"
                stage.mkdir()
                shutil.copy2(built, stage / lib.name)
                shutil.rmtree(entry, ignore_errors=True)
                os.replace(stage, entry)
    except OSError as err:
        raise FMUError(name, f"{p.name}: cannot build its C sources in the cache folder "
                             f"{root}: {err}") from err
    return lib


def _build(p: Path, md, tmp: Path, platform: str, model_identifier: str, name: str) -> Path:
    from fmpy import sharedLibraryExtension
    from fmpy.build import create_cmake_settings
    import fmpy

    unzip, build = tmp / "fmu", tmp / "build"
    build.mkdir()
    unzip.mkdir()
    try:                       # within the archive limits, names inside the folder
        with Archive(p, "an FMU") as zf:
            zf.extract(unzip, lambda n: n == "modelDescription.xml" or n.startswith("sources/"))
    except InputFileError as err:
        raise FMUError(name, f"{p.name}: cannot extract its C sources: {err.problem}") from err
    cmake = _cmake()
    if not cmake:
        raise FMUError(name, f"{p.name}: has no binary for this platform ({platform}) and its "
                             "C sources need CMake to build: install cmake (pip install cmake)")
    try:
        create_cmake_settings(unzip, build)
    except Exception as err:  # noqa: BLE001 - fmpy raises bare Exception
        raise FMUError(name, f"{p.name}: cannot read its build description: {err}") from err
    source = Path(fmpy.__file__).parent / "c-code"
    for cmd in ([cmake, "-S", str(source), "-B", str(build)],
                [cmake, "--build", str(build), "--target", "install", "--config", "Release"]):
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode:
            tail = " | ".join(ln.strip() for ln in (proc.stderr or proc.stdout).splitlines()
                              if ln.strip())[-800:]
            raise FMUError(name, f"{p.name}: has no binary for this platform ({platform}) and "
                                 f"compiling its C sources failed ({' '.join(cmd[1:3])}): "
                                 f"{tail or 'no output'}")
    lib = unzip / "binaries" / platform / (model_identifier + sharedLibraryExtension)
    if not lib.is_file():
        raise FMUError(name, f"{p.name}: compiling its C sources made no {lib.name} for "
                             f"{platform}")
    return lib
