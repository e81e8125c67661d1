"""The comparison controllers of section 5.6: a sampled PID on the backward-difference velocity.

Xian et al.'s discontinuous output-feedback controller [1] (B. Xian, M. S. de Queiroz,
D. M. Dawson, M. L. McIntyre, Automatica 40(4):695-700, 2004) is not implemented: the
dissertation does not print its control law and no published form of it could be found to cite
(see docs/studies.md, what the studies reproduce).
"""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .base import (Kernels, as_gain_vector, as_sample_period, require_positive,
                   require_sample_period)
from .controllers import PDController, pd_controller_output
from .kernelops import copy_into


# ------------------------------------------------------------------ kernel data (named)
class PIDParams(NamedTuple):
    """``p`` of ``pid_controller``'s kernels: the PD law's parameters ``pd``, ``ki`` (2),
    ``limited`` (0/1) with the limits ``lim`` (2), ``clamp`` (0/1: anti-windup), the sample
    period ``T``."""

    pd: tuple
    ki: Any
    limited: int
    lim: Any
    clamp: int
    T: float


class PIDWork(NamedTuple):
    """``w``: the integral ``I`` = I_{k-1}, ``I_new`` = I_k of the current hit, and ``u``,
    scratch of the law evaluated again at the update."""

    I: Any
    I_new: Any
    u: Any


# ------------------------------------------------------------------ kernels (see blocks.base)
def pid_law(u, out, p, w):
    """u_k into ``out`` and I_k into ``w.I_new`` from the inputs at a hit (I_{k-1} in ``w.I``;
    ``PIDParams``, ``PIDWork``)."""
    pdp, ki, limited, lim, clamp, T = p.pd, p.ki, p.limited, p.lim, p.clamp, p.T
    I, I_new = w.I, w.I_new
    pd_controller_output(0.0, (), u, (out,), pdp, ())          # -Kp e - Kd (dq - dq_d)
    q, qd = u[0], u[2]
    for j in range(2):
        e = q[j] - qd[j]
        inew = I[j] + T * e
        v = out[j] - ki[j] * inew
        if limited and abs(v) > lim[j]:
            if clamp and e * v < 0.0:                          # integrating drives it further
                inew = I[j]
                v += ki[j] * T * e
            v = min(max(v, -lim[j]), lim[j])
        out[j] = v
        I_new[j] = inew


def pid_controller_output(t, x, u, y, p, w):
    """u_k = sat(-Kp e_k - Ki I_k - Kd (dq_k - dq_d,k)) at a hit (held in between)."""
    pid_law(u, y[0], p, w)


def pid_controller_update(t, x, u, p, w):
    """I_{k-1} <- I_k (the law evaluated again on the hit's inputs)."""
    pid_law(u, w.u, p, w)
    copy_into(w.I, w.I_new)


class PIDController(PDController):
    """Sampled joint-space PID  u_k = -Kp e_k - Ki I_k - Kd (dq_k - dq_d,k),  I_k = I_{k-1} + T e_k.

    Equations
    ---------
    Section 5.6 ("classical PID"), e = q - q_d, at the sample hits t_k = k T:

        I_k = I_{k-1} + T e_k   (I_{-1} = 0),
        u_k = sat( -Kp e_k - Ki I_k - Kd (dq_k - dq_d(t_k)) ),

    where dq is whatever velocity is wired in (5.6: the backward difference of the encoder
    position, block ``backward_difference``) and sat clips to +-u_limit (off by default).

    Ports
    -----
    q : (2,) rad, measured positions.  dq : (2,) rad/s, velocity (backward difference).
    q_d : (2,) rad, dq_d : (2,) rad/s, desired position and velocity.  u : (2,) N m, held
    between samples (direct feedthrough of all inputs at a hit).

    States
    ------
    None (held: the integral I of the error, rad s).

    Parameters
    ----------
    kp : scalar, (2,) or diag, N m/rad, positive (5.6: diag(750, 90)).
    ki : scalar, (2,) or diag, N m/(rad s), non-negative (5.6: diag(650, 100)).
    kd : scalar, (2,) or diag, N m s/rad, non-negative (5.6: diag(120, 30)).
    u_limit : null (default: no limit) or a positive scalar / (2,): symmetric output limits.
    anti_windup : ``off`` (default) or ``clamp``: with ``clamp`` (needs u_limit), a joint
    whose unsaturated output is beyond its limit does not integrate an error that would drive
    it further (conditional integration).
    sample_period : s, positive, or omitted to inherit ``simulation.step`` (the 1 kHz loop).

    Choices
    -------
    * The integral is the rectangle rule including the current sample (I_k holds T e_k), so
      u_0 = -(Kp + Ki T) e_0 - Kd (dq_0 - dq_d,0).
    * Derivative on the error: Kd multiplies dq - dq_d with the exact desired velocity from
      the trajectory block (no derivative filter, as in 5.6's "standard backwards difference").
    * Output limits and anti-windup are off by default (5.6 mentions neither); the testbed's
      motor limits (240 N m and 20 N m) are a natural u_limit: [240, 20].
    * Stabilising signs (u = -Kp e ...) as for ``pd_controller``.
    """

    inherit_sample_period = True
    kernels = Kernels(output=pid_controller_output, update=pid_controller_update)

    def __init__(self, *, kp=(750.0, 90.0), ki=(650.0, 100.0), kd=(120.0, 30.0),
                 u_limit=None, anti_windup: str = "off", sample_period: float | None = None):
        super().__init__(kp=kp, kd=kd)
        self._pd_params = self.kernel_params            # the PD law's (pd_controller_output)
        self.ki = as_gain_vector(self, "ki", ki, 2)
        require_positive(self, "ki", self.ki, strict=False)
        if u_limit is None or (isinstance(u_limit, str) and u_limit.strip().lower() in
                               ("none", "off", "null")):
            self.u_limit = None
        else:
            self.u_limit = as_gain_vector(self, "u_limit", u_limit, 2)
            require_positive(self, "u_limit", self.u_limit)
        if anti_windup not in ("off", "clamp"):
            raise self.param_error("anti_windup", f"must be 'off' or 'clamp', got {anti_windup!r}")
        if anti_windup == "clamp" and self.u_limit is None:
            raise self.param_error("anti_windup", "'clamp' needs output limits: set u_limit")
        self.anti_windup = anti_windup
        self._clamp = anti_windup == "clamp"
        self._lim = None if self.u_limit is None else tuple(map(float, self.u_limit))
        self._ki = tuple(map(float, self.ki))
        self.sample_period = as_sample_period(self, sample_period)
        self.inherit_sample_period = self.sample_period is None
        self._I = np.zeros(2)          # I_{k-1}
        self._I_new = np.zeros(2)      # I_k of the current hit
        self._u = np.zeros(2)

    def start(self, t0, rng):
        T = require_sample_period(self)
        self._I[:] = 0.0
        lim = (0.0, 0.0) if self._lim is None else self._lim
        self.kernel_params = PIDParams(pd=self._pd_params, ki=self._ki,
                                       limited=int(self._lim is not None), lim=lim,
                                       clamp=int(self._clamp), T=T)
        self.kernel_work = PIDWork(I=self._I, I_new=self._I_new, u=self._u)
        return None
