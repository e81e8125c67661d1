"""The Python API (docs/guide.md, "Python API"): ``fmuloop.load`` from a file or a dict, overrides in
their three forms, ``Diagram.run`` writing nothing unless asked (and with ``out_dir`` what
``fmuloop run --out`` writes), ``RunResult`` signals as NumPy, a DataFrame, metrics as a
dict, matplotlib figures, and the one-line errors of bad calls."""
from __future__ import annotations

import csv
import json
import os
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

import fmuloop
from fmuloop.errors import DiagramError
from tests.cli.inproc import fmuloop as cli

ROOT = Path(__file__).resolve().parents[2]
PD = ROOT / "diagrams" / "pd_robot.yaml"
SHORT = {"simulation.stop_time": 0.2}


@pytest.fixture
def empty_cwd(tmp_path, monkeypatch):
    """Run in an empty folder and hand it over, to see that nothing is written into it."""
    monkeypatch.chdir(tmp_path)
    return tmp_path


def files_under(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def test_import_fmuloop_defers_the_engine():
    import subprocess
    code = ("import sys, fmuloop; print('numpy' in sys.modules, 'matplotlib' in sys.modules); "
            "fmuloop.load; print('fmuloop.runner.app.api' in sys.modules)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["False", "False", "True"]
    assert {"load", "Diagram", "RunResult", "linearize"} <= set(dir(fmuloop))
    with pytest.raises(AttributeError, match="module 'fmuloop' has no attribute 'lod'"):
        fmuloop.lod


def test_a_run_returns_numpy_signals_and_a_metrics_dict_and_writes_nothing(empty_cwd):
    res = fmuloop.load(PD, SHORT).run()
    assert isinstance(res, fmuloop.RunResult)
    assert res.steps == 200 and res.t_end == pytest.approx(0.2)
    assert res.t.shape == (201,) and res.t[-1] == pytest.approx(0.2)
    assert set(res.signals) == {"plant.x", "ref.q", "ctrl.u"}
    x = res.signals["plant.x"]
    assert isinstance(x, np.ndarray) and x.dtype == float and x.shape == (201, 4)
    assert x[0].tolist() == [0, 0, 0, 0]
    assert res.metrics["q_final"] == pytest.approx(x[-1, :2].tolist(), rel=1e-12)
    assert isinstance(res.metrics, dict) and json.dumps(res.metrics)
    with pytest.raises(KeyError, match=r"'plant.q' was not logged \(logged: plant.x, ref.q, "
                                       r"ctrl.u\); add it to log:"):
        res.signals["plant.q"]
    assert res.out_dir is None and res.files == []
    assert files_under(empty_cwd) == []                   # no results/, no plots


def test_a_file_and_the_same_tree_as_a_dict_run_alike(empty_cwd):
    tree = yaml.safe_load(PD.read_text())
    a = fmuloop.load(PD, SHORT).run(plots=False)
    b = fmuloop.load(tree, SHORT).run(plots=False)
    assert fmuloop.load(tree).file is None and fmuloop.load(tree).name == "diagram"
    for key in a.signals:
        np.testing.assert_array_equal(a.signals[key], b.signals[key])
    assert a.metrics == b.metrics


def test_the_three_forms_of_overrides_are_one(empty_cwd):
    forms = [{"simulation.stop_time": 0.1, "blocks.ctrl.params.kp": 35.5},
             ["simulation.stop_time=0.1", "blocks.ctrl.params.kp=35.5"]]
    finals = [fmuloop.load(PD, f).run(plots=False).metrics["q_final"] for f in forms]
    d = fmuloop.load(PD, "simulation.stop_time=0.1")
    e = d.set("blocks.ctrl.params.kp", 35.5)
    finals.append(e.run(plots=False).metrics["q_final"])
    assert finals[0] == finals[1] == finals[2]
    assert d.spec.blocks["ctrl"].params["kp"] == 20       # set() made a new Diagram
    assert e.spec.blocks["ctrl"].params["kp"] == 35.5 and isinstance(e, fmuloop.Diagram)
    assert e.overrides == ("simulation.stop_time=0.1", "blocks.ctrl.params.kp=35.5")
    assert finals[0] != d.run(plots=False).metrics["q_final"]


def test_numpy_values_and_parameters_are_overrides_too(empty_cwd):
    d = fmuloop.load(PD, SHORT).set({"blocks.plant.params.q0": np.array([0.25, -0.5]),
                                     "simulation.seed": np.int64(7)})
    assert d.spec.blocks["plant"].params["q0"] == [0.25, -0.5]
    assert d.spec.simulation.seed == 7
    assert d.run(plots=False).signals["plant.x"][0].tolist() == [0.25, -0.5, 0, 0]
    tree = yaml.safe_load(PD.read_text())
    tree["parameters"] = {"k": 20}
    tree["blocks"]["ctrl"]["params"] = {"kp": "$k", "kd": "$k"}
    p = fmuloop.load(tree).set("parameters.k", 8)          # reaches every $k
    assert p.spec.blocks["ctrl"].params == {"kp": 8, "kd": 8}


@pytest.mark.parametrize("call, message", [
    (lambda: fmuloop.load(PD, {"simulation.stop_time": object()}),
     "--set simulation.stop_time: object <object object at"),
    (lambda: fmuloop.load(PD, {3: 1}), "--set 3: a key is a dotted path such as "
                                       "blocks.ctrl.params.kp"),
    (lambda: fmuloop.load(PD, [3]), "overrides: expected a mapping {path: value} or texts "
                                    "'path=value', got 3"),
    (lambda: fmuloop.load(PD).set(3, 1), "--set 3: a path is a text such as "
                                         "blocks.ctrl.params.kp"),
    (lambda: fmuloop.load(PD, {"simulation.stop_time": "soon"}),
     "simulation.stop_time: Input should be a valid number"),
    (lambda: fmuloop.load(PD, {"blocks.ctrl.params.kp.x": 1}),
     "--set blocks.ctrl.params.kp.x: 'blocks.ctrl.params.kp' is a value (20), not a mapping "
     "or a list"),
    (lambda: fmuloop.load(ROOT / "diagrams" / "nope.yaml"),
     "nope.yaml: no such diagram file"),
])
def test_bad_calls_raise_one_line_errors(call, message):
    with pytest.raises(DiagramError) as err:
        call()
    assert message in str(err.value) and "\n" not in str(err.value)


def test_run_with_out_dir_writes_what_the_command_line_writes(tmp_path):
    api = fmuloop.load(PD, SHORT).run(tmp_path / "api")
    rc, out, err = cli("run", PD, "--set", "simulation.stop_time=0.2", "--out",
                       tmp_path / "cli", "--no-progress")
    assert rc == 0, err
    assert files_under(tmp_path / "api") == files_under(tmp_path / "cli") == [
        ".fmuloop-manifest.json", "diagram.resolved.yaml", "metrics.json", "pd_tracking.png",
        "run.json", "signals.csv"]
    manifest = json.loads((tmp_path / "api" / ".fmuloop-manifest.json").read_text())
    assert sorted(manifest["written"]) == files_under(tmp_path / "api")[1:]
    for name in ("metrics.json", "signals.csv", "diagram.resolved.yaml"):
        assert (tmp_path / "api" / name).read_text() == (tmp_path / "cli" / name).read_text()
    assert json.loads((tmp_path / "api" / "metrics.json").read_text()) == api.metrics
    with open(tmp_path / "api" / "signals.csv", newline="") as fh:
        header = next(csv.reader(fh))
    df = api.to_pandas()
    assert header == ["t"] + list(df.columns)               # the columns of signals.csv
    assert df.index.name == "t" and df.shape == (201, 8)
    np.testing.assert_array_equal(df[["ctrl.u[0]", "ctrl.u[1]"]].to_numpy(),
                                  api.signals["ctrl.u"])


def test_figures_are_matplotlib_objects_drawn_in_memory(empty_cwd):
    from matplotlib.figure import Figure
    res = fmuloop.load(PD, SHORT).run()
    figs = res.figures()
    assert list(figs) == ["pd_tracking.png"] and isinstance(figs["pd_tracking.png"], Figure)
    axes = figs["pd_tracking.png"].axes
    assert [a.get_title() for a in axes] == ["Link 1", "Link 2"]
    e1 = res.signals["plant.x"][:, 0] - res.signals["ref.q"][:, 0]
    np.testing.assert_allclose(axes[0].lines[0].get_ydata(), e1)
    fig = res.plot("plant.x[1]", reference="ref.q[1]", ylabel="e2 (rad)", title="e2")
    assert isinstance(fig, Figure) and fig.axes[0].get_ylabel() == "e2 (rad)"
    np.testing.assert_allclose(fig.axes[0].lines[0].get_ydata(),
                               res.signals["plant.x"][:, 1] - res.signals["ref.q"][:, 1])
    assert files_under(empty_cwd) == []


def test_figure_errors_name_what_is_missing(empty_cwd):
    res = fmuloop.load(PD, SHORT).run(plots=False)
    with pytest.raises(DiagramError, match=r"^this run was made with plots=False, so its "
                                           r"plots: were not checked"):
        res.figures()
    with pytest.raises(DiagramError, match=r"^RunResult.plot: signal 'plant\.dq' is "
                                           r"plotted but not logged; add it"):
        res.plot("plant.dq")


def test_plots_the_log_does_not_feed_fail_figures_not_an_in_memory_run(tmp_path):
    d = fmuloop.load(PD, {**SHORT, "log": ["plant.q"]})    # plots: need plant.x and ref.q
    res = d.run()
    assert res.signals["plant.q"].shape == (201, 2) and res.plot("plant.q").axes
    message = (r"pd_robot.yaml:\d+: plots\[0\] \(pd_tracking.png\) panel 0: signal "
               r"'plant.x\[0\]' is plotted but not logged; add it \(or its port\) to `log:`")
    with pytest.raises(DiagramError, match=message):
        res.figures()
    with pytest.raises(DiagramError, match=message):     # writing them, the run refuses
        d.run(tmp_path / "out")
    assert d.run(tmp_path / "out", plots=False).files


def test_to_pandas_says_it_needs_pandas(monkeypatch, empty_cwd):
    res = fmuloop.load(PD, {"simulation.stop_time": 0.01}).run(plots=False)
    monkeypatch.setitem(sys.modules, "pandas", None)       # import pandas fails
    with pytest.raises(ImportError, match=r"^RunResult.to_pandas\(\) needs pandas \(pip "
                                          r"install pandas\); the same data is in \.t"):
        res.to_pandas()


def test_validate_and_linearize_are_the_commands(empty_cwd):
    d = fmuloop.load(PD)
    assert d.validate() is d
    bad = d.set("log", ["plant.nope"])
    with pytest.raises(fmuloop.errors.FmuloopError,
                       match=r"pd_robot.yaml:\d+: 'plant.nope': plant.nope is not a port"):
        bad.validate()
    ss = d.linearize(["ctrl.q_d"], ["plant.q"])
    assert ss.nstates == 4 and ss.ninputs == 2 and ss.noutputs == 2
    np.testing.assert_allclose(ss.A, fmuloop.linearize(d, ["ctrl.q_d"], ["plant.q"]).A)
    assert all(p.real < 0 for p in ss.poles())
    assert os.listdir(empty_cwd) == []
