"""Figure 3-2 (diagrams/ch3_identifier_rise.yaml): tracking and identification errors converge,
the control input is continuous and bounded, the chattering residual scales with the step, and
the engine agrees with the hand-written fused loop of bench/fused.py (same equations, same
initial weights)."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from fmuloop.blocks.identifiers import DNNIdentifier
from fmuloop.runner.app.api import load_diagram, run_diagram
from fmuloop.runner.engine.master import block_rng

ROOT = Path(__file__).resolve().parents[2]
DIAGRAM = ROOT / "diagrams" / "ch3_identifier_rise.yaml"


def _run(step: float):
    return run_diagram(load_diagram(DIAGRAM, overrides=[f"simulation.step={step}"]),
                       out_dir=None, plots=False)


@pytest.fixture(scope="module")
def r1(shared_run):
    """The run at 1 ms (the diagram's step: the run the compiled equivalence test checks)."""
    return shared_run(DIAGRAM, ["simulation.step=1.0e-3"])


@pytest.fixture(scope="module")
def r05():
    return _run(5.0e-4)


def test_errors_converge(r1):
    m = r1.metrics
    # measured at 1 ms (rad): e_last1s = [1.08e-5, 8.58e-4], q~_last1s = [5.04e-4, 4.98e-4]
    te, ie = np.asarray(m["tracking_error_last1s"]), np.asarray(m["identification_error_last1s"])
    assert te[0] < 5e-5 and 4e-4 < te[1] < 1.5e-3, te
    assert np.all((3e-4 < ie) & (ie < 8e-4)), ie
    # against the initial errors e(0) = q~(0) = [-0.3, 0.2]: three orders of magnitude down
    assert np.all(te < 0.01 * np.array([0.3, 0.2])) and np.all(ie < 0.01 * np.array([0.3, 0.2]))
    # RMS over the whole run (dominated by the transient), measured [0.03534, 0.02623] and
    # [0.03358, 0.01836]
    np.testing.assert_allclose(m["rms_tracking"], [0.03534, 0.02623], rtol=0.03)
    np.testing.assert_allclose(m["rms_identification"], [0.03358, 0.01836], rtol=0.03)


def test_control_input_continuous_and_bounded(r1):
    u, unn = r1.signals["ctrl.u"], r1.signals["ctrl.u_nn"]
    assert np.all(np.isfinite(u))
    du = np.abs(np.diff(u, axis=0)).max(0)
    # measured max |du| per 1 ms step: [2.8, 0.23] N m (at t = 0, the steepest moment),
    # after 1 s [0.45, 0.055]; |u| <= [110.9, 12.9] N m
    assert np.all(du < [4.0, 0.4]), du
    late = np.abs(np.diff(u, axis=0)[r1.t[1:] > 1.0 + 1e-9]).max(0)
    assert np.all(late < [0.7, 0.1]), late
    assert np.all(np.abs(u).max(0) < [130.0, 20.0])
    assert np.all(np.abs(unn).max(0) < [3.0, 0.5])          # measured [1.57, 0.17]


def test_step_scaling(r1, r05):
    """Sign terms chatter at the step: the position identification residual and the per-step
    jump of u are O(h) (they halve with h); the link-2 tracking residual does not depend on h
    (it is the still-decaying error of the slow alpha_r = 5 loop)."""
    i1 = np.asarray(r1.metrics["identification_error_last1s"])
    i05 = np.asarray(r05.metrics["identification_error_last1s"])
    ratio = i1 / i05
    assert np.all((1.7 < ratio) & (ratio < 2.3)), ratio          # measured [2.0, 2.0]
    du1 = np.abs(np.diff(r1.signals["ctrl.u"], axis=0)).max(0)
    du05 = np.abs(np.diff(r05.signals["ctrl.u"], axis=0)).max(0)
    assert np.all((1.8 < du1 / du05) & (du1 / du05 < 2.2)), du1 / du05
    t1, t05 = r1.metrics["tracking_error_last1s"][1], r05.metrics["tracking_error_last1s"][1]
    assert 0.8 < t1 / t05 < 1.2, (t1, t05)
    np.testing.assert_allclose(r05.metrics["rms_tracking"], r1.metrics["rms_tracking"], rtol=0.01)


def test_engine_matches_fused_loop(r1):
    spec = importlib.util.spec_from_file_location("fused", ROOT / "bench" / "fused.py")
    fused = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fused)
    init = DNNIdentifier().start(0.0, block_rng(1, "ident"))
    t, X, U = fused.ch3(W0=init["W_hat"], V0=init["V_hat"])
    np.testing.assert_allclose(r1.t, t, atol=1e-12)
    # chattering sign terms amplify round-off differences: agree to ~1e-9 rad, not 1e-15
    assert np.abs(r1.signals["plant.q"] - X[:, :2]).max() < 1e-6
    assert np.abs(r1.signals["ident.xhat"] - X[:, 4:8]).max() < 1e-4
    assert np.abs(r1.signals["ctrl.u"] - U[:, :2]).max() < 1e-3
    assert np.abs(r1.signals["ctrl.u_nn"] - U[:, 2:]).max() < 1e-5


def test_seed_repeatable_and_projection_inactive(r1):
    """Bit-for-bit repeatable; switching the (never reached) projection off changes nothing."""
    d = load_diagram(DIAGRAM, overrides=["simulation.stop_time=1",
                                         "blocks.ident.params.proj_bound=none",
                                         "metrics={}"])
    a = run_diagram(d, out_dir=None, plots=False)
    n = len(a.t)
    np.testing.assert_array_equal(a.signals["plant.q"], r1.signals["plant.q"][:n])


def test_a_diagonal_gain_keeps_the_weights_in_the_bound():
    """Figure 3-2 with Gamma_w = diag(100, 1, ..., 1), Gamma_v = diag(100, 1, 1, 1) and bounds
    [0.4, 1]: ||W_hat|| stays within 0.4 + 0.04 (measured max 0.4277 over 2 s; the law as
    printed in (3-11), Gamma proj[.], reached 0.581 in the same run)."""
    g = "diag(" + ", ".join(["100"] + ["1"] * 15) + ")"
    d = load_diagram(DIAGRAM, overrides=[
        "simulation.stop_time=2", f"blocks.ident.params.gamma_w={g}",
        "blocks.ident.params.gamma_v=diag(100, 1, 1, 1)", "blocks.ident.params.proj_bound=[0.4, 1]",
        "log=[ident.W_hat, ident.V_hat]", "metrics={}", "plots=[]"])
    r = run_diagram(d, out_dir=None, plots=False)
    nw = np.linalg.norm(r.signals["ident.W_hat"], axis=1)
    nv = np.linalg.norm(r.signals["ident.V_hat"], axis=1)
    assert 0.42 < nw.max() <= 0.44, nw.max()
    assert nv.max() <= 1.1
