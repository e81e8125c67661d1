"""`fmuloop tune` as a user runs it, on a diagram whose optimum is known: y = k c with c = [2, 4]
and targets y = [6, 10] (optimum k = [3, 2.5]); z' = k0 z overflows for k0 above ~120 (RK4 at
0.1 s for 10 s), so part of the box fails and must be penalised and logged. Resuming, best.yaml, bad tune files, Dask."""
from __future__ import annotations

import csv
import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fmuloop.runner.app.api import load_diagram, run_diagram

CMD = [sys.executable, "-m", "fmuloop.runner", "tune"]
DIAGRAM = """\
simulation: {stop_time: 10, step: 0.1, solver: rk4}
blocks:
  c: {type: constant, params: {value: [2, 4]}}
  g: {type: gain, params: {k: [1, 1], n: 2}}
  sys: {type: state_space, params: {A: [[-1.0]], B: [[0.0]], x0: [1.0]}}
  zero: {type: constant, params: {value: [0]}}
connections: [c.y -> g.u, zero.y -> sys.u]
metrics:
  y: {kind: final, signal: g.y}
  z: {kind: final_abs, signal: sys.y}
"""
TUNE = """\
parameters:
  k0:
    set: [blocks.g.params.k.0, blocks.sys.params.A.0.0]
    bounds: [0.1, 1000]
    log: true
  k1: {set: blocks.g.params.k.1, bounds: [0.1, 10]}
objective:
  distance: {"y[0]": 6, "y[1]": 10}
  penalty: 100
optimizer:
  - {method: differential_evolution, budget: 24, options: {popsize: 4, seed: 1}}
  - {method: nelder_mead, budget: 36, options: {xatol: 1.0e-6, fatol: 1.0e-9}}
"""


def write(tmp: Path, tune: str = TUNE) -> tuple[Path, Path]:
    d, t = tmp / "quad.yaml", tmp / "quad_tune.yaml"
    d.write_text(DIAGRAM)
    t.write_text(tune)
    return d, t


def tune(d, t, out, *args, timeout=300):
    p = subprocess.run(CMD + [str(d), str(t), "--out", str(out), *args], capture_output=True,
                       text=True, timeout=timeout)
    assert "Traceback" not in p.stderr, p.stderr
    return p


def history(out: Path) -> list[dict]:
    with open(out / "history.csv", newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("tune")
    d, t = write(tmp)
    return tmp, d, t, tune(d, t, tmp / "out", "--workers", "2")


def test_tune_finds_the_known_optimum(full):
    tmp, _, _, p = full
    assert p.returncode == 0, p.stderr
    info = json.loads((tmp / "out" / "tune.json").read_text())
    best = info["best"]
    assert info["status"] == "done" and info["evaluations"] == 60
    assert abs(best["values"]["k0"] - 3.0) < 0.01 * 3.0, best
    assert abs(best["values"]["k1"] - 2.5) < 0.01 * 2.5, best
    assert best["objective"] < 0.005
    assert "best objective" in p.stdout and "k0 = " in p.stdout and "(target 6)" in p.stdout


def test_failures_are_penalised_and_logged_not_fatal(full):
    tmp, _, _, _ = full
    rows = history(tmp / "out")
    assert len(rows) == 60 and sorted(int(r["eval"]) for r in rows) == list(range(1, 61))
    failed = [r for r in rows if r["status"] == "failed"]
    assert failed, "the box has a diverging region: some evaluation must have failed"
    for r in failed:
        assert float(r["objective"]) == 100.0 and r["y[0]"] == ""
        assert "simulation diverged" in r["message"] and "block 'sys'" in r["message"]
        assert float(r["k0"]) > 100
    ok = [r for r in rows if r["status"] == "ok"]
    assert all(float(r["k0"]) < 130 for r in ok)
    assert {r["method"] for r in rows} == {"differential_evolution", "nelder_mead"}


def test_best_yaml_extends_the_diagram_and_reproduces_the_best(full):
    tmp, d, _, _ = full
    out = tmp / "out"
    text = (out / "best.yaml").read_text()
    assert "extends: ../quad.yaml" in text and text.startswith("# best of `fmuloop tune")
    best = json.loads((out / "tune.json").read_text())["best"]
    res = run_diagram(load_diagram(out / "best.yaml"), plots=False)
    assert res.metrics["y"] == [best["cells"]["y[0]"], best["cells"]["y[1]"]]
    assert (out / "convergence.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_resume_replays_the_history_and_runs_only_the_rest(full, tmp_path):
    tmp, d, t, _ = full
    out = tmp_path / "out"
    out.mkdir()
    shutil.copy(tmp / "out" / "tune.json", out)
    lines = (tmp / "out" / "history.csv").read_text().splitlines(keepends=True)
    (out / "history.csv").write_text("".join(lines[:21]) + lines[21][:15])   # cut mid-line
    p = tune(d, t, out, "--workers", "2")
    assert p.returncode == 0, p.stderr
    assert "20 evaluation(s) taken from" in p.stderr
    assert p.stderr.count("] differential_evolution") + p.stderr.count("] nelder_mead") == 40
    key = lambda r: (int(r["eval"]), r["k0"], r["k1"], r["objective"])   # noqa: E731
    assert sorted(map(key, history(out))) == sorted(map(key, history(tmp / "out")))
    assert json.loads((out / "tune.json").read_text())["best"] == \
        json.loads((tmp / "out" / "tune.json").read_text())["best"]


def test_history_of_another_tune_is_refused(full, tmp_path):
    tmp, d, t, _ = full
    out = tmp_path / "o"
    shutil.copytree(tmp / "out", out)
    p = tune(d, t, out, "--set", "simulation.stop_time=5")
    assert p.returncode == 1
    assert f"fmuloop: error: {out} holds the history of another tune" in p.stderr
    # what an evaluation does not use (log, plots, tables) may change: the history stays valid
    p = tune(d, t, out, "--set", "log=[g.y]")
    assert p.returncode == 0, p.stderr
    assert "60 evaluation(s) taken from" in p.stderr and "] nelder_mead" not in p.stderr


def test_interrupted_tune_keeps_its_history_and_resumes(tmp_path):
    slow = DIAGRAM.replace("stop_time: 10, step: 0.1", "stop_time: 2, step: 0.0001")
    d, t = write(tmp_path)
    d.write_text(slow)
    out = tmp_path / "out"
    # SIGINT back to its default in the child: a test run started in the background (nohup,
    # &) would otherwise hand it an ignored SIGINT
    p = subprocess.Popen(CMD + [str(d), str(t), "--out", str(out), "--workers", "2"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 120
    while time.time() < deadline and (not (out / "history.csv").exists()
                                      or len(history(out)) < 3):
        time.sleep(0.2)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "Traceback" not in err and "rerun the same command to resume" in err
    kept = history(out)
    assert 3 <= len(kept) < 60 and all(r["status"] in ("ok", "failed") for r in kept)
    assert json.loads((out / "tune.json").read_text())["status"] == "interrupted"
    t.write_text(TUNE.replace("budget: 24", "budget: 8").replace("budget: 36", "budget: 2"))
    p2 = tune(d, t, out, "--workers", "2")
    assert p2.returncode == 0, p2.stderr
    assert f"{min(len(kept), 10)} evaluation(s) taken from" in p2.stderr


@pytest.mark.parametrize("text,line,msg", [
    (TUNE.replace("bounds: [0.1, 10]", "bounds: [10, 0.1]"), 6,
     "parameter k1: bounds [10, 0.1] need low < high"),
    (TUNE.replace("    log: true", "    logscale: true"), 5,
     "unknown key 'logscale'; a parameter takes set, bounds, log, integer, start"),
    (TUNE.replace("bounds: [0.1, 1000]", "bounds: [-1, 1000]"), 4,
     "parameter k0: log: true needs bounds > 0, got [-1, 1000]"),
    (TUNE.replace('"y[0]": 6', '"yy[0]": 6'), 8,
     "objective: 'yy' is not a metric of {d} (did you mean 'y'?); its metrics: y, z"),
    (TUNE.replace('"y[1]": 10', '"y[2]": 10'), 8,
     "objective: y[2]: metric y has 2 component(s) (0 ... 1)"),
    (TUNE.replace("blocks.g.params.k.1", "blocks.g.params.kk"), 6,
     "parameter k1 = 0.1: {d}:"),
    (TUNE.replace("method: nelder_mead", "method: nelder-mead"), 12,
     "unknown key 'nelder-mead' (did you mean 'nelder_mead'?); optimizer: method takes "
     "differential_evolution, nelder_mead, powell"),
    (TUNE.replace("popsize: 4", "pop_size: 4"), 11,
     "unknown key 'pop_size' (did you mean 'popsize'?); differential_evolution options take"),
    (TUNE.replace("  penalty: 100\n", "  penalty: 100\nbudget: 7\n"), 10,
     "budget: 7 does not match the stages' budgets (sum 60)"),
])
def test_bad_tune_files_are_errors_at_their_line(tmp_path, capsys, text, line, msg):
    d, t = write(tmp_path, text)
    refused_at(capsys, d, t, tmp_path / "out", f"{t}:{line}", msg.format(d=d))


def refused_at(capsys, d: Path, t: Path, out: Path, where: str, msg: str) -> None:
    """``fmuloop tune d t`` in process (``cli.main``, what the console script calls): one
    line on stderr naming ``where`` (file:line) and saying ``msg``, exit 1, nothing run (the
    subprocess path is covered by the other tests)."""
    from fmuloop.runner.app.cli import main

    assert main(["tune", str(d), str(t), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"fmuloop: error: {where}: "), err
    assert msg in err and err.count("\n") == 1, err
    assert not out.exists()                                     # nothing ran


def test_tune_on_a_dask_cluster_gives_the_local_history(tmp_path):
    distributed = pytest.importorskip("distributed")
    one = TUNE.split("optimizer:")[0] + ("optimizer: {method: differential_evolution, budget: 8,"
                                         " options: {popsize: 4, seed: 1}}\n")
    d, t = write(tmp_path, one)                       # one population: one batch of 8 runs
    local = tune(d, t, tmp_path / "local", "--workers", "2")
    assert local.returncode == 0, local.stderr
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        p = tune(d, t, tmp_path / "dask", "--scheduler", cluster.scheduler_address)
    assert p.returncode == 0, p.stderr
    key = lambda r: (r["eval"], r["k0"], r["k1"], r["objective"], r["status"])  # noqa: E731
    assert sorted(map(key, history(tmp_path / "dask"))) == \
        sorted(map(key, history(tmp_path / "local")))
