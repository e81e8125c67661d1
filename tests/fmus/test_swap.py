"""The swap the design promises: the same closed loop with the native plant and with FMU plants
(C FMU: FMI 2 and 3, ME and CS; PythonFMU: CS), changing only the plant block."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fmuloop.runner.app.api import load_diagram, run_diagram

DIAGRAMS = Path(__file__).resolve().parents[2] / "diagrams"
SHORT = ["simulation.stop_time=3"]


@pytest.fixture(scope="module")
def native(shared_run):
    return shared_run(DIAGRAMS / "ch3_identifier_rise.yaml", SHORT)


def fmu_run(path: Path, kind: str, extra=()):
    d = load_diagram(DIAGRAMS / "ch3_identifier_rise_fmu.yaml",
                     SHORT + [f"blocks.plant.path={path}", f"blocks.plant.kind={kind}", *extra])
    return run_diagram(d, plots=False)


@pytest.mark.parametrize("fmu", ["two_link_robot", "two_link_robot_fmi3"])
def test_model_exchange_fmu_matches_native_to_solver_tolerance(built_fmus, native, fmu):
    res = fmu_run(built_fmus[fmu], "me")
    # same RK4 on the same equations (the C derivatives are bit-identical to the native block)
    err = np.max(np.abs(res.signals["plant.q"] - native.signals["plant.q"]))
    assert err < 1e-10, err
    assert np.max(np.abs(res.signals["ctrl.u"] - native.signals["ctrl.u"])) < 1e-7


@pytest.mark.parametrize("fmu,kind", [("two_link_robot", "cs"), ("two_link_robot_fmi3", "cs"),
                                      ("two_link_robot_pythonfmu", "cs")])
def test_co_simulation_fmu_matches_native_within_the_zoh_bound(built_fmus, native, fmu, kind):
    """CS holds the plant's inputs AND outputs over each 1 ms communication step, so the
    controller sees x(t_k) throughout [t_k, t_k + h): a lag of up to one step h, against the
    native loop that re-evaluates everything inside each RK4 stage. The position difference is
    then of order h * max|q'| (~1.1 rad/s here): measured max |q_cs - q_native| = 3.36e-3 rad
    over 3 s (and 8 s), identical for the C FMI 2, C FMI 3 and PythonFMU FMUs, first order in h
    (test below). Bound: 5e-3 rad; the RMS metrics of the loop stay within 2 %."""
    res = fmu_run(built_fmus[fmu], kind)
    err = np.max(np.abs(res.signals["plant.q"] - native.signals["plant.q"]))
    assert 1e-5 < err < 5e-3, err
    for k in ("rms_tracking", "rms_identification"):
        np.testing.assert_allclose(res.metrics[k], native.metrics[k], rtol=0.02)


def test_cs_difference_is_first_order_in_the_step(built_fmus):
    errs = []
    for h in ("2.0e-3", "1.0e-3", "5.0e-4"):
        o = SHORT + [f"simulation.step={h}"]
        nat = run_diagram(load_diagram(DIAGRAMS / "ch3_identifier_rise.yaml", o), plots=False)
        d = load_diagram(DIAGRAMS / "ch3_identifier_rise_fmu.yaml",
                         o + [f"blocks.plant.path={built_fmus['two_link_robot']}",
                              "blocks.plant.kind=cs"])
        res = run_diagram(d, plots=False)
        errs.append(np.max(np.abs(res.signals["plant.q"] - nat.signals["plant.q"])))
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all((ratios > 1.6) & (ratios < 2.6)), (errs, ratios)


def test_swap_through_the_cli_with_one_set(built_fmus, tmp_path):
    out = tmp_path / "o"
    p = subprocess.run([sys.executable, "-m", "fmuloop.runner", "run",
                        str(DIAGRAMS / "ch3_identifier_rise_fmu.yaml"), "--out", str(out),
                        "--no-plots", "--set", "simulation.stop_time=1",
                        "--set", f"blocks.plant.path={built_fmus['two_link_robot']}",
                        "--set", "blocks.plant.kind=cs"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert len(m["rms_tracking"]) == 2 and all(v < 0.2 for v in m["rms_tracking"])


# ------------------------------------------------------------------ chapter 4 observer study
@pytest.fixture(scope="module")
def ch4_native(shared_run):
    return shared_run(DIAGRAMS / "ch4_observer.yaml", SHORT)   # test_linearize.py's run too


@pytest.mark.parametrize("fmu", ["two_link_robot", "two_link_robot_fmi3"])
def test_observer_study_with_the_me_fmu_plant_matches_native(built_fmus, ch4_native, fmu):
    d = load_diagram(DIAGRAMS / "ch4_observer_fmu.yaml",
                     SHORT + [f"blocks.plant.path={built_fmus[fmu]}"])
    res = run_diagram(d, plots=False)
    for key, val in ch4_native.metrics.items():
        np.testing.assert_allclose(res.metrics[key], val, rtol=1e-9, atol=1e-12, err_msg=key)


def test_observer_study_with_the_cs_fmu_plant_keeps_table_4_1(built_fmus, ch4_native):
    """CS at 1 ms: the estimators see the same sampled measurement; only the held plant
    velocity (the metric reference) and the one-step input lag differ. Measured over 3 s: the
    central-difference and high-gain cells agree to < 3e-4, the DNN within 5 %, Xian's
    (whose estimate p + K0 x~ reacts fastest to the held samples) within 13 %; bound 20 %."""
    d = load_diagram(DIAGRAMS / "ch4_observer_fmu.yaml",
                     SHORT + [f"blocks.plant.path={built_fmus['two_link_robot']}",
                              "blocks.plant.kind=cs"])
    res = run_diagram(d, plots=False)
    for est in ("central_difference", "xian", "high_gain", "dnn"):
        np.testing.assert_allclose(res.metrics[f"rms_steady.{est}"],
                                   ch4_native.metrics[f"rms_steady.{est}"], rtol=0.20)


# ------------------------------------------------------------------ chapter 5 OFB study
@pytest.fixture(scope="module")
def ch5_native(shared_run):
    return shared_run(DIAGRAMS / "ch5_ofb.yaml", SHORT)        # test_table51.py's "proposed"


@pytest.mark.parametrize("fmu,kind", [("two_link_robot", "me"), ("two_link_robot_fmi3", "me"),
                                      ("two_link_robot", "cs")])
def test_ofb_study_with_the_fmu_plant_matches_native(built_fmus, ch5_native, fmu, kind):
    """ME: the same RK4 on the same equations. CS: the loop of ch5_ofb.yaml is digital (the
    encoder samples the position at the 1 ms grid, the torque is held over each step by the
    zero-order hold), so a CS plant stepped at 1 ms with its input held sees exactly what the
    native plant sees: the one-step lag of the ch3 study (a controller reading the plant inside
    the RK4 stages) does not exist here. Measured over 3 s: ME agrees with the native run to
    1.7e-13 rad (q) and 2.2e-12 N m (u), CS to 3e-17 rad with a bit-identical torque."""
    d = load_diagram(DIAGRAMS / "ch5_ofb_fmu.yaml",
                     SHORT + [f"blocks.plant.path={built_fmus[fmu]}", f"blocks.plant.kind={kind}"])
    res = run_diagram(d, plots=False)
    for sig, tol in (("plant.q", 1e-10), ("enc.y", 1e-10), ("zoh.y", 1e-9), ("dnn.dxhat", 1e-10)):
        err = np.max(np.abs(res.signals[sig] - ch5_native.signals[sig]))
        assert err < tol, (sig, err)
    for key in ("drift.weights", "drift.W", "drift.V"):
        np.testing.assert_allclose(res.metrics[key], ch5_native.metrics[key], rtol=1e-6,
                                   err_msg=key)
