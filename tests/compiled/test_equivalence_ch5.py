"""The Chapter 5 blocks in both backends: the output-feedback loop (encoder, ofb filter, DNN
OFB observer, OFB controller, held torque) and the PID comparison agree to 1e-10 (the bundled
diagrams over 0.5 s in test_bundled_diagrams.py; here 2 s of the OFB loop with the native
plant, 0.3 s with the robot FMU in model exchange), and a nominal model whose M(q) is
singular stops both with the same error (the compiled kernel reports the status, the block's
Python method words the error).

The loop's sgn terms grow an ulp: a step of another length in the interpreted master's
model-exchange step ((t + h) - t instead of h) grew to 3.6e-10 over the full 20 s, so the
ME run here is checked at 1e-13 over 0.3 s, where that step showed at once (t = 8 ms). The
sigmoid rounds alike in both forms of kernelops.py; the sums (BLAS against the loops) may
differ by an ulp, 1.1e-13 over the full 20 s."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fmuloop.blocks.kernelops import sigmoid_into
from fmuloop.errors import FmuloopError
from fmuloop.runner.app.api import load_diagram, run_diagram

from .test_equivalence import assert_same, run_both

DIAGRAMS = Path(__file__).resolve().parents[2] / "diagrams"
OFB = DIAGRAMS / "ch5_ofb.yaml"


def test_ofb_loop_agrees_over_2_s():
    a, c = run_both(lambda ov: load_diagram(OFB, ["simulation.stop_time=2", *ov]))
    assert len(a.t) == 2001
    assert_same(a, c)


def test_ofb_loop_with_the_me_robot_fmu_agrees_to_1e_13(built_fmus):
    """Model exchange: the master's event-aware step. (t + h) - t first differs from h at
    t = 8 ms, so 0.3 s shows a step of another length at once (the session's robot FMU)."""
    sets = [f"blocks.plant.path={built_fmus['two_link_robot']}", "blocks.plant.kind=me",
            "plots=[]", "simulation.stop_time=0.3"]
    a, c = run_both(lambda ov: load_diagram(DIAGRAMS / "ch5_ofb_fmu.yaml", sets + ov))
    assert len(a.t) == 301
    assert_same(a, c, tol=1e-13)


def test_the_sigmoid_is_the_same_numbers_in_both_forms():
    """sigmoid_into, CPython (scipy's expit) against numba on the same arrays: equal bit for
    bit, over the whole range and at the overflow ends."""
    pytest.importorskip("numba")
    from numba import njit

    import fmuloop.runner.engine.compiled.jit  # noqa: F401  (registers the numba forms)

    @njit
    def sig(x, out):
        sigmoid_into(x, out)

    rng = np.random.default_rng(3)
    x = np.concatenate([rng.normal(0.0, 20.0, 5000),
                        [-800.0, -745.0, -40.0, -0.0, 0.0, 40.0, 800.0, -np.inf, np.inf]])
    got, want = np.empty_like(x), np.empty_like(x)
    sig(x, got)
    with np.errstate(over="ignore"):
        sigmoid_into(x, want)
    np.testing.assert_array_equal(got, want)


def test_a_singular_nominal_model_stops_both_backends_alike():
    """p1 = 0.4 (with p2 = 0.196, p3 = 0.242): det M = p1 p2 - p2^2 - p3^2 cos^2 q2 < 0 for
    |q2| < 0.595 rad, so at q2(0) = 0."""
    msgs = []
    for backend in ("interpreted", "compiled"):
        d = load_diagram(OFB, ["simulation.stop_time=0.01", "parameters.p1=0.4",
                               "blocks.plant.params.p1=3.473", f"simulation.backend={backend}"])
        with pytest.raises(FmuloopError) as ei:
            run_diagram(d, out_dir=None, plots=False)
        msgs.append(str(ei.value))
    assert msgs[0] == msgs[1]
    assert "parameter 'p1'" in msgs[0] and "makes the nominal M(q) singular" in msgs[0] \
        and "q2 = 0 rad, t = 0 s" in msgs[0], msgs[0]
