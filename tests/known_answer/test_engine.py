"""The master algorithm on problems with known answers."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from fmuloop.runner.app.api import build, load_diagram, run_diagram
from fmuloop.errors import AlgebraicLoopError, NonFiniteError
from fmuloop.runner.engine.master import Master

A = [[0.0, 1.0], [-4.0, -0.4]]


def run_plan(diagram: dict, log: str):
    d = load_diagram(diagram)
    blocks, plan = build(d)
    sim = d.spec.simulation
    from fmuloop.runner.frontend.ports import parse_ref
    view = plan.signal_view(parse_ref(log))
    rows = []
    m = Master(plan, t0=sim.start_time, t1=sim.stop_time, h=sim.step, solver=sim.solver,
               seed=sim.seed, on_record=lambda n, t: rows.append((t, *view)),
               solver_options={"rtol": sim.rtol, "atol": sim.atol})
    m.start()
    try:
        m.run()
    finally:
        m.stop()
    a = np.array(rows)
    return a[:, 0], a[:, 1:]


def linear(step, solver="rk4", T=2.0):
    return {"simulation": {"stop_time": T, "step": step, "solver": solver},
            "blocks": {"sys": {"type": "state_space",
                               "params": {"A": A, "B": [[0.0], [0.0]], "x0": [1.0, 0.0]}},
                       "zero": {"type": "constant", "params": {"value": [0.0]}}},
            "connections": ["zero.y -> sys.u"]}


def test_linear_system_matches_expm():
    t, y = run_plan(linear(1e-2), "sys.y")
    exact = np.array([expm(np.array(A) * ti) @ [1.0, 0.0] for ti in t])
    assert np.max(np.abs(y - exact)) < 1e-7


@pytest.mark.parametrize("solver,order", [("rk4", 4), ("euler", 1)])
def test_convergence_order(solver, order):
    errs = []
    hs = [0.04, 0.02, 0.01]
    for h in hs:
        t, y = run_plan(linear(h, solver), "sys.y")
        exact = expm(np.array(A) * t[-1]) @ [1.0, 0.0]
        errs.append(np.max(np.abs(y[-1] - exact)))
    slopes = np.diff(np.log(errs)) / np.diff(np.log(hs))
    assert np.all(np.abs(slopes - order) < 0.25), slopes


def test_variable_step_solver_tight_tolerance():
    d = linear(1e-2, "DOP853")
    d["simulation"].update(rtol=1e-11, atol=1e-13)
    t, y = run_plan(d, "sys.y")
    exact = np.array([expm(np.array(A) * ti) @ [1.0, 0.0] for ti in t])
    assert np.max(np.abs(y - exact)) < 1e-9


def test_sampled_block_matches_difference_equation():
    Ad, Bd = [[0.9, 0.1], [0.0, 0.8]], [[0.0], [1.0]]
    d = {"simulation": {"stop_time": 0.5, "step": 1e-3, "solver": "rk4"},
         "blocks": {"src": {"type": "expression", "params": {"expr": ["sin(7*t)"]}},
                    "dss": {"type": "discrete_state_space",
                            "params": {"A": Ad, "B": Bd, "C": [[1.0, 0.0]], "D": [[0.5]],
                                       "sample_period": 0.01}}},
         "connections": ["src.y -> dss.u"]}
    t, y = run_plan(d, "dss.y")
    # difference equation by hand
    x = np.zeros(2)
    expected = []
    for k in range(51):
        tk = 0.01 * k
        u = np.sin(7 * tk)
        expected.append(x[0] + 0.5 * u)
        x = np.array(Ad) @ x + np.array(Bd)[:, 0] * u
    # output at grid points is held between hits
    for k in range(51):
        i = 10 * k
        assert y[i, 0] == pytest.approx(expected[k], abs=1e-12)
        if k < 50:
            assert np.all(y[i:i + 10, 0] == y[i, 0])


def test_loop_of_gain_one_has_no_unique_solution_and_names_its_ports():
    d = {"simulation": {"stop_time": 1, "step": 0.1},
         "blocks": {"g1": {"type": "gain", "params": {"k": 2.0}},
                    "g2": {"type": "gain", "params": {"k": 0.5}}},
         "connections": ["g1.y -> g2.u", "g2.y -> g1.u"]}
    with pytest.raises(AlgebraicLoopError) as ei:
        run_diagram(load_diagram(d))
    msg = str(ei.value)
    assert "g1.y -> g2.u" in msg and "g2.y -> g1.u" in msg and "no unique solution" in msg
    assert ei.value.cycle[0] == ei.value.cycle[-1] and ei.value.t == 0.0


def test_feedthrough_free_loop_is_ordered_and_correct():
    # x' = -x + u, u = -3 y (gain after the state block): a loop without algebraic coupling.
    d = {"simulation": {"stop_time": 1.0, "step": 1e-3},
         "blocks": {"k": {"type": "gain", "params": {"k": -3.0}},
                    "sys": {"type": "state_space",
                            "params": {"A": [[-1.0]], "B": [[1.0]], "x0": [1.0]}}},
         "connections": ["sys.y -> k.u", "k.y -> sys.u"]}
    blocks, plan = build(load_diagram(d))
    assert [s.name for s in plan.slots] == ["sys", "k"]
    t, y = run_plan(d, "sys.y")
    assert np.max(np.abs(y[:, 0] - np.exp(-4 * t))) < 1e-10


def test_divergence_names_block_state_and_time():
    d = {"simulation": {"stop_time": 10.0, "step": 0.1, "solver": "euler"},
         "blocks": {"sys": {"type": "state_space",
                            "params": {"A": [[30000.0]], "B": [[0.0]], "x0": [1.0]}},
                    "zero": {"type": "constant", "params": {"value": [0.0]}}},
         "connections": ["zero.y -> sys.u"]}
    with pytest.raises(NonFiniteError) as ei:
        run_plan(d, "sys.y")
    assert ei.value.block == "sys" and "x[0]" in ei.value.what
    assert 0 < ei.value.t < 10
