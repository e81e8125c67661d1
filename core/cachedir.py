"""Where fmuloop caches what it builds (compiled step loops, time functions' generated code,
binaries compiled from FMU sources): ``$FMULOOP_CACHE_DIR``, else ``$XDG_CACHE_HOME/fmuloop``,
else ``~/.cache/fmuloop``; never inside the repository. Deleting it is always safe."""
from __future__ import annotations

import os
from pathlib import Path

ENV_DIR = "FMULOOP_CACHE_DIR"


def cache_root() -> Path:
    """The cache folder (see the module docstring)."""
    env = os.environ.get(ENV_DIR)
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "fmuloop"
