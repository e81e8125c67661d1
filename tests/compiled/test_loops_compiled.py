"""Algebraic loops solved inside the compiled step: the same values as the interpreted master
(a linear loop to rounding, a nonlinear one within the loop tolerance, a loop closed through a
state_space block's D in every stage), math_function's kernels, and the same one-line failure
with the rows before kept."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from fmuloop.errors import AlgebraicLoopError
from fmuloop.runner.app.api import load_diagram, run_diagram

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "known_answer"))
from test_algebraic_loops import sum_gain, tanh_loop  # noqa: E402

STAGES = {"simulation": {"stop_time": 0.5, "step": 1e-3},
          "blocks": {"r": {"type": "sine"},
                     "e": {"type": "sum", "params": {"signs": "+-"}},
                     "p": {"type": "state_space",
                           "params": {"A": [[-1.0, 0.5], [0.0, -2.0]], "B": [[1.0], [1.0]],
                                      "C": [[1.0, 1.0]], "D": [[2.0]], "x0": [0.5, -0.1]}},
                     "f": {"type": "math_function", "params": {"f": "atan"}}},
          "connections": ["r.y -> e.in1", "e.y -> p.u", "p.y -> f.u", "f.y -> e.in2"],
          "log": ["p.y", "e.y", "f.y"]}


def both(d: dict):
    runs = []
    for backend in ("interpreted", "compiled"):
        d["simulation"]["backend"] = backend
        res = run_diagram(load_diagram(d))
        assert res.backend["backend"] == backend, res.backend
        runs.append(res)
    return runs


@pytest.mark.parametrize("d,tol", [(sum_gain(4.0), 0.0), (tanh_loop(), 1e-9),
                                   (STAGES, 1e-9)])
def test_loop_in_compiled_code_equals_the_interpreted_solve(d, tol):
    a, c = both(d)
    for k in a.signals:
        assert np.max(np.abs(a.signals[k] - c.signals[k])) <= tol, k
    (ia,), (ic,) = a.solve["algebraic_loops"], c.solve["algebraic_loops"]
    assert ic["solves"] == ia["solves"] and ic["jacobian"] == ia["jacobian"]
    assert ic["max_final_residual"] <= 1e-10


def test_loop_failure_in_compiled_code_is_the_interpreted_message(tmp_path):
    d = {"simulation": {"stop_time": 1, "step": 0.01, "backend": "compiled"},
         "blocks": {"u": {"type": "expression", "params": {"expr": ["1 - 3*t"]}},
                    "s": {"type": "sum", "params": {"signs": "+-"}},
                    "p": {"type": "product"}},
         "connections": ["u.y -> s.in1", "s.y -> p.in1", "s.y -> p.in2", "p.y -> s.in2"],
         "log": ["s.y"]}
    with pytest.raises(AlgebraicLoopError, match=r"algebraic loop 1 \(s.y -> p.in1 -> p.y -> "
                                                 r"s.in2 -> s.y\) did not converge in 50 "
                                                 r"iterations at t = 0.42 s") as ei:
        run_diagram(load_diagram(d), tmp_path / "out", plots=False)
    t = np.genfromtxt(tmp_path / "out" / "signals.csv", delimiter=",", names=True)["t"]
    assert t[-1] == pytest.approx(0.41) and ei.value.t == pytest.approx(0.42)
