"""The numba internals the compiled backend uses (runner/engine/compiled/numba_internals.py)
still apply to the installed numba, and pyproject.toml pins numba to the range they are known
for: a numba that changes one fails here instead of compiling slower or running slower."""
from __future__ import annotations

import re
import sys
from pathlib import Path

from fmuloop.runner.engine.compiled import jit, numba_internals

ROOT = Path(__file__).resolve().parents[2]


def test_every_internal_applies_to_the_installed_numba():
    assert numba_internals.problems() == []


def test_pyproject_pins_numba_to_the_supported_range():
    if sys.version_info >= (3, 11):
        import tomllib
    else:
        import tomli as tomllib
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    pin = next(d for d in deps if re.match(r"numba\b", d))
    lo, hi = ("%d.%d" % v for v in numba_internals.SUPPORTED)
    assert pin.replace(" ", "") == f"numba>={lo},<{hi}", pin


def test_the_light_passes_reach_the_loop_library_alone(monkeypatch):
    """A real compile of a function named as the generated loop, and one of another name,
    under ``loop_options``: the wrapped numba method sees the loop's library at level 0."""
    from numba import njit
    from numba.core import codegen as numba_codegen, config

    lib = numba_codegen.CPUCodeLibrary
    real = lib._optimize_functions
    seen = []

    def spy(self, ll_module):
        seen.append((self.name, int(config.OPT)))
        return real(self, ll_module)
    monkeypatch.setattr(lib, "_optimize_functions", spy)
    ns: dict = {}
    exec(f"def {jit.LOOP_NAME}(x):\n    return x + 1\n\ndef other(x):\n    return x * 2\n", ns)
    with jit.loop_options():
        level = int(config.OPT)
        assert njit(ns[jit.LOOP_NAME])(1) == 2 and njit(ns["other"])(2) == 4
    names = {name: opt for name, opt in seen}
    loop = [opt for name, opt in seen if name == jit.LOOP_NAME]
    assert loop and set(loop) == {0}, seen
    assert any(opt == level for name, opt in seen if name != jit.LOOP_NAME), names
    assert lib._optimize_functions is spy                     # restored after


def test_the_entry_point_is_the_machine_code():
    from numba import njit
    f = njit(lambda a, b: a + b)
    assert numba_internals.entry_point(f, (1.0, 2.0)) is f   # not compiled for them yet
    f(1.0, 2.0)
    ep = numba_internals.entry_point(f, (1.0, 2.0))
    assert ep is not f and ep(1.0, 2.0) == 3.0
