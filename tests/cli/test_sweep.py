"""`fmuloop sweep` as a user runs it: the summary of a grid equals direct runs, a failing variant
is a row and not an abort, bad sweep files are file:line errors before anything runs, the
worker count does not change the results, Ctrl-C keeps what finished, and Dask."""
from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from fmuloop.runner.app.api import load_diagram, run_diagram
from fmuloop.runner.app.sweep import load_sweep

CMD = [sys.executable, "-m", "fmuloop.runner", "sweep"]
PD = str(Path(__file__).resolve().parents[2] / "diagrams" / "pd_robot.yaml")
# --set before the sweep values: a short run, a metric whose window the short run covers, and a
# kp that the grid replaces
SETS = ["--set", "simulation.stop_time=0.2",
        "--set", "metrics.rms_all={kind: rms, signal: plant.q, reference: ref.q}",
        "--set", "blocks.ctrl.params.kp=99"]
GRID = """\
grid:
  blocks.ctrl.params.kp: [10, 30]
  simulation.seed: [1, 2]
"""


def sweep(tmp_path, text, *args, out="out"):
    f = tmp_path / "sweep.yaml"
    f.write_text(text)
    p = subprocess.run(CMD + [PD, str(f), "--out", str(tmp_path / out), *SETS, *args],
                       capture_output=True, text=True, timeout=120)
    assert "Traceback" not in p.stderr, p.stderr
    return p


def read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], rows[1:]


@pytest.fixture(scope="module")
def grid_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("grid")
    return tmp, sweep(tmp, GRID, "--workers", "2")


def test_grid_summary_equals_direct_runs(grid_run):
    tmp, p = grid_run
    assert p.returncode == 0, p.stderr
    out = tmp / "out"
    header, rows = read_csv(out / "summary.csv")
    assert header == ["variant", "label", "blocks.ctrl.params.kp", "simulation.seed", "q_final[0]",
                      "q_final[1]", "rms_tracking_1_10s", "rms_all[0]", "rms_all[1]",
                      "status", "message"]
    assert [r[:4] for r in rows] == [["000", "", "10", "1"], ["001", "", "10", "2"],
                                     ["002", "", "30", "1"], ["003", "", "30", "2"]]
    rows = [r[:1] + r[2:] for r in rows]                # the rest as without labels
    base = [s for s in SETS if s != "--set"]
    for r in rows:
        assert r[-2:] == ["ok", ""]
        d = load_diagram(PD, base + [f"blocks.ctrl.params.kp={r[1]}", f"simulation.seed={r[2]}"])
        m = run_diagram(d, plots=False).metrics
        assert [float(x) for x in r[3:5]] == m["q_final"]           # exact: repr round-trips
        assert r[5] == "" and m["rms_tracking_1_10s"] is None        # window after the end
        assert [float(x) for x in r[6:8]] == m["rms_all"]
        run = out / r[0]
        assert json.loads((run / "metrics.json").read_text()) == m
        assert "kp: " + r[1] in (run / "diagram.resolved.yaml").read_text()   # sweep over --set
        assert not list(run.glob("*.png"))                           # plots off by default
    summary = json.loads((out / "summary.json").read_text())
    assert [s["variant"] for s in summary] == ["000", "001", "002", "003"]
    assert summary[3]["values"] == {"blocks.ctrl.params.kp": 30, "simulation.seed": 2}
    assert summary[3]["status"] == "ok" and set(summary[3]["metrics"]) == \
        {"q_final", "rms_tracking_1_10s", "rms_all"}
    # one table on stdout: header, rule, a row per variant (lists as "a / b"), the n/a note
    lines = p.stdout.splitlines()
    assert lines[0].split(" | ")[:3] == ["variant", "kp", "seed"]
    assert len([ln for ln in lines if ln[:3] in {"000", "001", "002", "003"}]) == 4
    assert " / " in lines[2] and lines[2].rstrip().endswith("ok")


def test_workers_1_and_2_give_identical_summaries(grid_run, tmp_path):
    tmp, p2 = grid_run
    p1 = sweep(tmp_path, GRID, "--workers", "1")
    assert p1.returncode == 0, p1.stderr
    for name in ("summary.csv", "summary.json"):
        assert (tmp_path / "out" / name).read_text() == (tmp / "out" / name).read_text()
    assert p1.stdout.replace(str(tmp_path), "") == p2.stdout.replace(str(tmp), "")


def test_failing_variant_is_a_row_and_the_others_go_on(tmp_path):
    text = """\
variants:
  - {blocks.ctrl.params.kd: 10}
  - {blocks.ctrl.params.kd: 1.0e+6}
grid:
  blocks.ctrl.params.kp: [10, 20]
"""
    p = sweep(tmp_path, text, "--set", "simulation.solver=euler")
    assert p.returncode == 1
    _, rows = read_csv(tmp_path / "out" / "summary.csv")
    status = {r[0]: (r[-2], r[-1]) for r in rows}
    assert [r[2:4] for r in rows] == [["10", "10"], ["10", "20"], ["1000000.0", "10"],
                                      ["1000000.0", "20"]]
    assert status["000"] == ("ok", "") and status["001"] == ("ok", "")
    for v in ("002", "003"):
        assert status[v][0] == "failed" and "diverged" in status[v][1]
        assert "plant" in status[v][1]
    assert all(r[4] != "" for r in rows[:2]) and all(r[4] == "" for r in rows[2:])
    assert "2 of 4 variant(s) failed: 002, 003" in p.stderr
    row = next(ln for ln in p.stdout.splitlines() if ln.startswith("002"))
    assert "failed: simulation diverged at t = " in row
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary[2]["metrics"] is None and summary[2]["status"] == "failed"
    assert (tmp_path / "out" / "002" / "run.json").exists()        # its partial results


# (name, sweep text, expected substrings of stderr, expected line)
BAD = [
    ("unknown_top_key", GRID + "metric: [q_final]\n", ["unknown key 'metric'", "'metrics'"], 4),
    ("empty_list", "grid:\n  simulation.seed: []\n", ["simulation.seed", "empty"], 2),
    ("not_a_list", "grid:\n  simulation.seed: 3\n", ["expects a list", "[3]"], 2),
    ("unknown_parameter", "grid:\n  simulation.seed: [1]\n  blocks.ctrl.params.kpp: [1, 2]\n",
     ["blocks.ctrl.params.kpp = 1", "unknown parameter 'kpp'", "did you mean 'kp'",
      "pd_robot.yaml:"], 3),
    ("unknown_simulation_key", "variants:\n  - {simulation.seed: 1}\n  - {simulation.sed: 2}\n",
     ["simulation.sed = 2", "unknown key 'sed'"], 3),
    ("bad_value", "grid:\n  blocks.ctrl.params.kp:\n    - 1\n    - -5\n",
     ["blocks.ctrl.params.kp = -5", "'kp'", "positive"], 4),
    ("into_a_value", "grid:\n  simulation.seed.x: [1]\n",
     ["simulation.seed.x = 1", "'simulation.seed' is a value"], 2),
    ("unknown_metric", GRID + "metrics: [q_final, q_finl]\n",
     ["'q_finl' is not a metric", "did you mean 'q_final'"], 4),
    ("variant_not_mapping", "variants:\n  - {simulation.seed: 1}\n  - 5\n",
     ["variants[1]", "mapping"], 3),
    ("no_grid_nor_variants", "metrics: [q_final]\n", ["'grid'", "'variants'"], 1),
    ("key_in_grid_and_variant", GRID + "variants:\n  - {simulation.seed: 3}\n",
     ["'simulation.seed' is both in grid and in a variant"], 5),
    ("repeated_value", "grid:\n  simulation.seed: [1, 2, 1]\n", ["value 1 is repeated"], 2),
    ("yaml_syntax", "grid:\n  simulation.seed: [1, 2\n", ["YAML syntax"], 3),
    ("empty_file", "# nothing\n", ["sweep file is empty"], 1),
]


@pytest.mark.parametrize("name,text,expected,line", BAD, ids=[c[0] for c in BAD])
def test_bad_sweep_file_is_a_file_line_error(tmp_path, name, text, expected, line):
    p = sweep(tmp_path, text)
    assert p.returncode == 1
    first = p.stderr.strip().splitlines()[0]
    assert first.startswith(f"fmuloop: error: {tmp_path / 'sweep.yaml'}:{line}: "), p.stderr
    for s in expected:
        assert s in p.stderr, (s, p.stderr)
    assert not (tmp_path / "out").exists()                          # nothing was launched


def test_variants_times_grid_order(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("variants:\n  - {a.b: x}\n  - {a.b: y, c.d: 1}\ngrid:\n  e.f: [1, 2]\n")
    s = load_sweep(f)
    assert [v.values for v in s.variants] == [
        {"a.b": "x", "e.f": 1}, {"a.b": "x", "e.f": 2},
        {"a.b": "y", "c.d": 1, "e.f": 1}, {"a.b": "y", "c.d": 1, "e.f": 2}]
    assert s.keys == ["a.b", "e.f", "c.d"]                # in order of first appearance
    assert [v.name for v in s.variants] == ["000", "001", "002", "003"]
    assert s.variants[2].overrides() == ["a.b=y", "c.d=1", "e.f=1"]


def test_ctrl_c_keeps_the_summary_of_finished_variants(tmp_path):
    f = tmp_path / "sweep.yaml"
    f.write_text("grid:\n  simulation.seed: [1, 2, 3]\n")
    out = tmp_path / "out"
    proc = subprocess.Popen(CMD + [PD, str(f), "--out", str(out), "--workers", "1",
                                   "--set", "simulation.stop_time=500"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    part = out / "000" / "signals.csv.part"
    deadline = time.time() + 60
    while time.time() < deadline and not (part.exists() and part.stat().st_size > 10000):
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)          # to the main process only: it stops the workers
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    summary = json.loads((out / "summary.json").read_text())
    assert [s["status"] for s in summary] == ["interrupted", "cancelled", "cancelled"]
    assert json.loads((out / "000" / "run.json").read_text())["status"] == "interrupted"
    assert not (out / "001").exists()
    _, rows = read_csv(out / "summary.csv")
    assert [r[-2] for r in rows] == ["interrupted", "cancelled", "cancelled"]


def test_scheduler_without_dask_says_how_to_install(tmp_path):
    f = tmp_path / "sweep.yaml"
    f.write_text(GRID)
    code = ("import sys; sys.modules['distributed'] = None\n"
            "from fmuloop.runner.app.cli import main\n"
            f"sys.exit(main(['sweep', {PD!r}, {str(f)!r}, '--scheduler', 'tcp://127.0.0.1:1',"
            f" '--out', {str(tmp_path / 'out')!r}, '--set', 'simulation.stop_time=0.2']))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 1 and "Traceback" not in p.stderr
    assert "pip install 'fmuloop[dask]'" in p.stderr and "distributed>=2023.1" in p.stderr


def test_dask_local_cluster_gives_the_local_summary(grid_run, tmp_path):
    distributed = pytest.importorskip("distributed")
    tmp, _ = grid_run
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        p = sweep(tmp_path, GRID, "--scheduler", cluster.scheduler_address)
    assert p.returncode == 0, p.stderr
    for name in ("summary.csv", "summary.json"):
        assert (tmp_path / "out" / name).read_text() == (tmp / "out" / name).read_text()
    assert (tmp_path / "out" / "003" / "metrics.json").exists()


# ------------------------------------------------------------------ labels, diagrams, table
TABLE = """\
variants:
  - {label: soft, blocks.ctrl.params.kp: 10}
  - {label: stiff, diagram: stiff.yaml}
table:
  title: "Table X: final positions"
  columns:
    "q1 final (rad)": "q_final[0]"
    "q2 final (rad)": "q_final[1]"
    "rms all": rms_all
  reference:
    stiff: [0.1, 0.2, 0.3]
  reference_label: paper
  digits: 3
"""


def test_labels_variant_diagrams_and_table_layout(tmp_path):
    (tmp_path / "stiff.yaml").write_text(
        f"extends: {PD}\nblocks:\n  ctrl: {{type: pd_controller, params: {{kp: 200, kd: 30}}}}\n")
    p = sweep(tmp_path, TABLE, "--workers", "2")
    assert p.returncode == 0, p.stderr
    base = [s for s in SETS if s != "--set"]
    soft = run_diagram(load_diagram(PD, base + ["blocks.ctrl.params.kp=10"]), plots=False).metrics
    stiff = run_diagram(load_diagram(tmp_path / "stiff.yaml", base), plots=False).metrics
    lines = p.stdout.splitlines()
    assert lines[0] == "Table X: final positions"
    assert [c.strip() for c in lines[1].split("|")] == ["", "q1 final (rad)", "q2 final (rad)",
                                                        "rms all"]
    assert [c.strip() for c in lines[3].split("|")] == [
        "soft", f"{soft['q_final'][0]:.3g}", f"{soft['q_final'][1]:.3g}",
        f"{soft['rms_all'][0]:.3g} / {soft['rms_all'][1]:.3g}"]
    assert lines[4].split("|")[0].strip() == "stiff"
    assert [c.strip() for c in lines[5].split("|")] == ["paper", "0.1", "0.2", "0.3"]
    assert "status" not in lines[1]
    assert stiff["q_final"] != soft["q_final"]             # the variant ran its own diagram
    header, rows = read_csv(tmp_path / "out" / "table.csv")
    assert header == ["row", "q1 final (rad)", "q2 final (rad)", "rms all", "status"]
    assert rows[1][:3] == ["stiff", repr(stiff["q_final"][0]), repr(stiff["q_final"][1])]
    assert rows[2] == ["paper", "0.1", "0.2", "0.3", ""]
    header, rows = read_csv(tmp_path / "out" / "summary.csv")
    assert [r[1] for r in rows] == ["soft", "stiff"]
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert [s["label"] for s in summary] == ["soft", "stiff"]


def test_table_with_grid_names_rows_by_label_and_grid_value(tmp_path):
    text = ("variants:\n  - {label: A, blocks.ctrl.params.kp: 10}\n"
            "grid:\n  simulation.seed: [1, 2]\n"
            "table:\n  columns: {q1: \"q_final[0]\"}\n  reference: {A: [0.5]}\n")
    s = load_sweep(_write(tmp_path, text))
    assert [v.row_name() for v in s.variants] == ["A (seed=1)", "A (seed=2)"]


def _write(tmp_path, text):
    f = tmp_path / "sweep.yaml"
    f.write_text(text)
    return f


BAD_TABLE = [
    ("unknown_metric", "  columns: {a: \"q_finl[0]\"}\n", ["'q_finl' is not a metric",
                                                             "did you mean 'q_final'"], 4),
    ("component_out_of_range", "  columns: {a: \"q_final[2]\"}\n",
     ["q_final[2] is out of range", "has 2 value(s)"], 4),
    ("not_a_reference", "  columns: {a: \"q_final[0]\"}\n  reference: {B: [1]}\n",
     ["'B' is not the label of a variant"], 5),
    ("reference_length", "  columns: {a: \"q_final[0]\"}\n  reference: {A: [1, 2]}\n",
     ["expects a list of 1 finite numbers"], 5),
    ("unknown_key", "  columns: {a: \"q_final[0]\"}\n  colour: red\n",
     ["unknown key 'colour'"], 5),
    ("bad_column", "  columns: {a: \"q_final[x]\"}\n", ["expects a metric name or metric[i]"], 4),
]


@pytest.mark.parametrize("name,tab,expected,line", BAD_TABLE, ids=[c[0] for c in BAD_TABLE])
def test_bad_table_is_a_file_line_error(tmp_path, name, tab, expected, line):
    text = "variants:\n  - {label: A, simulation.seed: 1}\ntable:\n" + tab
    p = sweep(tmp_path, text)
    assert p.returncode == 1
    assert p.stderr.startswith(f"fmuloop: error: {tmp_path / 'sweep.yaml'}:{line}: "), p.stderr
    for s in expected:
        assert s in p.stderr, (s, p.stderr)
    assert not (tmp_path / "out").exists()


def test_missing_variant_diagram_and_label_in_grid_are_errors(tmp_path):
    p = sweep(tmp_path, "variants:\n  - {label: A}\n  - {label: B, diagram: nope.yaml}\n")
    assert p.returncode == 1 and "sweep.yaml:3:" in p.stderr
    assert "no such diagram file 'nope.yaml'" in p.stderr
    p = sweep(tmp_path, "grid:\n  label: [a, b]\n")
    assert p.returncode == 1 and "sweep.yaml:2:" in p.stderr and "not a value to sweep" in p.stderr
