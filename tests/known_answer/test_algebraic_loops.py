"""Algebraic loops solved at every evaluation point, against closed forms and scipy."""
from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from fmuloop.errors import AlgebraicLoopError, DiagramError
from fmuloop.runner.app.api import build, load_diagram, run_diagram

U = "0.5 + 2*sin(3*t)"


def sum_gain(k, extra: dict | None = None, stop: float = 1.0) -> dict:
    """u -> s = u - k s (a sum with a gain in its feedback path)."""
    return {"simulation": {"stop_time": stop, "step": 0.01, **(extra or {})},
            "blocks": {"u": {"type": "expression", "params": {"expr": [U]}},
                       "s": {"type": "sum", "params": {"signs": "+-"}},
                       "k": {"type": "gain", "params": {"k": k}}},
            "connections": ["u.y -> s.in1", "s.y -> k.u", "k.y -> s.in2"],
            "log": ["s.y", "u.y"]}


@pytest.mark.parametrize("k", [4.0, -0.5, 0.1, 1e3])
def test_sum_gain_loop_is_u_over_one_plus_k(k):
    res = run_diagram(load_diagram(sum_gain(k)))
    u, s = res.signals["u.y"][:, 0], res.signals["s.y"][:, 0]
    assert np.max(np.abs(s - u / (1.0 + k))) <= 1e-10 * max(1.0, np.abs(u).max())
    (info,) = res.solve["algebraic_loops"]
    assert info["jacobian"] == "exact (linear blocks)" and info["tear"] == ["s.y"]
    assert info["max_iterations_per_solve"] <= 2 and info["max_final_residual"] <= 1e-10


def test_sum_gain_loop_with_a_matrix_gain_and_a_named_tear():
    K = [[2.0, -1.0], [0.5, 3.0]]
    d = sum_gain(K, {"algebraic_loops": {"tear": ["k.y"]}})
    d["blocks"]["u"]["params"]["expr"] = [U, "cos(t)"]
    d["blocks"]["s"]["params"]["n"] = 2
    res = run_diagram(load_diagram(d))
    u, s = res.signals["u.y"], res.signals["s.y"]
    want = np.linalg.solve(np.eye(2) + np.array(K), u.T).T
    assert np.max(np.abs(s - want)) < 1e-12
    assert res.solve["algebraic_loops"][0]["tear"] == ["k.y"]


def tanh_loop(stop: float = 2.0, tear=None) -> dict:
    """y = u - tanh(y): a sum and a tanh in its feedback path."""
    sim = {"stop_time": stop, "step": 0.01}
    if tear:
        sim["algebraic_loops"] = {"tear": tear}
    return {"simulation": sim,
            "blocks": {"u": {"type": "expression", "params": {"expr": ["3*sin(2*t)"]}},
                       "s": {"type": "sum", "params": {"signs": "+-"}},
                       "f": {"type": "math_function", "params": {"f": "tanh"}}},
            "connections": ["u.y -> s.in1", "s.y -> f.u", "f.y -> s.in2"],
            "log": ["s.y", "u.y", "f.y"]}


@pytest.mark.parametrize("tear", [None, ["f.y"]])
def test_nonlinear_loop_matches_scipy_root(tear):
    res = run_diagram(load_diagram(tanh_loop(tear=tear)))
    u, y = res.signals["u.y"][:, 0], res.signals["s.y"][:, 0]
    ref = np.array([brentq(lambda v: v + np.tanh(v) - ui, -10, 10, xtol=1e-15) for ui in u])
    assert np.max(np.abs(y - ref)) < 1e-10
    np.testing.assert_allclose(res.signals["f.y"][:, 0], np.tanh(y), atol=1e-15)
    (info,) = res.solve["algebraic_loops"]
    assert info["jacobian"] == "finite differences"
    assert info["tear"] == (tear or ["s.y"]) and info["max_iterations_per_solve"] <= 6


def test_loop_inside_the_solver_stages_matches_expm():
    """x' = -x + v, y = x + 2 v, v = r - 3 y: the state_space block's D closes a loop with the
    gain; solved in every RK4 stage, x' = -x + (r - 3x) / 7 (r = 1) in closed form."""
    d = {"simulation": {"stop_time": 2.0, "step": 1e-3},
         "blocks": {"r": {"type": "constant", "params": {"value": [1.0]}},
                    "e": {"type": "sum", "params": {"signs": "+-"}},
                    "p": {"type": "state_space",
                          "params": {"A": [[-1.0]], "B": [[1.0]], "C": [[1.0]],
                                     "D": [[2.0]], "x0": [0.5]}},
                    "g": {"type": "gain", "params": {"k": 3.0}}},
         "connections": ["r.y -> e.in1", "e.y -> p.u", "p.y -> g.u", "g.y -> e.in2"],
         "log": ["p.y", "e.y"]}
    res = run_diagram(load_diagram(d))
    a, b, h = -1.0 - 3.0 / 7.0, 1.0 / 7.0, 1e-3
    exact = np.exp(a * res.t) * 0.5 + b / a * (np.exp(a * res.t) - 1.0)
    f = lambda x: a * x + b                                      # noqa: E731
    x = [0.5]                          # RK4 on the reduced ODE: what the stages must compute
    for _ in range(len(res.t) - 1):
        k1 = f(x[-1])
        k2 = f(x[-1] + h / 2 * k1)
        k3 = f(x[-1] + h / 2 * k2)
        k4 = f(x[-1] + h * k3)
        x.append(x[-1] + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4))
    x = np.array(x)
    v = (1.0 - 3.0 * x) / 7.0
    assert np.max(np.abs(res.signals["e.y"][:, 0] - v)) < 1e-14
    assert np.max(np.abs(res.signals["p.y"][:, 0] - (x + 2 * v))) < 1e-14
    assert np.max(np.abs(x - exact)) < 1e-10                      # RK4's own error, ~h^4


def quadratic_loop() -> str:
    """y = u - y^2 with u = 1 - 3t: real roots while 1 + 4u >= 0, none after t = 5/12."""
    return textwrap.dedent("""\
        simulation: {stop_time: 1, step: 0.01}
        blocks:
          u: {type: expression, params: {expr: ["1 - 3*t"]}}
          s: {type: sum, params: {signs: "+-"}}
          p: {type: product}
        connections: [u.y -> s.in1, s.y -> p.in1, s.y -> p.in2, p.y -> s.in2]
        log: [s.y, u.y]
        """)


def test_loop_without_a_solution_fails_with_one_line_and_keeps_the_rows(tmp_path):
    f = tmp_path / "quad.yaml"
    f.write_text(quadratic_loop())
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "fmuloop.runner", "run", str(f), "--out",
                        str(out), "--no-plots"], capture_output=True, text=True)
    assert p.returncode == 1 and "Traceback" not in p.stderr
    assert p.stderr.count("\n") == 1, p.stderr
    assert "algebraic loop 1 (s.y -> p.in" in p.stderr and "did not converge" in p.stderr
    t_fail = float(p.stderr.split("at t = ")[1].split(" s")[0])
    assert 5 / 12 < t_fail <= 5 / 12 + 0.01
    rows = np.genfromtxt(out / "signals.csv", delimiter=",", names=True)
    assert rows["t"][-1] == pytest.approx(t_fail - 0.01)
    root = (-1.0 + np.sqrt(1.0 + 4.0 * rows["uy0"])) / 2.0        # the branch from y(0) > 0
    assert np.max(np.abs(rows["sy0"] - root)) < 1e-7             # the CSV's digits
    assert "failed: algebraic loop 1" in (out / "run.json").read_text()


def test_singular_linear_loop_has_no_unique_solution():
    with pytest.raises(AlgebraicLoopError, match=r"no unique solution at t = 0 s.*loop gain "
                                                 r"is 1") as ei:
        run_diagram(load_diagram(sum_gain(-1.0)))
    assert ei.value.cycle[0] == "s.y" and ei.value.t == 0.0


def test_tear_on_no_loop_is_refused_at_its_line(tmp_path):
    f = tmp_path / "d.yaml"
    f.write_text(quadratic_loop().replace("step: 0.01}", "step: 0.01, algebraic_loops: "
                                                         "{tear: [u.y]}}"))
    with pytest.raises(DiagramError, match=r"d.yaml:1: .*tear variable u.y is on no algebraic "
                                           r"loop; ports on loops: s.y, p.y"):
        build(load_diagram(f))


def test_validate_prints_each_loop_and_its_tears(tmp_path):
    f = tmp_path / "d.yaml"
    f.write_text(quadratic_loop())
    p = subprocess.run([sys.executable, "-m", "fmuloop.runner", "validate", str(f)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "evaluation order: u -> [loop 1: s -> p]" in p.stdout or \
        "evaluation order: u -> [loop 1: p -> s]" in p.stdout, p.stdout
    assert "algebraic loop 1: s.y -> p.in" in p.stdout and "tear: s.y (1 element)" in p.stdout


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-2.0, 2.0), min_size=1, max_size=5), st.integers(0, 4))
def test_random_rings_of_gains_are_solved(gains, tear):
    """s = c + g_n ... g_1 s around a ring of gains (any one of them named as the tear):
    s = c / (1 - prod(g))."""
    assume(abs(1.0 - np.prod(gains)) > 0.05)
    n = len(gains)
    blocks = {"c": {"type": "constant", "params": {"value": [1.5]}},
              "s": {"type": "sum", "params": {"signs": "++"}}}
    conns = ["c.y -> s.in1", "s.y -> g0.u", f"g{n - 1}.y -> s.in2"]
    for i, g in enumerate(gains):
        blocks[f"g{i}"] = {"type": "gain", "params": {"k": g}}
        if i:
            conns.append(f"g{i - 1}.y -> g{i}.u")
    d = {"simulation": {"stop_time": 0.02, "step": 0.01,
                        "algebraic_loops": {"tear": [f"g{tear % n}.y"]}},
         "blocks": blocks, "connections": conns, "log": ["s.y"]}
    res = run_diagram(load_diagram(d))
    np.testing.assert_allclose(res.signals["s.y"][:, 0], 1.5 / (1.0 - np.prod(gains)),
                               rtol=1e-12)
    assert res.solve["algebraic_loops"][0]["tear"] == [f"g{tear % n}.y"]
