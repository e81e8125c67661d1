"""`fmuloop run` as a user runs it: files written, overrides, interruption, divergence."""
from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from .test_bad_input import GOOD

CMD = [sys.executable, "-m", "fmuloop.runner"]

DIAGRAM = GOOD.replace("log: [plant.q]", """log: [plant.q, ref.q, ctrl.u]
metrics:
  q_final: {kind: final, signal: plant.q}
  rms_e: {kind: rms, signal: plant.q, reference: ref.q}
  u_peak: {kind: max_abs, signal: ctrl.u, window: [0, 0.05]}
plots:
  - file: tracking.png
    title: Tracking
    panels:
      - {signals: ["plant.q[0]"], reference: ["ref.q[0]"], ylabel: "e1 (rad)"}
      - {signals: ["ctrl.u"], ylabel: "u (Nm)"}
""")


def write(tmp_path, text=DIAGRAM):
    f = tmp_path / "d.yaml"
    f.write_text(text)
    return f


def read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def test_run_writes_all_results(tmp_path):
    f = write(tmp_path)
    out = tmp_path / "out"
    p = subprocess.run(CMD + ["run", str(f), "--out", str(out)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    header, data = read_csv(out / "signals.csv")
    assert header == ["t", "plant.q[0]", "plant.q[1]", "ref.q[0]", "ref.q[1]", "ctrl.u[0]",
                      "ctrl.u[1]"]
    assert data.shape == (101, 7)
    assert data[-1, 0] == pytest.approx(0.1)
    m = json.loads((out / "metrics.json").read_text())
    assert m["q_final"] == pytest.approx(list(data[-1, 1:3]), rel=1e-8)
    e = data[:, 1:3] - data[:, 3:5]
    assert m["rms_e"] == pytest.approx(list(np.sqrt(np.mean(e ** 2, axis=0))), rel=1e-6)
    assert (out / "tracking.png").stat().st_size > 1000
    assert "q_final" in p.stdout and "rms_e" in p.stdout
    resolved = (out / "diagram.resolved.yaml").read_text()
    assert "two_link_robot" in resolved
    run = json.loads((out / "run.json").read_text())
    assert run["status"] == "ok" and "numpy" in run["versions"]
    assert not list(out.glob("*.part")) and not list(out.glob(".*tmp*"))


def test_overrides_address_the_tree_from_its_root(tmp_path):
    f = write(tmp_path)
    out = tmp_path / "out"
    p = subprocess.run(CMD + ["run", str(f), "--out", str(out), "--no-plots",
                              "--set", "simulation.stop_time=0.05",
                              "--set", "blocks.plant.params.p1=3.5",
                              "--set", "simulation.log_interval=5"],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    header, data = read_csv(out / "signals.csv")
    assert data.shape[0] == 11 and data[-1, 0] == pytest.approx(0.05)
    assert "p1: 3.5" in (out / "diagram.resolved.yaml").read_text()


def interrupt_when_streaming(proc, part, min_bytes: int, settle: float = 0.0,
                             wait: float = 90):
    """SIGINT to ``proc`` (only) once its ``part`` file holds ``min_bytes`` (and ``settle`` s
    later); its (stdout, stderr)."""
    deadline = time.time() + wait
    while time.time() < deadline and not (part.exists() and part.stat().st_size > min_bytes):
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    time.sleep(settle)
    proc.send_signal(signal.SIGINT)
    return proc.communicate(timeout=60)


@pytest.mark.parametrize("backend, stop_time", [("interpreted", 500), ("compiled", 5000)])
def test_interrupted_run_leaves_complete_files(tmp_path, backend, stop_time):
    f = write(tmp_path, DIAGRAM.replace("stop_time: 0.1", f"stop_time: {stop_time}"))
    out = tmp_path / "out"
    proc = subprocess.Popen(CMD + ["run", str(f), "--out", str(out), "--no-plots",
                                   "--backend", backend],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # interrupt once the run is streaming rows (the first chunk reached the .part file);
    # the compiled backend may compile first (the session's cache is cold)
    _, err = interrupt_when_streaming(proc, out / "signals.csv.part", 10000, settle=0.3,
                                      wait=300)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    header, data = read_csv(out / "signals.csv")       # every row complete
    assert data.shape[1] == len(header) and 10 < data.shape[0] < 1000 * stop_time + 1
    assert np.all(np.diff(data[:, 0]) > 0)
    json.loads((out / "metrics.json").read_text())
    run = json.loads((out / "run.json").read_text())
    assert run["status"] == "interrupted" and run["backend"]["backend"] == backend
    # the signals, run.json and the metrics end at the same step (rows of steps 0..n)
    assert run["steps"] == data.shape[0] - 1 and run["metrics_up_to_t"] == run["t_end"]
    assert f"{run['t_end']:.12g}" == f"{data[-1, 0]:.12g}"


def test_diverging_run_keeps_results_and_names_the_culprit(tmp_path):
    text = DIAGRAM.replace("kp: 20, kd: 10", "kp: 20, kd: 1.0e5")
    f = write(tmp_path, text)
    out = tmp_path / "out"
    p = subprocess.run(CMD + ["run", str(f), "--out", str(out), "--no-plots"],
                       capture_output=True, text=True)
    assert p.returncode == 1 and "Traceback" not in p.stderr
    assert "diverged" in p.stderr and "plant" in p.stderr and "t = " in p.stderr
    header, data = read_csv(out / "signals.csv")
    assert data.shape[0] >= 2 and np.all(np.isfinite(data))


def test_schema_and_blocks_commands(tmp_path):
    p = subprocess.run(CMD + ["schema"], capture_output=True, text=True)
    assert p.returncode == 0
    schema = json.loads(p.stdout)
    assert {"simulation", "blocks", "connections", "log", "metrics", "plots"} <= \
        set(schema["properties"])
    blocks, ref = schema["properties"]["blocks"]["anyOf"]     # a mapping, or a $name
    assert ref == {"$ref": "#/definitions/ParameterRef"}
    variants = [v for v in blocks["additionalProperties"]["oneOf"]
                if "const" in v.get("properties", {}).get("type", {})]
    types = {v["properties"]["type"]["const"] for v in variants}
    assert {"two_link_robot", "dnn_identifier", "rise_controller", "fmu"} <= types
    robot = next(v for v in variants if v["properties"]["type"]["const"] == "two_link_robot")
    params, ref = robot["properties"]["params"]["anyOf"]    # params, or params: $name
    assert "p1" in params["properties"] and ref["$ref"] == "#/definitions/ParameterRef"
    p = subprocess.run(CMD + ["blocks"], capture_output=True, text=True)
    assert p.returncode == 0 and "two_link_robot" in p.stdout


def test_graph_command_draws_png(tmp_path):
    f = write(tmp_path)
    png = tmp_path / "g.png"
    p = subprocess.run(CMD + ["graph", str(f), "-o", str(png)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_unwritable_output_folder_is_a_clear_error(tmp_path):
    f = write(tmp_path)
    (tmp_path / "file").write_text("x")
    p = subprocess.run(CMD + ["run", str(f), "--out", str(tmp_path / "file" / "out")],
                       capture_output=True, text=True)
    assert p.returncode == 1 and "Traceback" not in p.stderr
    assert p.stderr == (f"fmuloop: error: cannot create the output folder {tmp_path}/file/out: "
                        "a part of the path is a file, not a folder\n")


def test_memory_stays_flat_for_a_long_run_to_disk(tmp_path):
    """Peak RSS of a 100 s run (100k logged rows of 8 columns) equals that of a 2 s run: the
    signals stream to disk and are not read back unless asked for."""
    code = """
import resource, sys
from fmuloop.runner.app.api import load_diagram, run_diagram
r = run_diagram(load_diagram(sys.argv[1], ['simulation.stop_time=' + sys.argv[2]]),
                out_dir=sys.argv[3], plots=False)
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""
    diagram = str(Path(__file__).resolve().parents[2] / "diagrams" / "pd_robot.yaml")
    peak = {}
    for T in ("2", "100"):
        p = subprocess.run([sys.executable, "-c", code, diagram, T, str(tmp_path / T)],
                           capture_output=True, text=True)
        assert p.returncode == 0, p.stderr
        peak[T] = int(p.stdout.split()[-1])
    rows = sum(1 for _ in open(tmp_path / "100" / "signals.csv")) - 1
    assert rows == 100001
    assert peak["100"] - peak["2"] < 10 * 1024, peak      # KiB: < 10 MB growth for 50x the rows


def test_profile_times_every_block_and_solver_stage(tmp_path):
    """fmuloop run --profile: a table per block method and per phase (rk4: 4 stages) with the
    exact call counts of a 200-step run, and the bar chart in the output folder."""
    f = write(tmp_path)
    out = tmp_path / "out"
    p = subprocess.run(CMD + ["run", str(f), "--out", str(out), "--no-plots", "--profile",
                              "--set", "simulation.stop_time=0.2"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr
    rows = {}
    for line in p.stdout.splitlines():
        cells = [c.strip() for c in line.split("|")]
        if len(cells) == 5 and cells[1].isdigit():
            rows[cells[0]] = (int(cells[1]), float(cells[2]), float(cells[4].rstrip(" %")))
    # 200 steps: outputs at 201 grid points + 3 later stages per step, and one start pass
    assert rows["plant (two_link_robot) derivative"][0] == 800
    for b in ("ref (trajectory) output", "ctrl (pd_controller) output",
              "plant (two_link_robot) output"):
        assert rows[b][0] == 802
    assert [rows[f"solver stage {s}"][0] for s in (1, 2, 3, 4)] == [200] * 4
    assert rows["outputs at the grid points"][0] == 202
    assert rows["record (log, metrics)"][0] == 201
    phases = [k for k in rows if "(" not in k or k.startswith(("record", "solver arith",
                                                                "master"))]
    assert 99.0 <= sum(rows[k][2] for k in phases) <= 101.0       # phases add up to the run
    assert (out / "profile.png").stat().st_size > 10000


def test_versions_are_read_once_and_returned_as_a_fresh_dict():
    """run.json's versions: the package metadata is read once per process (a sweep worker
    writes many runs); a caller that changes the dict does not change the next one."""
    from fmuloop.runner.app.session import versions

    a = versions()
    assert "python" in a and "numpy" in a
    a["numpy"] = "changed"
    assert versions()["numpy"] != "changed" and versions() == versions()


def test_the_program_freezes_what_is_left_at_exit_and_in_process_calls_do_not(tmp_path):
    """``fmuloop`` as the program (``main()``) freezes the objects left before the
    interpreter exits (its final collections skipped them: 0.2-0.3 s of a compiled run's
    exit); the exit code and every file are as before. ``main(argv)`` from Python does not."""
    import gc

    from fmuloop.runner.app import cli

    d = tmp_path / "d.yaml"
    d.write_text(GOOD)
    code = ("import gc, sys\nfrom fmuloop.runner.app import cli\n"
            f"sys.argv = ['fmuloop', 'run', {str(d)!r}, '--out', {str(tmp_path / 'o')!r}, "
            "'--no-plots']\nrc = cli.main()\nprint(gc.get_freeze_count() > 0, rc)\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120)
    assert p.stdout.split()[-2:] == ["True", "0"], p.stderr
    assert json.loads((tmp_path / "o" / "run.json").read_text())["status"] == "ok"
    before = gc.get_freeze_count()
    assert cli.main(["validate", str(d)]) == 0
    assert gc.get_freeze_count() == before
