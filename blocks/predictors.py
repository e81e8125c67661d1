"""The predictor integral e_z of Chapter 6: the control input integrated over the last tau(t)
seconds, from the input history a delay line keeps (6-7)."""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from fmuloop.timefunc import TimeFunction

from .base import Kernels, Port
from .delays import DelayLine, delay_line_accept, delay_line_output, regrow_ring
from .kernelops import copy_into


# ------------------------------------------------------------------ kernels (see blocks.base)
class PredictorWork(NamedTuple):
    """The delay line's work (``DelayLineWork``'s fields first: its kernels read them), the
    running integral C at the grid points (rows as the history's) and a scratch row."""
    hist: Any
    count: Any
    tau_ms: Any
    cum: Any
    scratch: Any


def predictor_past(t, tau, out, p, w):
    """Fill ``out`` with ez_past(t) = C(t_last) - C(t - tau) + w u(t_last); return the weight
    w = (t - t_last) / 2 of u(t). p: ``DelayLineParams``; w: ``PredictorWork``."""
    t0, h = p.t0, p.h
    hist, count, cum, ca = w.hist, w.count, w.cum, w.scratch
    last = count[0] - 1
    n = out.shape[0]
    if last < 0:                                 # t = t0, nothing stored yet
        out.fill(0.0)
        return 0.0
    cap = hist.shape[0]
    wt = 0.5 * (t - (t0 + last * h))
    if wt < 0.0:
        wt = 0.0
    s = (t - tau - t0) / h                       # the lower limit in grid steps
    r = round(s)
    if abs(s - r) < 1e-9:
        s = float(r)
    if s <= 0.0:
        ca.fill(0.0)
    else:
        k = int(s)
        f = s - k
        a = hist[k % cap]
        copy_into(ca, cum[k % cap])
        if f > 1e-12:                            # + h (f u_k + f^2/2 (u_k+1 - u_k))
            b = hist[(k + 1) % cap]
            for i in range(n):
                out[i] = ((b[i] - a[i]) * (0.5 * f) + a[i]) * (f * h)
                ca[i] += out[i]
    cl, ul = cum[last % cap], hist[last % cap]
    for i in range(n):
        out[i] = cl[i] - ca[i]
    if wt > 0.0:
        for i in range(n):
            ca[i] = wt * ul[i]
            out[i] += ca[i]
    return wt


def predictor_integral_output(t, x, u, y, p, w):
    """u_tau and tau (``delay_line_output``), ez_past and ez_weight (6-7)."""
    status = delay_line_output(t, x, u, y, p, w)
    if status != 0:
        return status
    y[3][0] = predictor_past(t, 1e-3 * w.tau_ms[0], y[2], p, w)
    return 0


def predictor_integral_accept(t, x, u, p, w):
    """Store u(t) (``delay_line_accept``) and the running trapezoidal integral C(t)."""
    k = w.count[0]
    status = delay_line_accept(t, x, u, p, w)
    if status != 0:
        return status
    hist, cum = w.hist, w.cum
    cap = hist.shape[0]
    c = cum[k % cap]
    if k == 0:
        c.fill(0.0)
        return 0
    q = (k - 1) % cap
    hp, hk, cp = hist[q], hist[k % cap], cum[q]
    half = 0.5 * p.h
    for i in range(c.shape[0]):
        c[i] = (hp[i] + hk[i]) * half + cp[i]
    return 0


class PredictorIntegral(DelayLine):
    """Predictor integral e_z(t) = int_{t - tau(t)}^{t} u(theta) d theta and the delayed input.

    Equations
    ---------
    (6-7) e_z(t) = int_{t-tau(t)}^t u(theta) d theta, with the history of u at the grid points
    t_k = t0 + k h (k <= last stored) and the current u(t) (supplied by the controller):

        e_z(t) = ez_past(t) + ez_weight(t) u(t),
        ez_past = C(t_last) - C(t - tau) + ((t - t_last) / 2) u(t_last),
        ez_weight = (t - t_last) / 2,

    where C(s) = int_{t0}^{s} of the piecewise-linear interpolant of the history (zero for
    s <= t0: inputs before the start are zero), kept as a running trapezoidal sum at the grid
    points and evaluated in closed form between them, and the last segment [t_last, t] is a
    trapezoid through u(t_last) and u(t). u_tau(t) = u(t - tau(t)) as ``delay_line`` (the
    delayed input the observer (6-10) uses).

    Ports
    -----
    u : (n,) N m, the control input (stored at the grid points; no feedthrough).
    u_tau : (n,) N m, u(t - tau(t)).  tau : (1,) ms, the controller's delay tau(t).
    ez_past : (n,) N m s, the part of e_z known before u(t).
    ez_weight : (1,) s, the weight of u(t) in e_z(t); the controller (6-22) outputs e_z.

    States
    ------
    none; the history of u and its running integral at the grid points are held (``accept``).

    Parameters
    ----------
    n : int >= 1, width.
    tau_ms : time expression, the controller's delay tau(t) in ms.
    max_rate : float in (0, 1), bound on |tau'| (Assumption 6.2: 1/3).
    max_ms : float > 0, ms, the bound phi_1 of Assumption 6.2.

    Choices
    -------
    * A delay line of its own, with its own ``tau_ms``: the controller's delay (6-7) is set
      apart from the plant's (``delay_line`` before the plant), so the mismatched delays of
      Table 6-2 are one ``--set`` away. Bounds are checked before the run as for
      ``delay_line``.
    * No algebraic loop: e_z(t) contains u(t) itself. The block hands the controller
      ``ez_past`` and ``ez_weight`` (no feedthrough) and the controller solves (6-22) for u in
      closed form and outputs e_z = ez_past + ez_weight u; the discretisation is exact for
      piecewise-linear u and second order in the step otherwise (tested against the exact
      integral of a polynomial u). No output reads u(t), so the block is evaluated once per
      stage.
    * Inside a solver step the history ends at the step's start t_n (``t_last``); at the grid
      pass at t_n it ends at t_(n-1), so the two evaluations at t_n agree.
    """

    in_ports = {"u": Port("n", "N*m")}
    out_ports = {"u_tau": Port("n", "N*m"), "tau": Port(1, "ms"),
                 "ez_past": Port("n", "N*m*s"), "ez_weight": Port(1, "s")}
    feedthrough = {}

    def __init__(self, *, n: int = 2, tau_ms: TimeFunction = "10", max_rate: float = 1.0 / 3.0,
                 max_ms: float = 1000.0):
        super().__init__(n=n, tau_ms=tau_ms, max_rate=max_rate, max_ms=max_ms)
        self._cum = np.zeros((0, self.n))
        self._ca = np.empty(self.n)                  # scratch: C(t - tau)

    def start(self, t0, rng):
        super().start(t0, rng)
        self._cum = np.zeros_like(self._hist)
        return None

    def _make_kernels(self) -> Kernels:
        """The delay line's time functions with this block's math after them."""
        line = super()._make_kernels()
        return Kernels(output=(line.output[0], predictor_integral_output),
                       accept=(line.accept[0], predictor_integral_accept))

    def kernel_args(self) -> tuple[tuple, tuple]:
        """The delay line's (p, w) with the running integral and a scratch row in w."""
        return self.kernel_params, PredictorWork(*self.kernel_work, self._cum, self._ca)

    def _grow(self, cap: int) -> None:
        self._cum = regrow_ring(self._cum, self._count, cap)
        super()._grow(cap)
