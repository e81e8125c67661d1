"""Supervised runs (issue 13): an FMU that crashes, exits or hangs loses nothing.

The test FMUs are built in the session (conftest): ``crashing_robot`` (C, like the bundled ones)
and ``crashing_robot_pythonfmu``; from ``crash_time`` on, doStep (CS) or the derivatives (ME)
raise SIGSEGV, call exit(3) or never return (``crash_mode`` 1, 2, 3). Every call first sleeps
``step_delay``, so a step takes at least ``DELAY`` of wall time and the rows one flush interval
can hold are bounded: the published signals must reach ``CRASH_T - LOST``.
"""
from __future__ import annotations

import inspect
import json
import os
import subprocess
import sys
import tempfile

import numpy as np
import pytest

from fmuloop.errors import RunCrashed
from fmuloop.runner.app.api import load_diagram, run_diagram
from fmuloop.runner.results.recorder import Recorder

from ..cli.inproc import error_line, fmuloop
from ..cli.test_run_outputs import interrupt_when_streaming
from .diagrams import robot_fmu_diagram

H = 1e-3
CRASH_T = 0.25
DELAY = 4e-3                     # wall s per step at least (ME: 4 derivative calls per RK4 step)
INTERVAL = inspect.signature(Recorder).parameters["flush_interval"].default
LOST = INTERVAL * H / DELAY + 2 * H     # simulated s one flush interval can hold at most
RESULT_FILES = {"diagram.resolved.yaml", "metrics.json", "run.json", "signals.csv",
                ".fmuloop-manifest.json"}        # the manifest: what the run wrote


def diagram(path, kind: str, mode: int, delay: float = DELAY, stop: float = 1.0) -> str:
    """The robot loop with the crashing FMU: ``mode`` from ``CRASH_T`` on, each step at
    least ``delay`` s of wall time."""
    per_call = delay / 4 if kind == "me" else delay
    return robot_fmu_diagram(
        path, kind, stop=stop, step=H,
        start={"crash_time": CRASH_T, "crash_mode": mode, "step_delay": per_call},
        metrics="  x_final: {kind: final, signal: plant.x}\n"
                "  u_rms: {kind: rms, signal: ctrl.u}")


def read_rows(path):
    """Header and rows of a signals.csv, asserting every row is complete."""
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    cells = [ln.split(",") for ln in lines[1:]]
    assert all(len(c) == len(header) for c in cells)
    return header, np.array(cells, dtype=float).reshape(len(cells), len(header))


@pytest.fixture
def private_tmp(tmp_path, monkeypatch):
    """The system temporary folder of this test (nothing may be left in it)."""
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    return tmp


CASES = [  # FMU, kind, crash_mode, status, signal or exit code, where the innermost frame is
    ("crashing_robot", "cs", 1, "crashed", "SIGSEGV", "do_step"),
    ("crashing_robot", "cs", 2, "crashed", 3, None),
    ("crashing_robot", "cs", 3, "timeout", "SIGKILL", None),
    ("crashing_robot", "me", 1, "crashed", "SIGSEGV", "get_derivatives"),
    ("crashing_robot", "cs", 4, "crashed", "SIGKILL", None),    # as the OOM killer does
    ("crashing_robot_pythonfmu", "cs", 1, "crashed", "SIGSEGV", "string_at"),
    ("crashing_robot_pythonfmu", "cs", 2, "crashed", 3, None),
    ("crashing_robot_pythonfmu", "cs", 3, "timeout", None, None),
]


@pytest.mark.parametrize("stem,kind,mode,status,how,frame", CASES,
                         ids=[f"{c[0]}-{c[1]}-mode{c[2]}" for c in CASES])
def test_crash_or_hang_publishes_the_flushed_rows(built_fmus, tmp_path, private_tmp, stem,
                                                   kind, mode, status, how, frame):
    if stem not in built_fmus:
        pytest.skip("pythonfmu is not installed")
    fmu = built_fmus[stem]
    f = tmp_path / "d.yaml"
    f.write_text(diagram(fmu, kind, mode))
    out = tmp_path / "out"
    timeout = ["--timeout", "3"] if status == "timeout" else []
    rc, stdout, stderr = fmuloop("run", f, "--out", out, "--no-plots", *timeout)
    line = error_line(stderr)
    assert rc == 1 and stdout == ""
    assert line.startswith(f"fmuloop: error: {status}: "), line
    assert f"FMU blocks: plant ({fmu.name})" in line and str(out) in line
    if how == "SIGSEGV":
        assert "killed by signal SIGSEGV (11)" in line
    elif how == "SIGKILL" and status == "crashed":
        assert "killed by signal SIGKILL (9; the kernel's out-of-memory killer sends it)" in line
    elif how == 3:
        assert "exited with code 3" in line
    # complete rows up to within one flush interval of the crash, never past it
    header, data = read_rows(out / "signals.csv")
    assert header[:5] == ["t", "plant.x[0]", "plant.x[1]", "plant.x[2]", "plant.x[3]"]
    t = data[:, 0]
    assert np.all(np.diff(t) > 0) and t[0] == 0.0
    assert CRASH_T - LOST <= t[-1] <= CRASH_T + 1e-12, (t[-1], LOST)
    run = json.loads((out / "run.json").read_text())
    assert run["status"] == status and run["message"] == line[len("fmuloop: error: "):]
    assert run["fmu_blocks"] == [f"plant ({fmu.name})"]
    assert run["t_end"] == pytest.approx(t[-1], abs=1e-12)
    assert run["metrics_partial"] is True
    assert run["metrics_up_to_t"] == pytest.approx(t[-1], abs=1e-12)
    if isinstance(how, str):
        assert run["signal"] == how and run["exit_code"] is None
    elif how is not None:
        assert run["exit_code"] == how and run["signal"] is None
    if frame is not None:
        assert any(frame in ln for ln in run["fault_traceback"]), run["fault_traceback"]
    # the metrics are those of the published rows
    m = json.loads((out / "metrics.json").read_text())
    np.testing.assert_allclose(m["x_final"], data[-1, 1:5], rtol=1e-8)
    np.testing.assert_allclose(m["u_rms"], np.sqrt(np.mean(data[:, 5:7] ** 2, axis=0)),
                               rtol=1e-6)
    # nothing temporary left, in the output folder or in the system's
    assert set(os.listdir(out)) == RESULT_FILES
    assert os.listdir(private_tmp) == []


def test_the_real_command_exits_1_with_one_line(built_fmus, tmp_path):
    """The installed entry point, as a user runs it: a SIGSEGV in doStep."""
    f = tmp_path / "d.yaml"
    f.write_text(diagram(built_fmus["crashing_robot"], "cs", 1, delay=1e-3))
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    p = subprocess.run([sys.executable, "-m", "fmuloop.runner", "run", str(f), "--out",
                        str(tmp_path / "out"), "--no-plots"], capture_output=True, text=True,
                       env={**os.environ, "TMPDIR": str(tmp)}, timeout=120)
    assert p.returncode == 1 and p.stdout == ""
    assert p.stderr.count("\n") == 1 and "Traceback" not in p.stderr
    assert p.stderr.startswith("fmuloop: error: crashed: the process running the time loop was "
                               "killed by signal SIGSEGV (11) in do_step (fmi2.py:"), p.stderr
    assert json.loads((tmp_path / "out" / "run.json").read_text())["status"] == "crashed"
    assert os.listdir(tmp) == []


def test_a_supervised_run_equals_the_unsupervised_one(built_fmus):
    """Same numbers through the child (rows come back through the pipe, exact)."""
    text = diagram(built_fmus["crashing_robot"], "me", 0, delay=0.0, stop=0.3)
    d = load_diagram_text(text)
    a = run_diagram(d, plots=False, supervise=False)
    b = run_diagram(d, plots=False)
    assert b.steps == a.steps == 300 and b.t_end == a.t_end
    np.testing.assert_array_equal(b.t, a.t)
    for k in a.signals:
        np.testing.assert_array_equal(b.signals[k], a.signals[k])
    assert b.metrics == a.metrics


def test_a_crash_without_output_folder_raises_run_crashed(built_fmus, private_tmp):
    d = load_diagram_text(diagram(built_fmus["crashing_robot"], "cs", 1, delay=0.0))
    with pytest.raises(RunCrashed, match=r"SIGSEGV .*FMU blocks: plant \(crashing_robot.fmu\); "
                                         r"no output folder, nothing was kept"):
        run_diagram(d, plots=False)
    assert os.listdir(private_tmp) == []


def test_divergence_in_a_supervised_run_is_reported_as_before(built_fmus, tmp_path):
    text = diagram(built_fmus["crashing_robot"], "me", 0, delay=0.0).replace("kd: 10",
                                                                             "kd: 1.0e5")
    f = tmp_path / "d.yaml"
    f.write_text(text)
    rc, _, stderr = fmuloop("run", f, "--out", tmp_path / "out", "--no-plots")
    line = error_line(stderr)
    assert rc == 1 and "diverged" in line and "t = " in line
    assert "partial results in" in line
    _, data = read_rows(tmp_path / "out" / "signals.csv")
    assert data.shape[0] >= 2 and np.all(np.isfinite(data))
    run = json.loads((tmp_path / "out" / "run.json").read_text())
    assert run["status"].startswith("failed: simulation diverged")


def test_ctrl_c_on_a_supervised_run_keeps_complete_files(built_fmus, tmp_path):
    """SIGINT to the parent only (as ``kill -INT``): it is forwarded, the child publishes."""
    f = tmp_path / "d.yaml"
    f.write_text(diagram(built_fmus["crashing_robot"], "cs", 0, delay=1e-3, stop=500))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "fmuloop.runner", "run", str(f), "--out",
                             str(out), "--no-plots", "--no-progress"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _, err = interrupt_when_streaming(proc, out / "signals.csv.part", 5000)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.startswith("fmuloop: interrupted at t = ")
    _, data = read_rows(out / "signals.csv")
    assert data.shape[0] > 10 and np.all(np.diff(data[:, 0]) > 0)
    run = json.loads((out / "run.json").read_text())
    assert run["status"] == "interrupted"
    assert err.strip() == f"fmuloop: {run['message']} [partial results in {out}]"
    assert f"{run['t_end']:.12g}" == f"{data[-1, 0]:.12g}" and run["steps"] == len(data) - 1
    assert set(os.listdir(out)) == RESULT_FILES


def test_wall_timeout_stops_a_slow_native_run_at_a_step(tmp_path):
    """A diagram without FMU runs supervised when it has a wall_timeout: the child stops at
    its next Python bytecode (SIGTERM) and publishes every row up to there."""
    from ..cli.test_bad_input import GOOD
    f = tmp_path / "d.yaml"
    f.write_text(GOOD.replace("stop_time: 0.1", "stop_time: 1000, wall_timeout: 1.5"))
    out = tmp_path / "out"
    rc, _, stderr = fmuloop("run", f, "--out", out, "--no-plots")
    line = error_line(stderr)
    assert rc == 1 and line.startswith("fmuloop: error: timeout: the run exceeded its "
                                       "wall-clock limit of 1.5 s")
    assert "FMU blocks: none" in line
    _, data = read_rows(out / "signals.csv")
    run = json.loads((out / "run.json").read_text())
    assert run["status"] == "timeout" and data.shape[0] > 10
    # t_end: the last step whose row was published (the signals and the metrics end there)
    assert f"{run['t_end']:.12g}" == f"{data[-1, 0]:.12g}" and run["steps"] == len(data) - 1
    assert run["metrics_up_to_t"] == run["t_end"]
    assert set(os.listdir(out)) == RESULT_FILES


def load_diagram_text(text):
    from fmuloop.runner.app.api import load_text
    return load_text(text)


def test_exit_code_survives_inherited_exit_handlers(built_fmus, tmp_path):
    """After a PythonFMU ran in this process (its library stays loaded, with C++ exit handlers
    that abort in a forked child), an FMU's exit(3) in a supervised run is still exit code 3,
    not SIGABRT: the child ends at once with the status exit() was given."""
    if "two_link_robot_pythonfmu" not in built_fmus:
        pytest.skip("pythonfmu is not installed")
    warm = diagram(built_fmus["two_link_robot_pythonfmu"], "cs", 0, stop=0.01).replace(
        "    start:   {crash_time: 0.25, crash_mode: 0, step_delay: 0.004}\n", "")
    run_diagram(load_diagram_text(warm), plots=False, supervise=False)
    d = load_diagram_text(diagram(built_fmus["crashing_robot"], "cs", 2, delay=0.0, stop=0.3))
    with pytest.raises(RunCrashed, match="exited with code 3"):
        run_diagram(d, out_dir=tmp_path / "out", plots=False)
    assert json.loads((tmp_path / "out" / "run.json").read_text())["exit_code"] == 3


def test_an_output_folder_whose_uri_needs_escapes(fmu_kits, tmp_path, private_tmp):
    """FMI 2 gives an FMU its resources as a file: URI. An FMU that does not decode its
    %-escapes (as PythonFMU's export; here a C FMU reading resources/gain.txt so) could not
    start, or crashed, when the output folder (so the extracted FMU in it) was named like
    "results (v2), 50%": it is extracted in the system's temporary folder then (removed after
    the run), and runs as fmpy runs it."""
    from fmpy import simulate_fmu
    fmu = fmu_kits.typed.build_test_fmu(fmu_kits.typed.RESOURCE_LITERAL, "2.0", tmp_path)
    f = tmp_path / "d.yaml"
    f.write_text("simulation: {stop_time: 0.05, step: 0.01, solver: euler}\n"
                 "blocks:\n  u: {type: constant, params: {value: 0.4}}\n"
                 f"  p: {{type: fmu, path: {fmu}, kind: cs, inputs: {{u: [u]}}, "
                 "outputs: {y: [y], g: [gain_read]}}\n"
                 "connections: [u.y -> p.u]\nlog: [p.y, p.g]\n")
    for name in ("plain", "results (v2), 50%"):
        out = tmp_path / name
        rc, _, err = fmuloop("run", f, "--out", out, "--no-plots", "--no-progress")
        assert rc == 0, err
        _, data = read_rows(out / "signals.csv")
        ref = simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=0.05,
                           output_interval=0.01, start_values={"u": 0.4}, output=["y"])
        assert np.array_equal(data[:, 1], ref["y"]) and data[0, 1] == 0.4 * 2.5, (name, data)
        assert set(os.listdir(out)) == RESULT_FILES
    assert os.listdir(private_tmp) == []
