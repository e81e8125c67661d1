"""``simulation.coupling_order``: the polynomial that carries the values exchanged with an
iterated co-simulation FMU through a communication step, measured as the order of the
coupling error on a small smooth loop (the bundled C robot FMU under a PD controller through
a first-order lag, a continuous native state), against the same loop with the plant as model
exchange at the same step (one RK4 over all states: no coupling error)."""
from __future__ import annotations

import numpy as np
import pytest

from fmuloop.errors import DiagramError
from fmuloop.lagrange import lagrange_weights
from fmuloop.runner.app.api import load_diagram, run_diagram


def loop(path, kind: str, h: float, **sim) -> dict:
    plant = {"type": "fmu", "path": str(path), "kind": kind, "inputs": {"u": ["tau1", "tau2"]},
             "outputs": {"x": ["q1", "q2", "dq1", "dq2"]}}
    if kind == "cs":
        plant["interpolate_inputs"] = True
    return {"simulation": {"stop_time": 0.4, "step": h, **sim},
            "blocks": {"ref": {"type": "trajectory",
                               "params": {"q": ["0.5*sin(3*t)", "0.3*cos(2*t)"]}},
                       "c": {"type": "pd_controller", "params": {"kp": 40, "kd": 12}},
                       "lag": {"type": "transfer_function", "params": {"tf": "30/(s+30)", "n": 2}},
                       "plant": plant},
            "connections": ["ref.q -> c.q_d", "ref.dq -> c.dq_d", "c.u -> lag.u",
                            "lag.y -> plant.u", "plant.x[0:2] -> c.q", "plant.x[2:4] -> c.dq"],
            "log": ["plant.x"]}


def coupling_error(path, h: float, order: int):
    me = run_diagram(load_diagram(loop(path, "me", h)), plots=False, supervise=False)
    cs = run_diagram(load_diagram(loop(path, "cs", h, coupling="iterative", coupling_order=order,
                                       coupling_tolerance=1e-13)), plots=False, supervise=False)
    return np.max(np.abs(me.signals["plant.x"] - cs.signals["plant.x"])), cs


def test_lagrange_weights_reproduce_polynomials_of_their_degree():
    for k in (2, 3, 4):
        nodes = np.arange(2 - k, 2, dtype=float)
        for s in (-0.3, 0.0, 0.5, 0.8, 1.0):
            w = np.array(lagrange_weights(s, k))
            for deg in range(k):
                assert w @ nodes ** deg == pytest.approx(s ** deg, abs=1e-14)


def test_cubic_coupling_raises_the_order_of_the_coupling_error(built_fmus):
    """FMI 3 (inputs set at the FMU's stage times): linear coupling is second order (the error
    quarters when the step halves; measured 3.03e-3, 7.60e-4 at 4 and 2 ms), the cubic one
    third order (4.98e-4, 6.28e-5: fourth order per step, one order lost to its first two
    steps, which have no past points)."""
    path = built_fmus["two_link_robot_fmi3"]
    e1 = [coupling_error(path, h, 1)[0] for h in (4e-3, 2e-3)]
    e3, cs = zip(*(coupling_error(path, h, 3) for h in (4e-3, 2e-3)))
    assert 3.5 < e1[0] / e1[1] < 4.5, e1
    assert e3[0] / e3[1] > 7 and e3[1] < e1[1] / 10, (e1, e3)
    c = cs[1].solve["coupling"]
    assert c["order"] == 3 and c["input_orders"] == {"plant": 3} and not cs[1].notes


def test_fmi2_inputs_stay_linear_under_a_higher_order_and_the_run_says_so(built_fmus):
    """FMI 2 hands the FMU first input derivatives only: the outputs follow the cubic, the
    inputs the line, so the error stays second order (smaller)."""
    path = built_fmus["two_link_robot"]
    e1, _ = coupling_error(path, 1e-3, 1)
    e3, cs = coupling_error(path, 1e-3, 3)
    assert e3 < e1, (e1, e3)
    assert cs.solve["coupling"]["input_orders"] == {"plant": 1}
    assert any("inputs of 'plant' move linearly" in n for n in cs.notes), cs.notes


def test_coupling_order_out_of_range_is_one_line_naming_the_setting(built_fmus):
    with pytest.raises(DiagramError, match="coupling_order"):
        load_diagram(loop(built_fmus["two_link_robot"], "cs", 1e-3, coupling="iterative",
                          coupling_order=4))
