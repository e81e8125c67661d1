"""The per-port schedule: loops through outputs without feedthrough run, and equal a hand
computation; true feedthrough cycles are still reported with their ports."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from fmuloop.runner.app.api import build, load_diagram, run_diagram

K_, A_ = 2.0, 1.0          # filter k, alpha
KA = K_ + A_               # k + alpha


def filter_rhs(c):
    """(4-7), (4-8) with xtilde = c * xtilde_f: the linear system in (p, xf)."""
    return np.array([[-(KA + A_), -1.0 + (KA * KA + 1.0) * c],
                     [1.0, -A_ - KA * c]])


def test_filter_gain_loop_runs_and_equals_hand_computation():
    # the issue's example: f.xtilde_f -> g.u, g.y -> f.xtilde (xtilde_f has no feedthrough)
    c = -0.5
    d = {"simulation": {"stop_time": 2.0, "step": 1e-3},
         "blocks": {"f": {"type": "dynamic_filter",
                          "params": {"n": 1, "k": K_, "alpha": A_, "xtilde0": 1.0}},
                    "g": {"type": "gain", "params": {"k": c}}},
         "connections": ["f.xtilde_f -> g.u", "g.y -> f.xtilde"],
         "log": ["f.eta", "f.xtilde_f", "g.y"]}
    blocks, plan = build(load_diagram(d))
    assert [s.name for s in plan.visits] == ["f", "g", "f"]
    r = run_diagram(load_diagram(d))
    A = filter_rhs(c)
    x0 = np.array([KA * 1.0, 0.0])
    X = np.array([expm(A * t) @ x0 for t in r.t])
    eta = X[:, 0] - KA * c * X[:, 1]                                  # (4-6)
    assert np.max(np.abs(r.signals["f.xtilde_f"][:, 0] - X[:, 1])) < 1e-9
    assert np.max(np.abs(r.signals["f.eta"][:, 0] - eta)) < 1e-9
    assert np.max(np.abs(r.signals["g.y"][:, 0] - c * X[:, 1])) < 1e-12


def test_two_filters_cross_coupled_through_state_outputs():
    # f1.xtilde_f -> f2.xtilde and f2.xtilde_f -> f1.xtilde: a block-level schedule sees a loop
    d = {"simulation": {"stop_time": 1.5, "step": 1e-3},
         "blocks": {"f1": {"type": "dynamic_filter",
                           "params": {"n": 1, "k": K_, "alpha": A_, "xtilde0": 1.0}},
                    "f2": {"type": "dynamic_filter",
                           "params": {"n": 1, "k": K_, "alpha": A_, "xtilde0": 0.0}}},
         "connections": ["f1.xtilde_f -> f2.xtilde", "f2.xtilde_f -> f1.xtilde"],
         "log": ["f1.eta", "f2.eta", "f1.xtilde_f", "f2.xtilde_f"]}
    r = run_diagram(load_diagram(d))
    # states (p1, xf1, p2, xf2); xtilde1 = xf2, xtilde2 = xf1
    a, b = -(KA + A_), KA * KA + 1.0
    A = np.array([[a, -1.0, 0.0, b], [1.0, -A_, 0.0, -KA],
                  [0.0, b, a, -1.0], [0.0, -KA, 1.0, -A_]])
    x0 = np.array([KA, 0.0, 0.0, 0.0])
    X = np.array([expm(A * t) @ x0 for t in r.t])
    assert np.max(np.abs(r.signals["f1.eta"][:, 0] - (X[:, 0] - KA * X[:, 3]))) < 1e-9
    assert np.max(np.abs(r.signals["f2.eta"][:, 0] - (X[:, 2] - KA * X[:, 1]))) < 1e-9


def test_partial_visit_then_complete_visit_in_a_longer_chain():
    # g1 reads f.xtilde_f, g2 reads g1, f.xtilde reads g2, and s sums f.eta (feedthrough): f
    # must be visited before g1 (for xtilde_f) and after g2 (for eta), s after the last visit
    d = {"simulation": {"stop_time": 0.5, "step": 1e-3},
         "blocks": {"s": {"type": "gain", "params": {"k": 1.0}},
                    "f": {"type": "dynamic_filter",
                          "params": {"n": 1, "k": K_, "alpha": A_, "xtilde0": 1.0}},
                    "g1": {"type": "gain", "params": {"k": -1.0}},
                    "g2": {"type": "gain", "params": {"k": 0.5}}},
         "connections": ["f.xtilde_f -> g1.u", "g1.y -> g2.u", "g2.y -> f.xtilde",
                         "f.eta -> s.u"],
         "log": ["f.eta", "s.y"]}
    blocks, plan = build(load_diagram(d))
    names = [s.name for s in plan.visits]
    assert names.count("f") == 2 and names.index("f") < names.index("g1")
    assert names.index("g2") < len(names) - 1 - names[::-1].index("f") < names.index("s")
    r = run_diagram(load_diagram(d))
    assert np.array_equal(r.signals["f.eta"], r.signals["s.y"])
    A = filter_rhs(-0.5)
    X = np.array([expm(A * t) @ np.array([KA, 0.0]) for t in r.t])
    assert np.max(np.abs(r.signals["s.y"][:, 0] - (X[:, 0] + 0.5 * KA * X[:, 1]))) < 1e-9


@pytest.mark.parametrize("conns, must", [
    (["f.eta -> g.u", "g.y -> f.xtilde"], ["f.eta -> g.u", "g.y -> f.xtilde"]),
    (["f.eta -> g1.u", "g1.y -> g2.u", "g2.y -> f.xtilde", "f.xtilde_f -> h.u"],
     ["f.eta -> g1.u", "g1.y -> g2.u", "g2.y -> f.xtilde"]),
])
def test_true_feedthrough_cycle_is_the_algebraic_loop(conns, must):
    blocks = {"f": {"type": "dynamic_filter", "params": {"n": 1}},
              "g": {"type": "gain", "params": {"k": 1.0}},
              "g1": {"type": "gain", "params": {"k": 1.0}},
              "g2": {"type": "gain", "params": {"k": 1.0}},
              "h": {"type": "gain", "params": {"k": 1.0}}}
    used = {c.split(".")[0] for w in conns for c in w.split(" -> ")}
    d = {"simulation": {"stop_time": 1.0, "step": 0.1},
         "blocks": {k: v for k, v in blocks.items() if k in used}, "connections": conns}
    blocks, plan = build(load_diagram(d))
    (lp,) = plan.loops
    msg, cyc = lp.describe(), lp.cycle
    assert cyc[0] == cyc[-1]
    for m in must:
        assert m in msg
    assert "xtilde_f" not in msg and ("f", "xtilde_f") not in lp.ports
