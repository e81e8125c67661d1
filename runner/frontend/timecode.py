"""The on-disk cache of time functions' generated code, so that a run whose time expressions
were compiled before does not import sympy (a large share of every short ``fmuloop``
process, and of the parent of a sweep before anything runs).

An entry ``<root>/timefunc/<hash>.json`` holds, for one tuple of component texts, the number of
components, whether they are constant, every piece of code generated for them (generation
key -> source, see ``TimeFunction.from_code``; a kernel a block asked for is added when first
generated) and the numbers each kernel reads (generation key -> floats). ``<hash>`` covers the texts, the sympy and Python versions and the source of the
two modules the code depends on (core/timefunc.py, runner/frontend/expr.py): an edit of
either, or another sympy, starts new entries. Only texts that compiled (every check of
``time_function`` passed) get an entry. An unreadable, foreign or tampered entry is ignored
(a source that fails the generated-code whitelist is never run); a cache folder that cannot be
written costs only the speed. ``root`` is the compiled loops' (engine/compiled/cache.py:
``$FMULOOP_CACHE_DIR``, ...).
"""
from __future__ import annotations

import functools
import hashlib
import json
import platform
from pathlib import Path

FORMAT = 2                        #: bumped when the entry layout changes (2: constants)


@functools.cache
def _code_version() -> str:
    from importlib import metadata

    import fmuloop.timefunc as timefunc
    try:
        sympy = metadata.version("sympy")
    except metadata.PackageNotFoundError:
        sympy = "?"
    own = "".join(Path(f).read_text(encoding="utf-8")                  # expr.py: this folder's
                  for f in (timefunc.__file__, Path(__file__).with_name("expr.py")))
    python = platform.python_version()
    return hashlib.sha256(f"format {FORMAT}\0sympy {sympy}\0python {python}\0{own}"
                          .encode()).hexdigest()


def entry_path(texts: tuple[str, ...]) -> Path:
    """The entry of ``texts`` under the cache root."""
    from fmuloop.runner.engine.compiled.cache import cache_root

    h = hashlib.sha256(json.dumps([_code_version(), list(texts)]).encode()).hexdigest()
    return cache_root() / "timefunc" / f"{h[:32]}.json"


def load(texts: tuple[str, ...]) -> dict | None:
    """The entry of ``texts`` (``{n, constant, code}``), None if there is none usable."""
    try:
        e = json.loads(entry_path(texts).read_text(encoding="utf-8"))
        if e.get("format") != FORMAT or e.get("texts") != list(texts):
            return None
        n, constant, code, consts = e["n"], e["constant"], e["code"], e["constants"]
        if not (type(n) is int and n > 0 and type(constant) is bool and isinstance(code, dict)
                and all(isinstance(k, str) and isinstance(v, str) for k, v in code.items())
                and isinstance(consts, dict) and all(
                    k in code and isinstance(v, list) and all(type(c) is float for c in v)
                    for k, v in consts.items())):
            return None
        return {"n": n, "constant": constant, "code": code, "constants": consts}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None


def record(f) -> None:
    """The ``on_code`` of ``TimeFunction``: store the code of ``f`` in its entry (rewritten
    atomically; code another process added meanwhile is kept)."""
    from fmuloop.runner.results.atomic import write_json_atomic

    old = load(f.texts)
    code = {**old["code"], **f.code} if old is not None else dict(f.code)
    consts = {**old["constants"], **f.constants} if old is not None else dict(f.constants)
    try:
        write_json_atomic(entry_path(f.texts), {"format": FORMAT, "texts": list(f.texts),
                                                "n": f.n, "constant": f.constant,
                                                "code": code, "constants": consts},
                          indent=None)
    except OSError:                 # OutputError too: a cache that cannot be written is slower
        pass
