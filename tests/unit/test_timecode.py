"""The disk cache of time functions' code (runner/frontend/timecode.py): a time expression
compiled before is rebuilt from its code without importing sympy, generates the same code and
values, still gets sympy for code it never generated, and a broken or tampered entry is
compiled anew, never run."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fmuloop.errors import DiagramError
from fmuloop.runner.frontend import timecode

TEXTS = ["0.5*sin(2*t)", "0.5*cos(2*t) + abs(t - 1)"]
SLOTS = [(0, 0, 0), (1, 1, 0), (2, 2, 0), (0, 3, 0), (1, 3, 2)]

# in a fresh process: the texts' time function, its kernel and values, and whether sympy was
# imported; EXTRA asks for a kernel the first process never generated
PROBE = """
import json, sys
from fmuloop.runner.frontend.expr import time_function
f = time_function({texts!r})
k = f.kernel({slots!r})
if {extra!r}:
    f.kernel([(2, 0, 1)], arrays="y")
print(json.dumps({{"sympy": "sympy" in sys.modules, "source": f.source,
                  "kernel": k.__fmuloop_source__, "values": f.values(0.3),
                  "numbers": f.constants_of(k).tolist(),
                  "constant": f.constant, "n": f.n}}))
"""


def probe(cache: Path, extra: bool = False, texts=TEXTS) -> dict:
    env = dict(os.environ, FMULOOP_CACHE_DIR=str(cache))
    p = subprocess.run([sys.executable, "-c", PROBE.format(texts=texts, slots=SLOTS,
                                                           extra=extra)],
                       env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


def entries(cache: Path) -> list[Path]:
    return sorted((cache / "timefunc").glob("*.json"))


def test_second_process_needs_no_sympy_and_generates_the_same(tmp_path):
    first = probe(tmp_path)
    assert first["sympy"] and len(entries(tmp_path)) == 1
    again = probe(tmp_path)
    assert not again["sympy"]
    assert again == {**first, "sympy": False}


def test_code_never_generated_still_comes_from_sympy_and_is_kept(tmp_path):
    probe(tmp_path)
    more = probe(tmp_path, extra=True)
    assert more["sympy"]                        # the new kernel needed the expressions
    assert not probe(tmp_path, extra=True)["sympy"]    # and is in the entry now
    assert len(entries(tmp_path)) == 1


def test_tampered_or_broken_entries_are_compiled_anew(tmp_path):
    first = probe(tmp_path)
    (e,) = entries(tmp_path)
    data = json.loads(e.read_text())
    key = next(iter(data["code"]))
    data["code"][key] = "def _w(t):\n    return __import__('os').system('true')\n"
    e.write_text(json.dumps(data))
    again = probe(tmp_path)                     # whitelist refused it: sympy compiled it again
    assert again["sympy"] and again["source"] == first["source"]
    data = json.loads(e.read_text())
    (kkey,) = data["constants"]                 # the kernel's numbers, not floats: refused
    data["constants"][kkey] = ["__import__"]
    e.write_text(json.dumps(data))
    again = probe(tmp_path)
    assert again["sympy"] and again["numbers"] == first["numbers"]
    e.write_text("{not json")
    assert probe(tmp_path)["sympy"]
    e.write_text(json.dumps({**json.loads(e.read_text()), "texts": ["t"]}))
    assert probe(tmp_path)["values"] == first["values"]


def test_an_entry_is_for_its_texts_and_this_code_only(tmp_path, monkeypatch):
    monkeypatch.setenv("FMULOOP_CACHE_DIR", str(tmp_path))
    a = timecode.entry_path(("t",))
    assert a != timecode.entry_path(("t", "t")) and a.parent == tmp_path / "timefunc"
    assert timecode.load(("t",)) is None


def test_failing_expressions_leave_no_entry(tmp_path, monkeypatch):
    from fmuloop.runner.frontend.expr import time_function
    monkeypatch.setenv("FMULOOP_CACHE_DIR", str(tmp_path))
    for bad in ("1/(t-t)", "t/0", "t @ t", "(2*t)**10**4", "x*t"):
        with pytest.raises(DiagramError):
            time_function(bad)
    assert entries(tmp_path) == []


def test_an_unwritable_cache_costs_only_speed(tmp_path, monkeypatch):
    from fmuloop.runner.frontend import expr
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("FMULOOP_CACHE_DIR", str(blocker))     # a file: no folder inside it
    monkeypatch.setattr(expr, "_CACHE", {})
    f = expr.time_function("3*t**2 + 1")
    assert f.values(2.0) == (13.0, 12.0, 6.0)


def test_lazy_expressions_and_pickling_of_a_function_from_code(tmp_path, monkeypatch):
    import pickle

    import sympy as sp

    from fmuloop.runner.frontend import expr
    monkeypatch.setenv("FMULOOP_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(expr, "_CACHE", {})
    f = expr.time_function("exp(-t)*sin(3*t)")
    monkeypatch.setattr(expr, "_CACHE", {})
    g = expr.time_function("exp(-t)*sin(3*t)")
    assert g is not f and g._exprs is None              # from the disk entry
    assert g.exprs == f.exprs                           # parsed when asked for
    assert sp.simplify(g.exprs[1][0] - sp.diff(f.exprs[0][0], sp.Symbol("t", real=True))) == 0
    h = pickle.loads(pickle.dumps(g))
    assert h.values(0.7) == f.values(0.7) and h.source == f.source
