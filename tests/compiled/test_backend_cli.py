"""Choosing the backend from the command line: ``--backend`` on run, validate and sweep; a
diagram that cannot compile runs interpreted with one line naming the setting (blocks without
kernels run in Python from the compiled loop: tests/compiled/test_python_blocks.py)."""
from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
CMD = [sys.executable, "-m", "fmuloop.runner"]
PD = str(ROOT / "diagrams" / "pd_robot.yaml")
#: pd_robot with the input block of an exported FMU (here constant)
EXT = f"extends: {PD}\nblocks:\n  ext: {{type: external_input, params: {{shape: 2}}}}\n"


@pytest.fixture
def ext(tmp_path) -> str:
    f = tmp_path / "ext.yaml"
    f.write_text(EXT)
    return str(f)


def cli(*args):
    p = subprocess.run(CMD + list(args), capture_output=True, text=True, timeout=900)
    assert "Traceback" not in p.stderr, p.stderr
    return p


def test_validate_says_which_backend_a_diagram_gets(ext):
    lines = {}
    for name, args in {"pd": (PD,), "pd compiled": (PD, "--backend", "compiled"),
                       "ext compiled": (ext, "--backend", "compiled"),
                       "rk45": (PD, "--backend", "compiled", "--set", "simulation.solver=RK45")
                       }.items():
        p = cli("validate", *args)
        assert p.returncode == 0, p.stderr
        lines[name] = p.stdout.splitlines()[-1]
    assert lines == {
        "pd": "backend: interpreted (--backend compiled would compile it)",
        "pd compiled": "backend: compiled",
        "ext compiled": "backend: compiled",
        "rk45": "backend: interpreted (simulation.solver 'RK45' is a variable-step scipy "
                "solver (compiled: euler, rk4))"}


def test_without_numba_a_diagram_runs_interpreted_and_validate_says_so(monkeypatch, capsys):
    """Whether numba is there is looked up, not imported (``fmuloop validate`` stays fast)."""
    import importlib.util

    from fmuloop.runner.app.cli import main

    find = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "numba" else find(name, *a))
    assert main(["validate", PD, "--backend", "compiled"]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == \
        "backend: interpreted (numba is not installed (pip install numba))"


def test_an_external_input_runs_compiled(tmp_path, ext):
    p = cli("run", ext, "--backend", "compiled", "--no-plots", "--out", str(tmp_path / "o"),
            "--set", "simulation.stop_time=0.02")
    assert p.returncode == 0, p.stderr
    assert not [ln for ln in p.stderr.splitlines() if ln.startswith("fmuloop: note: backend")]
    info = json.loads((tmp_path / "o" / "run.json").read_text())["backend"]
    assert info["backend"] == "compiled" and "python" not in info


def test_a_scipy_solver_runs_interpreted_with_one_note(tmp_path):
    p = cli("run", PD, "--backend", "compiled", "--no-plots", "--out", str(tmp_path),
            "--set", "simulation.stop_time=0.05", "--set", "simulation.solver=RK45")
    assert p.returncode == 0, p.stderr
    assert "fmuloop: note: backend compiled: simulation.solver 'RK45' is a variable-step " \
           "scipy solver (compiled: euler, rk4); running interpreted" in p.stderr


def summary(out: Path) -> dict:
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    return {r[0]: [float(x) for x in r[3:5]] for r in rows[1:]}


def test_sweep_with_the_compiled_backend_matches_the_interpreted_one(tmp_path):
    f = tmp_path / "sweep.yaml"
    f.write_text("grid:\n  blocks.ctrl.params.kp: [10, 30]\n  blocks.ctrl.params.kd: [2, 5]\n")
    sets = ["--set", "simulation.stop_time=0.3", "--workers", "2"]
    res = {}
    for backend in ("interpreted", "compiled"):
        out = tmp_path / backend
        p = cli("sweep", PD, str(f), "--out", str(out), "--backend", backend, *sets)
        assert p.returncode == 0, p.stderr
        assert f"backend {backend}" in p.stderr.splitlines()[0]
        res[backend] = summary(out)
        for v in ("000", "001", "002", "003"):
            info = json.loads((out / v / "run.json").read_text())["backend"]
            assert info["backend"] == backend
    assert res["compiled"].keys() == res["interpreted"].keys() and len(res["compiled"]) == 4
    for v, q in res["interpreted"].items():
        np.testing.assert_allclose(res["compiled"][v], q, rtol=1e-9, atol=1e-12)


def test_tune_with_the_compiled_backend_evaluates_as_the_interpreted_one(tmp_path):
    """The tune of tests/cli/test_tune.py (a box with a diverging region) on both backends:
    the same evaluations, objectives and failures (named the same way), one compile."""
    from tests.cli.test_tune import DIAGRAM, TUNE, history

    d, t = tmp_path / "quad.yaml", tmp_path / "quad_tune.yaml"
    d.write_text(DIAGRAM)
    t.write_text(TUNE.replace("budget: 24", "budget: 12").replace("budget: 36", "budget: 8"))
    rows = {}
    for backend in ("interpreted", "compiled"):
        p = cli("tune", str(d), str(t), "--out", str(tmp_path / backend), "--workers", "2",
                "--backend", backend)
        assert p.returncode == 0, p.stderr
        assert f"backend {backend}" in p.stderr.splitlines()[0]
        rows[backend] = history(tmp_path / backend)
    a, c = rows["interpreted"], rows["compiled"]
    assert len(a) == len(c) == 20
    assert any(r["status"] == "failed" for r in c)            # divergence caught compiled
    for ra, rc in zip(sorted(a, key=lambda r: int(r["eval"])),
                      sorted(c, key=lambda r: int(r["eval"]))):
        assert (ra["k0"], ra["k1"], ra["status"]) == (rc["k0"], rc["k1"], rc["status"])
        assert float(rc["objective"]) == pytest.approx(float(ra["objective"]), rel=1e-9)
        if ra["status"] == "failed":
            assert "simulation diverged" in rc["message"] and "block 'sys'" in rc["message"]


def test_sweep_workers_inherit_the_step_loop_the_parent_built(tmp_path):
    """With an empty cache folder the sweep process builds the loop once before its workers
    fork: every variant reports the machine code as loaded (none compiles it again)."""
    import os

    from .diagrams import TINY

    d, f = tmp_path / "tiny.yaml", tmp_path / "sweep.yaml"
    d.write_text(TINY)
    f.write_text("grid:\n  blocks.c.params.value: [[1.0], [2.0], [3.0]]\n")
    env = dict(os.environ, FMULOOP_CACHE_DIR=str(tmp_path / "cache"))
    p = subprocess.run(CMD + ["sweep", str(d), str(f), "--out", str(tmp_path / "out"),
                              "--backend", "compiled", "--workers", "2"],
                       capture_output=True, text=True, timeout=900, env=env)
    assert p.returncode == 0, p.stderr
    infos = [json.loads((tmp_path / "out" / v / "run.json").read_text())["backend"]
             for v in ("000", "001", "002")]
    assert [i["backend"] for i in infos] == ["compiled"] * 3
    assert [i["cache"] for i in infos] == ["loaded"] * 3
    assert len(list((tmp_path / "cache" / "compiled").glob("*/meta.json"))) == 1
