"""The report and compare with FMU plants (FMUs built from C in the session): a run whose FMU
crashes gets a report saying so (signal, FMU block, the stack at the fault), and the native
Figure 3-2 loop against its co-simulation FMU twin differs by the CS one-step lag, found on
the plant's angles and located in time as numpy finds it in the two files."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from ..cli.test_report import page_data
from .diagrams import robot_fmu_diagram

ROOT = Path(__file__).resolve().parents[2]
CMD = [sys.executable, "-m", "fmuloop.runner"]


def run(*args):
    return subprocess.run(CMD + [str(a) for a in args], capture_output=True, text=True)


def test_crashed_run_report_says_what_happened(built_fmus, tmp_path):
    f = tmp_path / "d.yaml"
    f.write_text(robot_fmu_diagram(built_fmus["crashing_robot"], "cs", stop=0.5,
                                   start={"crash_time": 0.2, "crash_mode": 1,
                                          "step_delay": 4e-3},
                                   metrics="  u_rms: {kind: rms, signal: ctrl.u}"))
    out = tmp_path / "out"
    p = run("run", f, "--out", out, "--report", "--no-progress")
    assert p.returncode == 1 and "crashed" in p.stderr and "Traceback" not in p.stderr
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "crashed"
    html = (out / "report.html").read_text()
    assert "What happened: crashed" in html and "SIGSEGV" in html
    assert "FMU blocks: plant (crashing_robot.fmu)" in html
    assert "Python stack at the fault" in html and "in do_step" in html
    t_last = max(max(tr["x"]) for g in page_data(html)["groups"] for tr in g["traces"])
    assert 0.05 < t_last < 0.21 and info["rows"] > 50   # the rows flushed before the crash
    assert 'id="block-plant" data-block="plant"' in html


def test_native_and_cs_fmu_figure_3_2_differ_where_numpy_says(built_fmus, tmp_path):
    native, cs = tmp_path / "native", tmp_path / "cs"
    common = ["--set", "simulation.stop_time=1.5", "--no-plots", "--no-progress"]
    assert run("run", ROOT / "diagrams" / "ch3_identifier_rise.yaml", "--out", native,
               *common).returncode == 0
    p = run("run", ROOT / "diagrams" / "ch3_identifier_rise_fmu.yaml", "--out", cs, *common,
            "--set", "blocks.plant.kind=cs", "--set",
            f"blocks.plant.path={built_fmus['two_link_robot']}")
    assert p.returncode == 0, p.stderr
    p = run("compare", native, cs, "--signals", "plant.q*", "--atol", "1e-4", "--rtol", "0",
            "--out", tmp_path / "c")
    assert p.returncode == 1
    a = np.loadtxt(native / "signals.csv", delimiter=",", skiprows=1)
    b = np.loadtxt(cs / "signals.csv", delimiter=",", skiprows=1)
    header = (native / "signals.csv").read_text().splitlines()[0].split(",")
    for name in ("plant.q[0]", "plant.q[1]"):
        j = header.index(name)
        d = np.abs(a[:, j] - b[:, j])
        row = next(ln for ln in p.stdout.splitlines() if ln.startswith(name))
        cells = [c.strip() for c in row.split("|")]
        assert float(cells[1]) == float(f"{d.max():.3e}")            # the largest |A - B|
        assert float(cells[2]) == float(f"{a[np.argmax(d - 1e-4), 0]:.6g}")   # and where
    assert "2 of 2 signals outside the tolerance" in p.stdout
    q = header.index("plant.q[1]")
    assert 1e-4 < np.abs(a[:, q] - b[:, q]).max() < 1e-2      # the CS lag, not a failure
