"""Chapter 6 (diagrams/ch6_delay.yaml): the disturbance source of 6.6, the engine against the
hand-written fused loop of bench/fused_ch6.py, Assumption 6.2 refused before the run, the FMU
plant (tests/fmus), and the Table 6-1/6-2 trends (test_ch6_tables.py)."""
from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fmuloop.runner.app.api import load_diagram

ROOT = Path(__file__).resolve().parents[2]
DIAGRAM = ROOT / "diagrams" / "ch6_delay.yaml"
SHORT = ["simulation.stop_time=2"]


def _fused():
    spec = importlib.util.spec_from_file_location("fused_ch6", ROOT / "bench" / "fused_ch6.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def short(shared_run):
    """The first 2 s (the run test_ch6_fmu.py compares the FMU plant with)."""
    return load_diagram(DIAGRAM, SHORT), shared_run(DIAGRAM, SHORT)


def test_disturbance_source_is_the_tau_d_of_6_6_and_reaches_the_robot(short):
    _, res = short
    t, s = res.t, res.signals
    np.testing.assert_allclose(s["dist.y"][:, 0], 0.2 * np.sin(t / 2), rtol=0, atol=1e-15)
    np.testing.assert_allclose(s["dist.y"][:, 1], 0.1 * np.sin(t / 4), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(s["plant.tau_d"], s["dist.y"])
    assert s["dist.y"][-1, 0] == pytest.approx(0.2 * np.sin(1.0))          # 0.168 N m at 2 s


def test_delays_reach_plant_and_controller(short):
    _, res = short
    t, s = res.t, res.signals
    np.testing.assert_allclose(s["plant_delay.tau"][:, 0], 2 * np.sin(t / 10) + 10, atol=1e-12)
    np.testing.assert_array_equal(s["pred.tau"], s["plant_delay.tau"])
    # the plant gets u(t - tau(t)): zero for the first 10 ms, then the interpolated history
    u, ut = s["ctrl.u"], s["plant_delay.u_tau"]
    assert np.all(ut[:10] == 0.0)
    i = 1500
    back = t[i] - 1e-3 * (2 * np.sin(t[i] / 10) + 10)
    np.testing.assert_allclose(ut[i], [np.interp(back, t, u[:, j]) for j in (0, 1)],
                               atol=1e-12)


def test_engine_equals_the_fused_loop_of_the_same_equations(short):
    """bench/fused_ch6.py shares no block code with the engine: agreement to 1e-10 checks the
    blocks, the wiring and the history discretisation at once."""
    d, res = short
    F = _fused()
    _, m = F.ch6(**F.from_diagram(d))
    for key in ("rms_tracking", "rms_estimation"):
        np.testing.assert_allclose(m[key], res.metrics[key], rtol=1e-10, err_msg=key)


def test_assumption_6_2_violation_is_refused_before_the_run(tmp_path):
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "fmuloop.runner", "run", str(DIAGRAM), "--out",
                        str(out), "--set", "blocks.plant_delay.params.tau_ms=5*sin(100*t) + 10"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 1 and "Traceback" not in p.stderr
    line = next(i for i, text in enumerate(DIAGRAM.read_text().splitlines(), 1)
                if text.lstrip().startswith("plant_delay:"))
    assert p.stderr == (f"fmuloop: error: {DIAGRAM}:{line}: block 'plant_delay' parameter "
                        "'tau_ms': '5*sin(100*t) + 10' is refused: at t = 0 s |tau'| = 0.5 is "
                        "not below max_rate (Assumption 6.2: 0 <= tau <= max_ms = 1000 ms, "
                        "|tau'| < max_rate = 0.3333)\n")
    assert not out.exists()                              # nothing ran, nothing written
