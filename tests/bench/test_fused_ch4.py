"""bench/fused_numba.py ``ch4`` (the hand-fused numba loop of diagrams/ch4_observer.yaml that
bench/bench_backends.py times) computes what the engine computes: every logged signal of a 1 s
run agrees with the interpreted engine's to 1e-8 (they agree to ~1e-13: same equations, same
initial weights and noise stream, the sampled outputs held over the step as the engine does)."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from fmuloop.runner.app.api import load_diagram, run_diagram

ROOT = Path(__file__).resolve().parents[2]
DIAGRAM = ROOT / "diagrams" / "ch4_observer.yaml"


def _fused_numba():
    spec = importlib.util.spec_from_file_location("fused_numba", ROOT / "bench" / "fused_numba.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_fused_ch4_matches_engine():
    fn = _fused_numba()
    X = fn.ch4(stop_time=1.0)
    res = run_diagram(load_diagram(DIAGRAM, overrides=["simulation.stop_time=1", "plots=[]",
                                                      "simulation.backend=interpreted"]),
                      out_dir=None, plots=False)
    assert X.shape == (len(res.t), 2 * len(fn.CH4_LOG))
    for i, name in enumerate(fn.CH4_LOG):
        err = float(np.max(np.abs(np.asarray(res.signals[name]) - X[:, 2 * i:2 * i + 2])))
        assert err < 1e-8, f"{name}: fused and engine differ by {err:.3g}"
    # the run moved: the observers' estimates are not trivially zero
    assert np.max(np.abs(res.signals["dnn.dxhat"])) > 0.1
