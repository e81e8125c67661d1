"""The cache of compiled loops, as a user meets it through ``fmuloop run --backend compiled``:
a parameter change, another fixed-step solver or another wiring of the same blocks reuses the
compiled code (the schedule is data), a new kind of block compiles anew, a corrupted or stale entry is rebuilt (never used), two processes compiling the
same diagram at once both succeed with one compile."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fmuloop.runner.engine.compiled import cache

from .diagrams import TINY

CMD = [sys.executable, "-m", "fmuloop.runner", "run"]


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    """A cache folder of this module's own (the builds here must start cold)."""
    return tmp_path_factory.mktemp("cache")


def start(tmp: Path, cdir: Path, out: str, *sets: str) -> subprocess.Popen:
    f = tmp / "tiny.yaml"
    if not f.exists():
        f.write_text(TINY)
    args = [a for s in sets for a in ("--set", s)]
    return subprocess.Popen(CMD + [str(f), "--backend", "compiled", "--no-plots", "--out",
                                   str(tmp / out), *args],
                            env=dict(os.environ, FMULOOP_CACHE_DIR=str(cdir)),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(proc: subprocess.Popen, tmp: Path, out: str) -> tuple[dict, float]:
    """(run.json's backend record, the final value of sys.y) of a finished run."""
    stdout, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 0, stderr
    assert "Traceback" not in stderr and "note" not in stderr, stderr
    info = json.loads((tmp / out / "run.json").read_text())["backend"]
    assert info["backend"] == "compiled", info
    return info, json.loads((tmp / out / "metrics.json").read_text())["y_end"]


def run(tmp, cdir, out, *sets):
    return finish(start(tmp, cdir, out, *sets), tmp, out)


@pytest.fixture(scope="module")
def base(tmp_path_factory, cache_dir):
    """The first (cold) run of the tiny diagram."""
    tmp = tmp_path_factory.mktemp("runs")
    info, y = run(tmp, cache_dir, "base")
    return tmp, info, y


def entry(cdir: Path, info: dict) -> Path:
    (e,) = [p for p in (cdir / "compiled").iterdir() if p.name.startswith(info["key"])
            and p.is_dir()]
    return e


def test_first_run_compiles_and_writes_the_entry(base, cache_dir):
    tmp, info, y = base
    assert info["cache"] == "built"
    e = entry(cache_dir, info)
    meta = json.loads((e / "meta.json").read_text())
    assert meta["key"] == e.name and any(f.endswith(".nbc") for f in meta["files"])
    assert y == pytest.approx(1.0 - 0.5 * np.exp(-0.05), abs=1e-9)   # x' = -x + 1, x0 = 0.5


def test_parameter_and_solver_changes_reuse_the_compiled_code(base, cache_dir):
    tmp, info, y = base
    i2, y2 = run(tmp, cache_dir, "param", "blocks.sys.params.A=[[-2.0]]",
                 "blocks.c.params.value=[3.0]")
    assert i2["cache"] == "loaded" and i2["key"] == info["key"]
    assert y2 == pytest.approx(1.5 - 1.0 * np.exp(-0.1), abs=1e-9)    # x' = -2x + 3
    i3, y3 = run(tmp, cache_dir, "euler", "simulation.solver=euler")
    assert i3["cache"] == "loaded" and i3["key"] == info["key"]       # the tableau is data
    assert y3 != y and y3 == pytest.approx(y, abs=1e-4)


def test_a_different_wire_reuses_the_compiled_code(base, cache_dir):
    tmp, info, y = base
    i2, y2 = run(tmp, cache_dir, "wire", "connections=[c2.y -> sys.u]")
    assert i2["cache"] == "loaded" and i2["key"] == info["key"]
    assert y2 == pytest.approx(2.0 - 1.5 * np.exp(-0.05), abs=1e-9)


def test_two_processes_compiling_a_new_block_at_once(base, cache_dir):
    """A new block is a new structure: compiled once, by one of two processes started
    together; the other waits for it and loads; both get the same numbers."""
    tmp, info, _ = base
    sets = ("blocks.g={type: gain, params: {k: 2.0}}", "connections=[c.y -> g.u, g.y -> sys.u]")
    procs = [start(tmp, cache_dir, f"twin{i}", *sets) for i in range(2)]
    results = [finish(p, tmp, f"twin{i}") for i, p in enumerate(procs)]
    assert sorted(r[0]["cache"] for r in results) == ["built", "loaded"]
    assert results[0][0]["key"] == results[1][0]["key"] != info["key"]
    assert results[0][1] == results[1][1] == pytest.approx(2.0 - 1.5 * np.exp(-0.05), abs=1e-9)
    assert (tmp / "twin0" / "signals.csv").read_text() == \
        (tmp / "twin1" / "signals.csv").read_text()


@pytest.mark.parametrize("damage", ["truncate the machine code", "edit the generated source"])
def test_a_damaged_entry_is_rebuilt_never_used(base, cache_dir, damage):
    tmp, info, y = base
    e = entry(cache_dir, info)
    if damage == "truncate the machine code":
        (nbc,) = (e / "__pycache__").glob("*.nbc")
        nbc.write_bytes(nbc.read_bytes()[:100])
    else:
        (e / "step.py").write_text((e / "step.py").read_text() + "\nN_STEPS = 0\n")
    out = "damaged-" + damage.split()[0]
    i2, y2 = run(tmp, cache_dir, out)
    assert i2["cache"] == "built" and i2["key"] == info["key"]
    assert y2 == y
    assert cache.valid(e, info_key(e), (e / "step.py").read_text())


def info_key(e: Path) -> str:
    return json.loads((e / "meta.json").read_text())["key"]


# ------------------------------------------------------------------ the entry check alone
def fake_entry(tmp: Path) -> tuple[Path, str, str]:
    e = tmp / "k"
    (e / "__pycache__").mkdir(parents=True)
    (e / "step.py").write_text("source")
    (e / "__pycache__" / "step.chunk-1.py311.nbi").write_bytes(b"index")
    (e / "__pycache__" / "step.chunk-1.py311.1.nbc").write_bytes(b"code")
    files = {f: cache._sha(e / f) for f in ("step.py", "__pycache__/step.chunk-1.py311.nbi",
                                              "__pycache__/step.chunk-1.py311.1.nbc")}
    (e / "meta.json").write_text(json.dumps({"format": cache.FORMAT, "key": "k",
                                             "files": files}))
    return e, "k", "source"


@pytest.mark.parametrize("damage, ok", [
    ("none", True), ("meta missing", False), ("meta garbage", False), ("other key", False),
    ("a file missing", False), ("an extra file", False), ("other source", False),
    ("index changed", False), ("a .pyc of Python's own", True)])
def test_entry_check(tmp_path, damage, ok):
    e, key, src = fake_entry(tmp_path)
    if damage == "meta missing":
        (e / "meta.json").unlink()
    elif damage == "meta garbage":
        (e / "meta.json").write_text("{not json")
    elif damage == "other key":
        key = "other"
    elif damage == "a file missing":
        (e / "__pycache__" / "step.chunk-1.py311.nbi").unlink()
    elif damage == "an extra file":
        (e / "__pycache__" / "step.chunk-1.py311.2.nbc").write_bytes(b"more")
    elif damage == "other source":
        src = "source, changed"
    elif damage == "index changed":
        (e / "__pycache__" / "step.chunk-1.py311.nbi").write_bytes(b"indeX")
    elif damage == "a .pyc of Python's own":
        (e / "__pycache__" / "step.cpython-311.pyc").write_bytes(b"pyc")
    assert cache.valid(e, key, src) is ok


def test_cache_folder_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("FMULOOP_CACHE_DIR", str(tmp_path / "mine"))
    assert cache.cache_root() == tmp_path / "mine"
    monkeypatch.delenv("FMULOOP_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.cache_root() == tmp_path / "xdg" / "fmuloop"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache.cache_root() == tmp_path / "home" / ".cache" / "fmuloop"


def test_a_kernels_key_does_not_follow_reference_counts():
    """``code_digest`` is the same whoever else holds a kernel's constants. numba's compiling
    holds them: ``marshal.dumps`` then flags them (its output follows reference counts), and
    a sweep's workers, forked after their parent compiled the loop, computed another key and
    compiled it again."""
    import marshal

    from fmuloop.runner.engine.compiled.jit import code_digest

    ns = {"__name__": "fmuloop.probe"}
    exec(compile("def k(x):\n    return x * 2.5 + 1.25\n", "<probe>", "exec"), ns)
    k = ns["k"]
    before, dumped = code_digest([k]), marshal.dumps(k.__code__)
    held = [c for c in k.__code__.co_consts if isinstance(c, float)]   # noqa: F841
    assert marshal.dumps(k.__code__) != dumped          # the trap the key must not fall in
    assert code_digest([k]) == before


def test_a_process_that_compiled_a_loop_loads_it_again(tmp_path, monkeypatch):
    """In the process that compiled it (a sweep's parent, whose workers fork from it) the
    same structure has the same key: its second run loads (pd_robot: the robot's kernels hold
    the float constants that numba's compiling refers to)."""
    from fmuloop.runner.app.api import load_diagram, run_diagram

    monkeypatch.setenv("FMULOOP_CACHE_DIR", str(tmp_path / "cache"))
    path = Path(__file__).resolve().parents[2] / "diagrams" / "pd_robot.yaml"
    infos = [run_diagram(load_diagram(path, ["simulation.backend=compiled", "plots=[]",
                                             "simulation.stop_time=0.01",
                                             f"blocks.ctrl.params.kp={kp}"]),
                         out_dir=None, plots=False).backend for kp in (20, 30)]
    assert [i["cache"] for i in infos] == ["built", "loaded"], infos
    assert infos[0]["key"] == infos[1]["key"]


def test_only_the_loops_own_function_passes_run_at_level_0(monkeypatch):
    """``loop_options`` lowers the function passes of the loop's library alone (numba names
    it after the generated function), while the loop compiles, and restores numba after."""
    from numba.core import codegen as numba_codegen, config

    from fmuloop.runner.engine.compiled import codegen, jit

    seen = []
    lib = numba_codegen.CPUCodeLibrary
    monkeypatch.setattr(lib, "_optimize_functions",
                        lambda self, module: seen.append((self.name, int(config.OPT))))
    original = lib._optimize_functions

    class Library:
        def __init__(self, name):
            self.name = name

    import llvmlite.binding as ll
    module = ll.parse_assembly("")         # the other libraries' functions are marked inlined
    assert jit.LOOP_NAME == codegen.FUNCTION
    with jit.loop_options():
        level = int(config.OPT)
        for name in (codegen.FUNCTION, "two_link_robot_output"):
            lib._optimize_functions(Library(name), module)
    lib._optimize_functions(Library(codegen.FUNCTION), module)
    assert seen == [(codegen.FUNCTION, 0), ("two_link_robot_output", level),
                    (codegen.FUNCTION, int(config.OPT))]
    assert level == jit.opt_level() and lib._optimize_functions is original


EXPR = """\
simulation: {stop_time: 0.05, step: 1.0e-3, solver: rk4, seed: 1}
blocks:
  src: {type: expression, params: {expr: ["2*sin(t/10) + 5"]}}
  d:   {type: delay_line, params: {n: 1, tau_ms: "2*sin(t/10) + 5"}}
  sys: {type: state_space, params: {A: [[-1.0]], B: [[1.0]], x0: [0.0]}}
connections: [src.y -> d.u, d.u_tau -> sys.u]
log: [sys.y, d.tau]
metrics:
  y_end: {kind: final, signal: sys.y}
"""


def test_a_time_expressions_numbers_are_data_its_form_is_structure(tmp_path, monkeypatch):
    """Other numbers in the same expressions (Tables 6-1/6-2 sweep the delay's) load the
    compiled loop and give the interpreted backend's numbers; another function compiles."""
    from fmuloop.runner.app.api import load_diagram, run_diagram

    monkeypatch.setenv("FMULOOP_CACHE_DIR", str(tmp_path / "cache"))
    f = tmp_path / "expr.yaml"
    f.write_text(EXPR)

    def go(backend, src, tau):
        d = load_diagram(f, [f"simulation.backend={backend}", f"blocks.src.params.expr=[{src}]",
                             f"blocks.d.params.tau_ms={tau}"])
        r = run_diagram(d, out_dir=None, plots=False)
        return r.backend, r.metrics["y_end"]

    first, _ = go("compiled", "2*sin(t/10) + 5", "2*sin(t/10) + 5")
    again, y = go("compiled", "3*sin(t/5) + 10", "4*sin(t/20) + 7.5")
    _, y_ref = go("interpreted", "3*sin(t/5) + 10", "4*sin(t/20) + 7.5")
    other, _ = go("compiled", "3*cos(t/5) + 10", "4*sin(t/20) + 7.5")
    assert first["cache"] == "built" and again["cache"] == "loaded"
    assert again["key"] == first["key"] and other["cache"] == "built"
    assert y == y_ref                  # x' = u(t - tau) - x, u = 10 delayed by 7.5 ms, x(0) = 0
    assert y == pytest.approx(10 * (1 - np.exp(-(0.05 - 0.0075))), rel=0.02)
