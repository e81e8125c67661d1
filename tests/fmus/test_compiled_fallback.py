"""An FMU plant runs in compiled code from the command line (issue 23; it used to fall back to
the interpreted backend): no fallback note, run.json says compiled, and the metrics are those
of the interpreted run to 1e-10. The diagram is Figure 3-2's with the robot FMU plant in
model exchange, over test_compiled_fmu.py's 0.3 s: the loop it compiles is that test's (one
compile per session for both)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

CH3 = str(Path(__file__).resolve().parents[2] / "diagrams" / "ch3_identifier_rise_fmu.yaml")


def test_fmu_plant_runs_compiled_from_the_cli(built_fmus, tmp_path):
    plant = f"blocks.plant.path={built_fmus['two_link_robot']}"
    runs = {}
    for backend in ("compiled", "interpreted"):
        out = tmp_path / backend
        p = subprocess.run([sys.executable, "-m", "fmuloop.runner", "run", CH3, "--no-plots",
                            "--backend", backend, "--out", str(out), "--set", plant,
                            "--set", "blocks.plant.kind=me", "--set", "plots=[]",
                            "--set", "simulation.stop_time=0.3"],
                           capture_output=True, text=True, timeout=300)
        assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr
        runs[backend] = (p.stderr, json.loads((out / "metrics.json").read_text()),
                         json.loads((out / "run.json").read_text())["backend"])
    err, metrics, info = runs["compiled"]
    assert not [ln for ln in err.splitlines() if "backend" in ln], err
    assert info["backend"] == "compiled" and "python" not in info, info
    ref = runs["interpreted"][1]
    assert metrics.keys() == ref.keys()
    for k, v in ref.items():
        if v is None:                        # a window past the end of the shortened run
            assert metrics[k] is None, k
        else:
            np.testing.assert_allclose(metrics[k], v, rtol=1e-10, atol=1e-10, err_msg=k)
