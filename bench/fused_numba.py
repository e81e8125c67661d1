"""Fused numba loops (fixed-step RK4) of the benchmark diagrams: the speed the hardware gives
the same equations, the baseline of bench/bench_backends.py.

* ``pd_robot``: the right-hand side of bench/fused.py (``pd_rhs``: robot (3-43) with static
  friction fs tanh(q'), PD law, q_d = [0.5 sin 2t, 0.5 cos 2t]; diagrams/pd_robot.yaml)
  compiled by numba, classical RK4 in one loop over one state vector, the state stored per
  step. It shares no code with the blocks (an independent check of their equations as well).
* ``ch3``: Figure 3-2 (robot, DNN identifier, integrated RISE + DNN controller), the
  right-hand side of fused.py's ``ch3`` written out in loops for numba (fused.py's is a NumPy
  closure numba cannot compile), same state layout and equations.
* ``ch4``: diagrams/ch4_observer.yaml (section 4.6): robot with static friction under the PD
  law on the noisy, backward-differenced position, and the four velocity estimators (central
  difference, Xian [1], high-gain [2], the DNN observer with its dynamic filter) written out
  as scalar loops over one state vector (none of the blocks' kernels called). RK4 for the
  continuous states; the sampled blocks (noise, backward and central difference, at the step)
  are evaluated at each grid point and held over the step, the order of the engine (outputs,
  log, then the updates). The gains, the DNN's initial weights and the noise generator come
  from the diagram's own blocks (``ch4_setup``); the logged signals agree with the engine's to
  ~1e-13 over the 10 s run (tests/bench/test_fused_ch4.py checks 1 s to 1e-8).
"""
from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
from numba import njit

_spec = importlib.util.spec_from_file_location("fused", Path(__file__).with_name("fused.py"))
fused = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fused)

_pd_rhs = njit(error_model="numpy")(fused.pd_rhs)


@njit(error_model="numpy")
def _pd_loop(n, h, kp, kd, fs1, fs2, log):
    s = np.zeros(4)
    k1, k2, k3, k4, tmp = np.empty(4), np.empty(4), np.empty(4), np.empty(4), np.empty(4)
    log[0] = s
    for i in range(n):
        t = i * h
        _pd_rhs(t, s, k1, kp, kd, fs1, fs2)
        for j in range(4):
            tmp[j] = s[j] + 0.5 * h * k1[j]
        _pd_rhs(t + 0.5 * h, tmp, k2, kp, kd, fs1, fs2)
        for j in range(4):
            tmp[j] = s[j] + 0.5 * h * k2[j]
        _pd_rhs(t + 0.5 * h, tmp, k3, kp, kd, fs1, fs2)
        for j in range(4):
            tmp[j] = s[j] + h * k3[j]
        _pd_rhs(t + h, tmp, k4, kp, kd, fs1, fs2)
        for j in range(4):
            s[j] += h / 6.0 * (k1[j] + 2.0 * (k2[j] + k3[j]) + k4[j])
        log[i + 1] = s
    return log


def pd_robot(stop_time: float = 10.0, h: float = 1e-3, kp: float = 20.0, kd: float = 10.0,
             fs=(8.45, 2.35)) -> np.ndarray:
    """Rows [q(2), q'(2)] per step (RK4, step h)."""
    n = int(round(stop_time / h))
    return _pd_loop(n, h, kp, kd, fs[0], fs[1], np.empty((n + 1, 4)))


# --------------------------------------------------------------------------- ch3
P1, P2, P3 = fused.P1, fused.P2, fused.P3
FD1, FD2 = fused.FD


@njit(error_model="numpy")
def _desired(t):
    """q_d (both joints), q_d', q_d'' of fused.ch3_desired."""
    e = math.exp(-0.01 * t ** 3)
    g, g1, g2 = 1.0 - e, 0.03 * t * t * e, (0.06 * t - 0.0009 * t ** 4) * e
    s, c = math.sin(2 * t), math.cos(2 * t)
    return 0.52 * s * g, 0.52 * (2 * c * g + s * g1), 0.52 * (-4 * s * g + 4 * c * g1 + s * g2)


@njit(error_model="numpy")
def _sgn(v):
    """sign(v), 0 at 0."""
    return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)


@njit(error_model="numpy")
def _sigmoid(x):
    """1 / (1 + exp(-x))."""
    return 1.0 / (1.0 + math.exp(-x))


@njit(error_model="numpy")
def ch3_rhs(t, s, ds, L, prm, sig, sig_d, xd, out):
    """The Figure 3-2 closed loop of bench/fused.py ``ch3`` written out for numba (the same
    state layout s = [q, q', xhat, W (row major), V (row major), nu], equations and
    choices; it agrees with fused.ch3 to 1e-13)."""
    a11, a12, a21, a22, b0, b1, b2, b3, k_id, gw, gv, k1g, k2g, al1, al2, ar1, ar2, beta1 = prm
    iW = 8
    iV = iW + 2 * (L + 1)
    iN = iV + 4 * L
    q1, q2, dq1, dq2 = s[0], s[1], s[2], s[3]
    nu1, nu2 = s[iN], s[iN + 1]
    qd, dqd, ddqd = _desired(t)
    xd[0] = qd
    xd[1] = qd
    xd[2] = dqd
    xd[3] = dqd
    sig_d[0] = 1.0
    for j in range(L):
        a = 0.0
        for i in range(4):
            a += xd[i] * s[iV + i * L + j]
        sig_d[1 + j] = _sigmoid(a)
    nn1 = 0.0
    nn2 = 0.0
    for j in range(L + 1):
        nn1 += sig_d[j] * s[iW + 2 * j]
        nn2 += sig_d[j] * s[iW + 2 * j + 1]
    s2, c2 = math.sin(q2), math.cos(q2)
    m11, m12, m22 = P1 + 2 * P3 * c2, P2 + P3 * c2, P2
    e11, e12 = q1 - qd, q2 - qd
    e21, e22 = dq1 - dqd + al1 * e11, dq2 - dqd + al2 * e12
    mu1 = k1g * e21 + nu1
    mu2 = k2g * e22 + nu2
    ff1 = ddqd - a11 * qd - a21 * dqd
    ff2 = ddqd - a12 * qd - a22 * dqd
    v1, v2 = ff1 - nn1 - mu1, ff2 - nn2 - mu2
    u1, u2 = m11 * v1 + m12 * v2, m12 * v1 + m22 * v2
    out[0], out[1] = u1, u2
    out[2], out[3] = -(m11 * nn1 + m12 * nn2), -(m12 * nn1 + m22 * nn2)
    ds[iN] = k1g * ar1 * e21 + beta1 * _sgn(e21)
    ds[iN + 1] = k2g * ar2 * e22 + beta1 * _sgn(e22)
    r1 = u1 + P3 * s2 * dq2 * dq1 + P3 * s2 * (dq1 + dq2) * dq2 - FD1 * dq1
    r2 = u2 - P3 * s2 * dq1 * dq1 - FD2 * dq2
    det = m11 * m22 - m12 * m12
    ds[0], ds[1] = dq1, dq2
    ds[2] = (m22 * r1 - m12 * r2) / det
    ds[3] = (m11 * r2 - m12 * r1) / det
    mu_1 = (m22 * u1 - m12 * u2) / det
    mu_2 = (m11 * u2 - m12 * u1) / det
    # identifier
    sig[0] = 1.0
    for j in range(L):
        a = 0.0
        for i in range(4):
            a += s[4 + i] * s[iV + i * L + j]
        sig[1 + j] = _sigmoid(a)
    f1 = 0.0
    f2 = 0.0
    for j in range(L + 1):
        f1 += sig[j] * s[iW + 2 * j]
        f2 += sig[j] * s[iW + 2 * j + 1]
    bb = (b0, b1, b2, b3)
    for i in range(4):
        xt = s[i] - s[4 + i]
        ds[4 + i] = _sgn(xt) * bb[i] + k_id * xt
    ds[4] += s[6]
    ds[5] += s[7]
    ds[6] += a11 * s[4] + a21 * s[6] + f1 + mu_1
    ds[7] += a12 * s[5] + a22 * s[7] + f2 + mu_2
    et1, et2 = s[2] - s[6], s[3] - s[7]
    for j in range(L + 1):
        ds[iW + 2 * j] = sig[j] * (gw * et1)
        ds[iW + 2 * j + 1] = sig[j] * (gw * et2)
    for j in range(L):
        wt = s[iW + 2 * (j + 1)] * et1 + et2 * s[iW + 2 * (j + 1) + 1]
        sd = sig_d[1 + j]
        d = wt * sd * (1.0 - sd)
        for i in range(4):
            ds[iV + i * L + j] = xd[i] * (gv * d)


@njit(error_model="numpy")
def _loop(n, h, L, prm, s, X):
    """Classical RK4 over one state vector, the logged columns stored per step."""
    ns = s.shape[0]
    k1, k2, k3, k4, tmp = np.empty(ns), np.empty(ns), np.empty(ns), np.empty(ns), np.empty(ns)
    sig, sig_d, xd, out = np.empty(L + 1), np.empty(L + 1), np.empty(4), np.empty(4)
    for i in range(n + 1):
        t = i * h
        ch3_rhs(t, s, k1, L, prm, sig, sig_d, xd, out)
        for j in range(8):
            X[i, j] = s[j]
        X[i, 8], X[i, 9] = s[ns - 2], s[ns - 1]
        X[i, 10], X[i, 11] = out[0], out[1]
        if i == n:
            break
        for j in range(ns):
            tmp[j] = s[j] + 0.5 * h * k1[j]
        ch3_rhs(t + 0.5 * h, tmp, k2, L, prm, sig, sig_d, xd, out)
        for j in range(ns):
            tmp[j] = s[j] + 0.5 * h * k2[j]
        ch3_rhs(t + 0.5 * h, tmp, k3, L, prm, sig, sig_d, xd, out)
        for j in range(ns):
            tmp[j] = s[j] + h * k3[j]
        ch3_rhs(t + h, tmp, k4, L, prm, sig, sig_d, xd, out)
        for j in range(ns):
            s[j] += h / 6.0 * (k1[j] + 2.0 * (k2[j] + k3[j]) + k4[j])
    return X


def ch3(stop_time: float = 8.0, h: float = 1e-3, L: int = 15, seed: int = 1, q0=(-0.3, 0.2),
        W0=None, V0=None) -> np.ndarray:
    """Rows [q, q', xhat, nu, u] per step (RK4, step h) of the section 3.5 gains."""
    rng = np.random.default_rng(seed)
    W0 = rng.uniform(-0.1, 0.1, (L + 1, 2)) if W0 is None else W0
    V0 = rng.uniform(-0.1, 0.1, (4, L)) if V0 is None else V0
    k1g, k2g, al1, al2 = 10.0, 15.0, 10.0, 35.0
    prm = (-1.0, -1.0, -2.0, -2.0, 1.0, 1.0, 30.0, 35.0, 0.0, 1.0, 1.0, k1g, k2g, al1, al2,
           25.0, 5.0, 25.0)
    nW, nV = 2 * (L + 1), 4 * L
    s = np.zeros(8 + nW + nV + 2)
    s[0], s[1] = q0
    s[8:8 + nW] = np.asarray(W0, float).ravel()
    s[8 + nW:8 + nW + nV] = np.asarray(V0, float).ravel()
    qd0, dqd0, _ = _desired.py_func(0.0)
    s[-2] = -k1g * (0.0 - dqd0 + al1 * (q0[0] - qd0))
    s[-1] = -k2g * (0.0 - dqd0 + al2 * (q0[1] - qd0))
    n = int(round(stop_time / h))
    return _loop(n, h, L, prm, s, np.empty((n + 1, 12)))


# --------------------------------------------------------------------------- ch4
_spec4 = importlib.util.spec_from_file_location("fused_numba_ch4",
                                                Path(__file__).with_name("fused_numba_ch4.py"))
fused_ch4 = importlib.util.module_from_spec(_spec4)
_spec4.loader.exec_module(fused_ch4)
ch4, ch4_setup, CH4_LOG = fused_ch4.ch4, fused_ch4.ch4_setup, fused_ch4.CH4_LOG
