"""`fmuloop tune` with scenarios, as a user runs it, on a loop whose robust optimum is known in
closed form.

The loop: r = 1, u = k (r - y), plant y' = -y + b u (state_space), RK4 at 50 ms for 20 s; the
metric is y(20). In steady state y = k b / (1 + k b), and RK4's fixed point of a linear system
is the exact equilibrium, so y(20) equals it to the transient left (e^-(1 + k b) 20 <= 3e-10
for k >= 0.1, b >= 1). Two plants, light (b = 1) and heavy (b = 4), both with target y = 0.8:
J_s = |y_s - 0.8| / 0.8.

* worst case, min_k max(J_light, J_heavy): for 1 < k < 4 light is below the target and heavy
  above, J_light falls and J_heavy rises with k, so the minimax is where they are equal:
  y_light + y_heavy = 1.6, i.e. k (1 + 4k) + 4k (1 + k) = 1.6 (1 + k)(1 + 4k), i.e.
  1.6 k^2 - 3 k - 1.6 = 0: k* = (3 + sqrt(19.24)) / 3.2 = 2.308234, J* = 0.127845.
* sum, min_k J_light + J_heavy: on 1 < k < 4 the sum is (y_heavy - y_light) / 0.8, whose
  derivative 4/(1+4k)^2 - 1/(1+k)^2 < 0 for k > 1/2; above k = 4 both exceed the target and the
  sum grows: k* = 4 (light exactly on target), J* = (16/17 - 0.8) / 0.8 = 0.176471.
* weighted sum, J_light + 3 J_heavy (weights: {heavy: 3}): below k = 1 both plants are below
  the target and the sum falls; on (1, 4) its slope (3 y_heavy' - y_light') / 0.8 is > 0
  (12 (1 + k)^2 > (1 + 4k)^2 for k < 4.6): k* = 1 (heavy on target).
"""
from __future__ import annotations

import csv
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from fmuloop.runner.app.api import load_diagram, run_diagram

from .test_tune import refused_at

CMD = [sys.executable, "-m", "fmuloop.runner", "tune"]
LOOP = """\
simulation: {stop_time: 20, step: 0.05, solver: rk4}
blocks:
  r: {type: constant, params: {value: [1]}}
  e: {type: sum, params: {signs: "+-", n: 1}}
  ctrl: {type: gain, params: {k: [1], n: 1}}
  plant: {type: state_space, params: {A: [[-1.0]], B: [[1.0]], C: [[1.0]], x0: [0.0]}}
connections: [r.y -> e.in1, plant.y -> e.in2, e.y -> ctrl.u, ctrl.y -> plant.u]
metrics:
  y: {kind: final, signal: plant.y}
  u: {kind: final, signal: ctrl.y}
"""
PLANTS = """\
variants:
  - {label: light, blocks.plant.params.B: [[1.0]]}
  - {label: heavy, blocks.plant.params.B: [[4.0]]}
table:
  columns: {"y (final)": "y"}
  reference: {light: [0.8], heavy: [0.8]}
"""
STAGES = """\
optimizer:
  - {method: differential_evolution, budget: 12, options: {popsize: 12, seed: 1}}
  - {method: nelder_mead, budget: 30, options: {xatol: 1.0e-7, fatol: 1.0e-9}}
"""
K = "parameters:\n  k: {set: blocks.ctrl.params.k.0, bounds: [0.1, 10], log: true}\n"
WORST = K + """\
scenarios: plants.yaml
objective:
  distance: reference
  combine: worst
""" + STAGES
SUM = K + """\
scenarios:
  - {label: light, blocks.plant.params.B: [[1.0]]}
  - {label: heavy, blocks.plant.params.B: [[4.0]]}
objective:
  distance: {"y": 0.8}
""" + STAGES
K_WORST = (3 + math.sqrt(19.24)) / 3.2
J_WORST = (0.8 - K_WORST / (1 + K_WORST)) / 0.8


def write(tmp: Path, tune: str, name: str = "t.yaml") -> tuple[Path, Path]:
    d, t = tmp / "loop.yaml", tmp / name
    d.write_text(LOOP)
    (tmp / "plants.yaml").write_text(PLANTS)
    t.write_text(tune)
    return d, t


def tune(d, t, out, *args):
    p = subprocess.run(CMD + [str(d), str(t), "--out", str(out), "--workers", "2", *args],
                       capture_output=True, text=True, timeout=300)
    assert "Traceback" not in p.stderr, p.stderr
    return p


def history(out: Path) -> list[dict]:
    with open(out / "history.csv", newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def worst(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("worst")
    d, t = write(tmp, WORST)
    return tmp, d, t, tune(d, t, tmp / "out")


def test_the_worst_case_tune_finds_the_closed_form_minimax_gain(worst):
    tmp, _, _, p = worst
    assert p.returncode == 0, p.stderr
    best = json.loads((tmp / "out" / "tune.json").read_text())["best"]
    assert abs(best["values"]["k"] / K_WORST - 1) < 1e-3, best          # found: 2.30824
    assert abs(best["objective"] - J_WORST) < 1e-4, best
    sc = best["scenarios"]
    assert set(sc) == {"light", "heavy"}
    assert sc["light"]["cells"]["y"] < 0.8 < sc["heavy"]["cells"]["y"]     # on either side
    assert abs(sc["light"]["objective"] - sc["heavy"]["objective"]) < 1e-3  # balanced
    assert best["cells"] == {"light: y": sc["light"]["cells"]["y"],
                             "heavy: y": sc["heavy"]["cells"]["y"]}
    assert "worst of 2 scenario(s), distance" in p.stdout
    assert "  scenario 'heavy': objective " in p.stdout and "(target 0.8)" in p.stdout
    assert "1 scenario(s)" not in p.stderr and "2 scenario(s) per evaluation" in p.stderr


def test_history_records_every_scenarios_metrics(worst):
    tmp, _, _, _ = worst
    rows = history(tmp / "out")
    assert list(rows[0]) == ["eval", "stage", "method", "k", "objective", "status",
                             "light: objective", "light: status", "light: y",
                             "heavy: objective", "heavy: status", "heavy: y", "wall_s",
                             "message"]
    assert len(rows) == 42
    for r in rows:
        k = float(r["k"])
        for name, b in (("light", 1.0), ("heavy", 4.0)):
            y = float(r[f"{name}: y"])
            assert abs(y - k * b / (1 + k * b)) < 1e-8, r             # the closed form
            assert abs(float(r[f"{name}: objective"]) - abs(y - 0.8) / 0.8) < 1e-12
        assert float(r["objective"]) == max(float(r["light: objective"]),
                                            float(r["heavy: objective"]))
        assert r["status"] == r["light: status"] == r["heavy: status"] == "ok"


def test_best_yaml_is_the_diagram_with_the_gain_and_no_scenario(worst):
    tmp, _, _, _ = worst
    out = tmp / "out"
    text = (out / "best.yaml").read_text()
    assert "extends: ../loop.yaml" in text and "blocks:\n  ctrl:" in text
    assert "plant" not in text.split("\n", 2)[2]            # the scenarios' values stay out
    best = json.loads((out / "tune.json").read_text())["best"]
    res = run_diagram(load_diagram(out / "best.yaml", ["blocks.plant.params.B=[[4.0]]"]),
                      plots=False)
    assert res.metrics["y"] == best["scenarios"]["heavy"]["cells"]["y"]
    assert (out / "convergence.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_sum_of_distances_finds_its_own_optimum(tmp_path):
    d, t = write(tmp_path, SUM)
    p = tune(d, t, tmp_path / "out")
    assert p.returncode == 0, p.stderr
    best = json.loads((tmp_path / "out" / "tune.json").read_text())["best"]
    assert abs(best["values"]["k"] / 4 - 1) < 2e-3, best
    assert abs(best["objective"] - (16 / 17 - 0.8) / 0.8) < 1e-3, best
    # weights move it: 3 J_heavy + J_light is least where heavy is on target, k = 1
    t.write_text(SUM.replace('  distance: {"y": 0.8}\n',
                             '  distance: {"y": 0.8}\n  weights: {heavy: 3}\n'))
    p = tune(d, t, tmp_path / "w")
    assert p.returncode == 0, p.stderr
    best = json.loads((tmp_path / "w" / "tune.json").read_text())["best"]
    assert abs(best["values"]["k"] - 1) < 2e-3, best
    assert "sum weighted of 2 scenario(s)" in p.stdout and "weight 3)" in p.stdout


def test_a_metric_per_scenario(tmp_path):
    """``metric:`` names one cell per scenario: the light plant's final error 1 - y =
    1/(1 + k) (a metric only it uses) and the heavy plant's final torque u = k/(1 + 4k); the
    first falls with k, the second rises, so their worst is least where they are equal:
    1 + 4k = k (1 + k), k* = (3 + sqrt(13)) / 2 = 3.302776."""
    d, t = write(tmp_path, K + """\
scenarios: plants.yaml
objective:
  metric: {light: "e_final", heavy: "u"}
  combine: worst
""" + STAGES)
    d.write_text(LOOP + "  e_final: {kind: final, signal: e.y}\n")
    p = tune(d, t, tmp_path / "out")
    assert p.returncode == 0, p.stderr
    best = json.loads((tmp_path / "out" / "tune.json").read_text())["best"]
    assert abs(best["values"]["k"] / ((3 + math.sqrt(13)) / 2) - 1) < 1e-3, best
    assert list(history(tmp_path / "out")[0])[6:12] == [
        "light: objective", "light: status", "light: e_final", "heavy: objective",
        "heavy: status", "heavy: u"]
    assert "(minimised)" in p.stdout


def test_resume_with_scenarios_runs_only_the_rest(worst, tmp_path):
    tmp, d, t, _ = worst
    out = tmp_path / "out"
    out.mkdir()
    shutil.copy(tmp / "out" / "tune.json", out)
    lines = (tmp / "out" / "history.csv").read_text().splitlines(keepends=True)
    (out / "history.csv").write_text("".join(lines[:16]) + lines[16][:30])   # cut mid-line
    p = tune(d, t, out)
    assert p.returncode == 0, p.stderr
    assert "15 evaluation(s) taken from" in p.stderr
    assert p.stderr.count("] differential_evolution") + p.stderr.count("] nelder_mead") == 27
    key = lambda r: tuple(r[c] for c in ("eval", "k", "objective", "light: y", "heavy: y"))  # noqa: E731
    assert sorted(map(key, history(out))) == sorted(map(key, history(tmp / "out")))
    # another scenario set is another tune: refused, as another diagram is
    (tmp / "plants2.yaml").write_text(PLANTS.replace("[[4.0]]", "[[5.0]]"))
    t2 = tmp / "t2.yaml"
    t2.write_text(WORST.replace("plants.yaml", "plants2.yaml"))
    p = tune(d, t2, out)
    assert p.returncode == 1 and f"{out} holds the history of another tune" in p.stderr


def test_a_failed_scenario_costs_the_penalty_and_keeps_the_others_metrics(tmp_path):
    """A third, stiff plant (b = 40) makes RK4 at 50 ms unstable for 0.05 (1 + 40 k) > 2.785,
    k > 1.368: there its run diverges and scores the penalty; the worst case is then the
    penalty, the other scenarios' metrics are still in the history."""
    d, t = write(tmp_path, K + """\
scenarios:
  - {label: light, blocks.plant.params.B: [[1.0]]}
  - {label: stiff, blocks.plant.params.B: [[40.0]]}
objective:
  distance: {"y": 0.8}
  combine: worst
  penalty: 500
optimizer: {method: differential_evolution, budget: 10, options: {popsize: 10, seed: 2}}
""")
    p = tune(d, t, tmp_path / "out")
    assert p.returncode == 0, p.stderr                   # failures are penalised, not fatal
    rows = history(tmp_path / "out")
    assert len(rows) == 10
    bad = [r for r in rows if r["stiff: status"] != "ok"]
    assert bad and any("simulation diverged" in r["message"] for r in bad)
    for r in rows:
        k = float(r["k"])
        assert abs(float(r["light: y"]) - k / (1 + k)) < 1e-8      # recorded either way
        assert r["light: status"] == "ok"
        if k < 1.36:                                    # inside RK4's stability limit
            assert r["status"] == "ok" and float(r["objective"]) < 1, r
    for r in bad:                # diverged, or a finite y whose distance overflows
        assert float(r["k"]) > 1.368 and r["stiff: status"] == r["status"] == "failed", r
        assert float(r["objective"]) == 500 and float(r["stiff: objective"]) == 500
        assert r["message"].startswith("failed: in scenario 'stiff': "), r
    assert "failed: in scenario 'stiff'" in p.stderr


@pytest.mark.parametrize("tune_text,line,msg", [
    (WORST.replace("plants.yaml", "plantz.yaml"), 3,
     "scenarios: no such sweep file 'plantz.yaml'"),
    (WORST.replace("combine: worst", "combine: minimax"), 6,
     "unknown key 'minimax'; objective: combine takes sum, worst"),
    (WORST.replace("combine: worst", "combine: worst\n  weights: {havy: 2}"), 7,
     "objective: weights: 'havy' is not a scenario (did you mean 'heavy'?); scenarios: "
     "'light', 'heavy'"),
    (WORST.replace("combine: worst", "combine: worst\n  weights: {heavy: 0}"), 7,
     "objective: weights: heavy: a weight must be > 0, got 0"),
    (SUM.replace('distance: {"y": 0.8}', 'distance: {"y": {light: 0.8}}'), 7,
     "objective: scenario 'heavy' has no metric cell to score; name one for it"),
    (SUM.replace('distance: {"y": 0.8}', 'distance: {"y": {light: 0.8, heavy: 0}}'), 7,
     "objective: distance: the target of y is 0"),
    (SUM.replace('distance: {"y": 0.8}', 'distance: {"yy": 0.8}'), 7,
     "objective: 'yy' is not a metric of {d} (scenario 'light') (did you mean 'y'?)"),
    (SUM.replace('distance: {"y": 0.8}', "distance: reference"), 7,
     "distance: reference takes the targets from the reference rows of the scenario sweep "
     "file's table:; inline scenarios have none"),
    (SUM.replace("{label: heavy, ", "{label: light, "), 5,
     "scenarios: two scenarios are named 'light'; give each its own label:"),
    (SUM.replace("blocks.plant.params.B: [[4.0]]", "blocks.ctrl.params.k: [2]"), 5,
     "scenario 'heavy' sets blocks.ctrl.params.k, which the tuned parameter k sets "
     "(blocks.ctrl.params.k.0); a scenario may not set what the tune varies"),
    (SUM.replace("blocks.plant.params.B: [[4.0]]", "blocks.plant.params.BB: [[4.0]]"), 5,
     "blocks.plant.params.BB = [[4.0]]: "),
    (SUM.replace("scenarios:\n", "scenarios:\n  gird: {simulation.seed: [1]}\n  variants:\n")
        .replace("  - {label", "    - {label"), 4,
     "unknown key 'gird' (did you mean 'grid'?); scenarios: takes grid, variants"),
    (K + 'objective:\n  distance: {"y": 0.8}\n  combine: worst\n' + STAGES, 5,
     "objective: combine: combines scenarios; this tune has no scenarios:"),
    (K + 'objective:\n  metric: {light: y}\n' + STAGES, 4,
     "objective: metric: expects a metric cell"),
])
def test_bad_scenario_keys_are_errors_at_their_line(tmp_path, capsys, tune_text, line, msg):
    d, t = write(tmp_path, tune_text)
    refused_at(capsys, d, t, tmp_path / "out", f"{t}:{line}", msg.format(d=d))


def test_a_bad_value_in_the_scenario_sweep_file_is_an_error_at_its_line(tmp_path, capsys):
    d, t = write(tmp_path, WORST)
    (tmp_path / "plants.yaml").write_text(PLANTS.replace("B: [[4.0]]", "B: [[4.0, 1.0]]"))
    refused_at(capsys, d, t, tmp_path / "out", f"{tmp_path / 'plants.yaml'}:3",
               "blocks.plant.params.B = [[4.0, 1.0]]: ")


def test_scenarios_on_a_dask_cluster_give_the_local_history(tmp_path):
    distributed = pytest.importorskip("distributed")
    one = WORST.split("optimizer:")[0] + ("optimizer: {method: differential_evolution, "
                                          "budget: 6, options: {popsize: 6, seed: 1}}\n")
    d, t = write(tmp_path, one)
    local = tune(d, t, tmp_path / "local")
    assert local.returncode == 0, local.stderr
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        p = subprocess.run(CMD + [str(d), str(t), "--out", str(tmp_path / "dask"),
                                  "--scheduler", cluster.scheduler_address],
                           capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    key = lambda r: (r["eval"], r["k"], r["objective"], r["light: y"], r["heavy: y"])  # noqa: E731
    assert sorted(map(key, history(tmp_path / "dask"))) == \
        sorted(map(key, history(tmp_path / "local")))
