"""The kernel contract (blocks/base.py, blocks/kernels.py): which functions the runners call,
one source of math for a block's methods and its kernels, and the numba forms of the array
operations agreeing with their NumPy forms."""
from __future__ import annotations

import numpy as np
import pytest

from fmuloop.blocks.baseline_controllers import PIDController, pid_controller_output
from fmuloop.blocks.controllers import PDController, pd_controller_output
from fmuloop.blocks.kernelops import (clip_into, copy_into, dot_into, flat_into, inner, sgn,
                                      outer_into, outer_rows_into, sub_scaled_into)
from fmuloop.blocks.kernels import kernel_functions, method_calls
from fmuloop.blocks.nnkernels import PROJ_FULL, PROJ_IDENTITY, PROJ_ROWS, project_rate
from fmuloop.blocks.noise import MeasurementNoise
from fmuloop.blocks.predictors import PredictorIntegral, predictor_integral_output
from fmuloop.blocks.sources import Trajectory
from fmuloop.runner.frontend.expr import time_function

U = {"q": [0.1, -0.2], "dq": [1.0, 2.0], "q_d": [0.3, 0.1], "dq_d": [0.5, -1.0]}


def test_pd_law_through_the_method_and_the_kernel():
    b = PDController(kp=[20, 30], kd=[10, 5])
    y, _ = b.evaluate(0.0, u=U)
    np.testing.assert_allclose(y["u"], [-20 * (0.1 - 0.3) - 10 * (1.0 - 0.5),
                                        -30 * (-0.2 - 0.1) - 5 * (2.0 + 1.0)])
    assert kernel_functions(b, "output") == (pd_controller_output,)
    views = (), tuple(np.array(U[k], float) for k in U), (np.zeros(2),)
    (call,) = method_calls(b, "output", *views)
    assert call[0] is pd_controller_output and call[-2:] == b.kernel_args()   # direct call
    call[0](0.0, *call[1:])
    np.testing.assert_array_equal(call[3][0], y["u"])


class _ScaledPD(PDController, abstract=True):
    """PD with its output doubled in Python: a subclass that changes a runtime method."""

    def output(self, t, x, u, y):
        super().output(t, x, u, y)
        out = y[0]
        out *= 2.0


def test_a_subclass_that_changes_a_method_does_not_inherit_the_kernels():
    """A subclass overriding output of PD: the runners call its Python method (compiled falls
    back), while its own call of PD's output still runs PD's kernel; PID and the predictor
    (on the delay line) declare kernels of their own."""
    b = _ScaledPD(kp=[20, 30], kd=[10, 5])
    assert kernel_functions(b, "output") == ()
    assert kernel_functions(b, "output", own=False) == (pd_controller_output,)
    (call,) = method_calls(b, "output", (), (), ())
    assert call[0].__func__ is _ScaledPD.output
    y, _ = b.evaluate(0.0, u=U)
    np.testing.assert_allclose(y["u"], 2 * PDController(kp=[20, 30], kd=[10, 5]).evaluate(
        0.0, u=U)[0]["u"])
    pid = PIDController(sample_period=1e-3)
    assert kernel_functions(pid, "output") == (pid_controller_output,)
    pid.start(0.0, None)
    y, _ = pid.evaluate(0.0, u=U)          # u_0 = -(Kp + Ki T) e_0 - Kd (dq_0 - dq_d,0)
    e = np.subtract(U["q"], U["q_d"])
    np.testing.assert_allclose(y["u"], -(np.array([750, 90]) + 1e-3 * np.array([650, 100]))
                               * e - np.array([120, 30]) * np.subtract(U["dq"], U["dq_d"]))
    pred = PredictorIntegral(tau_ms=time_function("5"))   # the delay line's, then its own
    assert kernel_functions(pred, "output")[1] is predictor_integral_output
    assert kernel_functions(Trajectory(q=time_function(["sin(t)"])), "output")  # _make_kernels


def test_noise_draws_standard_normal_in_order():
    """One standard_normal() per channel and sample: the numbers of standard_normal(n)."""
    b = MeasurementNoise(n=3, snr_db=20.0, signal_power=1.0, sample_period=1e-3)
    b.start(0.0, np.random.default_rng(5))
    seen = [b.kernel_work[1].copy()]
    for _ in range(3):
        b.update(0.0, (), (np.zeros(3),))
        seen.append(b.kernel_work[1].copy())
    want = 0.1 * np.random.default_rng(5).standard_normal(12).reshape(4, 3)
    np.testing.assert_array_equal(np.array(seen), want)


def test_array_operations_agree_in_numba():
    pytest.importorskip("numba")
    from numba import njit

    import fmuloop.runner.engine.compiled.jit  # noqa: F401  (registers the numba forms)

    @njit
    def run(A, x, v, M, lo, hi, out1, out2, out3, out4, out5):
        dot_into(A, x, out1)
        dot_into(v, M, out2)
        dot_into(M.T.copy(), A, out3)
        copy_into(out4, M)
        clip_into(x, lo, hi, out5)

    rng = np.random.default_rng(1)
    A, M = rng.standard_normal((3, 4)), rng.standard_normal((3, 2))
    x, v = np.array([0.5, np.nan, -3.0, 7.0]), rng.standard_normal(3)
    lo, hi = np.full(4, -1.0), np.array([1.0, 1.0, 1.0, np.inf])
    got = [np.zeros(3), np.zeros(2), np.zeros((2, 4)), np.zeros((3, 2)), np.zeros(4)]
    run(A, x, v, M, lo, hi, *got)
    want = [np.zeros(3), np.zeros(2), np.zeros((2, 4)), np.zeros((3, 2)), np.zeros(4)]
    dot_into(A, x, want[0])
    dot_into(v, M, want[1])
    dot_into(M.T.copy(), A, want[2])
    copy_into(want[3], M)
    clip_into(x, lo, hi, want[4])
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, rtol=1e-14, atol=1e-14)
    assert np.isnan(got[4][1]) and got[4][3] == 7.0 and got[4][2] == -1.0


def test_network_operations_agree_in_numba():
    """inner, sub_scaled_into, outer_into, outer_rows_into, flat_into, sgn and the smooth
    projection in all
    three metrics (identity, row scaling, full matrix), compiled against CPython."""
    pytest.importorskip("numba")
    from numba import njit

    import fmuloop.runner.engine.compiled.jit as jit

    for f in (project_rate, sgn):
        jit.jitable(f)

    @njit
    def run(W, T1, T2, T3, q1, q2, q3, GW, a, b, out, flat, v, rows):
        project_rate(W, T1, q1, GW)
        project_rate(W, T2, q2, GW)
        project_rate(W, T3, q3, GW)
        outer_into(a, b, out)
        outer_rows_into(a, b, G, rows)
        k = flat_into(flat, 1, W)
        sub_scaled_into(out, 0.5, out.copy())
        return inner(W, T1), inner(a, a), k, sgn(v[0]), sgn(v[1]), sgn(v[2])

    rng = np.random.default_rng(2)
    W = rng.standard_normal((3, 2))
    G = np.array([[2.0], [1.0], [3.0]])
    F = np.array([[2.0, 0.5, 0.0], [0.5, 1.0, 0.0], [0.0, 0.0, 3.0]])
    w2 = float(np.sum(W * W))
    bound = 0.8 * np.sqrt(w2)                       # W lies in the boundary layer: f > 0
    eps = 0.3 * bound
    qs = [(1, bound ** 2, eps ** 2 + 2 * eps * bound, mode, g)
          for mode, g in ((PROJ_IDENTITY, np.zeros((1, 1))), (PROJ_ROWS, G), (PROJ_FULL, F))]
    tau = W + 0.1 * rng.standard_normal((3, 2))     # outward: <W, tau> > 0
    a, b, v = rng.standard_normal(3), rng.standard_normal(2), np.array([2.0, -0.0, np.nan])

    def both(fn):
        args = [W, tau.copy(), tau.copy(), tau.copy(), *qs, np.zeros((3, 2)), a, b,
                np.zeros((3, 2)), np.zeros(8), v, np.zeros((3, 2))]
        return args, fn(*args)
    got_args, got = both(run)
    want_args, want = both(run.py_func)
    for g, w in zip(got_args[1:4] + got_args[8:10], want_args[1:4] + want_args[8:10]):
        np.testing.assert_allclose(g, w, rtol=1e-13, atol=1e-14)
    # the row-scaled outer product: the same numbers bit for bit, (a_i b_j) g_i
    np.testing.assert_array_equal(got_args[-1], want_args[-1])
    np.testing.assert_array_equal(want_args[-1], (np.outer(a, b)) * G)
    np.testing.assert_allclose(got[:2], want[:2], rtol=1e-13)
    assert got[2] == want[2] == 7 and got[3:5] == (1.0, 0.0) and np.isnan(got[5])
    # the projection changed the rates, each differently (three metrics)
    assert not np.allclose(want_args[1], tau) and not np.allclose(want_args[1], want_args[2])
    assert not np.allclose(want_args[2], want_args[3])


def test_the_block_library_imports_scipy_special_only_for_a_sigmoid():
    """Importing every block type does not import scipy.special (about 0.15 s of every
    process); the first sigmoid does, and gives scipy's expit exactly."""
    import subprocess
    import sys

    code = ("import sys, numpy as np; import fmuloop.blocks.registry as r; r.all_block_types(); "
            "a = 'scipy.special' in sys.modules; "
            "from fmuloop.blocks.nnkernels import activation_into; "
            "x = np.array([-800.0, -1.5, 0.0, 2.0, 40.0]); o = np.empty(6); "
            "activation_into(0, x, o); from scipy.special import expit; "
            "print(a, 'scipy.special' in sys.modules, bool((o[1:] == expit(x)).all()), o[0])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "True", "True", "1.0"]
