"""The comparison velocity observers of section 4.6: Xian et al. [1] and the high-gain observer
[2] (the DNN observer they are compared with is in ``observers.py``)."""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .base import Block, Kernels, Port, as_array, as_gain_vector, as_int, require_positive
from .kernelops import copy_into, sgn


# ------------------------------------------------------------------ kernels (see blocks.base)
class TwoStateObserverParams(NamedTuple):
    """xhat' = z + l1 xtilde, z' = k_sgn sgn(xtilde) + k_lin xtilde; ``use_state``: the
    velocity output is z itself (else xhat')."""
    l1: Any
    use_state: int
    k_sgn: Any
    k_lin: Any


def two_state_observer_output(t, x, u, y, p, w):
    """Outputs [xhat, dxhat, z] with dxhat = z (``p.use_state``) or z + l1 xtilde;
    p: ``TwoStateObserverParams``, l1 the gain of xtilde in xhat' (K0 of [1], alpha1/eps1 of
    [2]), z the second state (p of [1], z of [2])."""
    l1, use_state = p.l1, p.use_state
    xh, z = x
    yxh, ydx, yz = y
    yy = u[0]
    copy_into(yxh, xh)
    copy_into(yz, z)
    if use_state:
        copy_into(ydx, z)
    else:
        for i in range(xh.shape[0]):
            ydx[i] = l1[i] * (yy[i] - xh[i]) + z[i]


def two_state_observer_derivative(t, x, u, dx, p, w):
    """xhat' = z + l1 xtilde, z' = k_sgn sgn(xtilde) + k_lin xtilde. p:
    ``TwoStateObserverParams``, [1] (K0, ., K1, K2), [2] (alpha1/eps1, ., 0, alpha2/eps2)."""
    l1, k_sgn, k_lin = p.l1, p.k_sgn, p.k_lin
    xh, z = x
    dxh, dz = dx
    yy = u[0]
    for i in range(xh.shape[0]):
        xt = yy[i] - xh[i]
        dxh[i] = l1[i] * xt + z[i]
        dz[i] = sgn(xt) * k_sgn[i] + k_lin[i] * xt


class XianObserver(Block):
    """Velocity observer of Xian et al. [1]:  xhat' = p + K0 xtilde,  p' = K1 sgn(xtilde) + K2 xtilde.

    Equations
    ---------
    Section 4.6 (ref. [1]), xtilde = x - xhat, element-wise gains.

    Ports
    -----
    y : (n,) rad, measured position.  xhat : (n,) rad, position estimate.
    dxhat : (n,) rad/s, velocity estimate (see Choices; direct feedthrough of y).
    p : (n,) rad/s, the internal state p.

    States
    ------
    xhat : (n,) rad.  p : (n,) rad/s.

    Parameters
    ----------
    n : int >= 1 (2).  K0, K1, K2 : scalar or (n,), positive (4.6: 10, 6, 10).
    velocity : ``xhat_dot`` (default) or ``p``: which signal is the velocity estimate.
    xhat0, p0 : (n,) initial states (0).

    Choices
    -------
    * Velocity estimate ([1]): xhat' = p + K0 xtilde (``velocity: xhat_dot``), the derivative of
      the position estimate, which is what [1] proves converges to x'; ``velocity: p`` gives the
      smoother p (which lags it by K0 xtilde).
    """

    in_ports = {"y": Port("n", "rad")}
    out_ports = {"xhat": Port("n", "rad"), "dxhat": Port("n", "rad/s"), "p": Port("n", "rad/s")}
    states = {"xhat": "n", "p": "n"}
    feedthrough = {"dxhat": ("y",)}
    kernels = Kernels(output=two_state_observer_output, derivative=two_state_observer_derivative)

    def __init__(self, *, n: int = 2, K0=10.0, K1=6.0, K2=10.0, velocity: str = "xhat_dot",
                 xhat0=0.0, p0=0.0):
        self.n = as_int(self, "n", n, 1)
        for name, val in (("K0", K0), ("K1", K1), ("K2", K2)):
            g = as_gain_vector(self, name, val, self.n)
            require_positive(self, name, g)
            setattr(self, name, g)
        if velocity not in ("xhat_dot", "p"):
            raise self.param_error("velocity", f"must be 'xhat_dot' or 'p', got {velocity!r}")
        self.velocity = velocity
        self._use_p = velocity == "p"
        self.xhat0 = as_array(self, "xhat0", xhat0, (self.n,))
        self.p0 = as_array(self, "p0", p0, (self.n,))
        self.kernel_params = TwoStateObserverParams(self.K0, int(self._use_p), self.K1,
                                                    self.K2)

    def start(self, t0, rng):
        return {"xhat": self.xhat0.copy(), "p": self.p0.copy()}


class HighGainObserver(Block):
    """High-gain observer [2]:  xhat' = z + (alpha1/eps1) xtilde,  z' = (alpha2/eps2) xtilde.

    Equations
    ---------
    Section 4.6 (ref. [2]), xtilde = x - xhat, element-wise gains, exactly as printed (alpha2
    over eps2, not over eps^2 as in the textbook form).

    Ports
    -----
    y : (n,) rad, measured position.  xhat : (n,) rad.  dxhat : (n,) rad/s, velocity estimate
    (see Choices).  z : (n,) rad/s, the state z.

    States
    ------
    xhat : (n,) rad.  z : (n,) rad/s.

    Parameters
    ----------
    n : int >= 1 (2).  alpha1, alpha2, eps1, eps2 : scalar or (n,), positive
    (4.6: 0.6, 25, 0.01, 0.015).  velocity : ``z`` (default) or ``xhat_dot``.
    xhat0, z0 : (n,) initial states (0).

    Choices
    -------
    * Velocity estimate ([2]): the second observer state z (``velocity: z``), as in the standard
      high-gain observer whose second state estimates x'; ``velocity: xhat_dot`` gives
      z + (alpha1/eps1) xtilde, which carries 60x the measurement noise.
    * The gains are printed as alpha2/eps2 (1667 s^-2), used literally.
    """

    in_ports = {"y": Port("n", "rad")}
    out_ports = {"xhat": Port("n", "rad"), "dxhat": Port("n", "rad/s"), "z": Port("n", "rad/s")}
    states = {"xhat": "n", "z": "n"}
    feedthrough = {"dxhat": ("y",)}
    kernels = Kernels(output=two_state_observer_output, derivative=two_state_observer_derivative)

    def __init__(self, *, n: int = 2, alpha1=0.6, alpha2=25.0, eps1=0.01, eps2=0.015,
                 velocity: str = "z", xhat0=0.0, z0=0.0):
        self.n = as_int(self, "n", n, 1)
        g = {}
        for name, val in (("alpha1", alpha1), ("alpha2", alpha2), ("eps1", eps1),
                          ("eps2", eps2)):
            g[name] = as_gain_vector(self, name, val, self.n)
            require_positive(self, name, g[name])
        self.alpha1, self.alpha2, self.eps1, self.eps2 = (g[k] for k in
                                                          ("alpha1", "alpha2", "eps1", "eps2"))
        self._l1 = self.alpha1 / self.eps1
        self._l2 = self.alpha2 / self.eps2
        if velocity not in ("z", "xhat_dot"):
            raise self.param_error("velocity", f"must be 'z' or 'xhat_dot', got {velocity!r}")
        self.velocity = velocity
        self._use_z = velocity == "z"
        self.xhat0 = as_array(self, "xhat0", xhat0, (self.n,))
        self.z0 = as_array(self, "z0", z0, (self.n,))
        self.kernel_params = TwoStateObserverParams(self._l1, int(self._use_z), np.zeros(self.n),
                                                    self._l2)

    def start(self, t0, rng):
        return {"xhat": self.xhat0.copy(), "z": self.z0.copy()}
