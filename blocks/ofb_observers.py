"""The DNN observer of the output-feedback chapter: (5-8) with the weight laws (5-9).

It is the chapter 4 ``dnn_observer`` with the input networks replaced by the known
G(x) = M(x)^-1 (Assumption 5.2), the feedback of (5-8) instead of v of (4-12), and weight laws
driven by the desired trajectory: it subclasses :class:`DNNObserver` and shares its network
(``nn.AdaptiveLayer``), projection, weight initialisation and outputs.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .base import Kernels, Port, as_array, as_int, as_positive_floats
from .kernelops import copy_into, sgn
from .nn import ACTIVATIONS, AdaptiveLayer
from .nnkernels import layer_forward, layer_rates, layer_sigma
from .observers import DNNObserver, observer_estimates
from .plants import nominal_mass, nominal_mass_matrix

#: status of the kernels: the nominal M(q) is singular at the measured q2
SINGULAR_M = 1


# ------------------------------------------------------------------ kernel data (named)
class OFBObserverParams(NamedTuple):
    """``p`` of ``dnn_ofb_observer``'s kernels: order ``N`` (2), ``n``, the chain ``C``
    (1, n), ``c_eta`` = -(k + 3 alpha), ``beta1``, ``adapt`` (0/1), the nominal robot's
    ``p1``, ``p2``, ``p3`` and the network's layer ``f`` (nnkernels' lp)."""

    N: int
    n: int
    C: Any
    c_eta: Any
    beta1: Any
    adapt: int
    p1: float
    p2: float
    p3: float
    f: tuple


class OFBObserverWork(NamedTuple):
    """``w``: scratch ``xt``, ``E``, ``d``, ``tn`` (n), ``zd`` (N n) and the layer's ``f``."""

    xt: Any
    E: Any
    d: Any
    tn: Any
    zd: Any
    f: tuple


# ------------------------------------------------------------------ kernels (see blocks.base)
def dnn_ofb_observer_output(t, x, u, y, p, w):
    """The DNN observer's estimates, e = x - x_d (5-4), W_hat, V_hat.
    ``OFBObserverParams``, ``OFBObserverWork``."""
    observer_estimates(x, u[0], y, p.N, p.n, p.C, w.d)
    yy, xd = u[0], u[4]
    e = y[5]
    for i in range(e.shape[0]):
        e[i] = yy[i] - xd[i]
    copy_into(y[6], x[1])
    copy_into(y[7], x[2])


def dnn_ofb_observer_derivative(t, x, u, dx, p, w):
    """(5-8) and the weight laws (5-9) (see ``DNNOFBObserver``); SINGULAR_M where the
    nominal M(q) has no inverse."""
    c_eta, beta1, adapt, p1, p2, p3, lp = p.c_eta, p.beta1, p.adapt, p.p1, p.p2, p.p3, p.f
    xt, E, zd, lw = w.xt, w.E, w.zd, w.f
    xh, W, V = x
    yy, uu, eta, v, xd, dxd = u
    dxh, dW, dV = dx
    for i in range(2):
        xt[i] = yy[i] - xh[i]                           # xtilde (5-3)
    copy_into(dxh[:2], xh[2:])
    acc = dxh[2:]
    layer_forward(W, V, xh, acc, lp, lw)                # W^T sigma(V1^T xhat + V2^T xhat')
    m11, m12, m22, det, ok = nominal_mass(float(yy[1]), p1, p2, p3)
    if not ok:
        return SINGULAR_M
    u1, u2 = float(uu[0]), float(uu[1])
    acc[0] += (m22 * u1 - m12 * u2) / det               # G u = M^-1 u
    acc[1] += (m11 * u2 - m12 * u1) / det
    for i in range(2):                                  # - (k + 3 alpha) eta + beta1 sgn(xt + v)
        a = acc[i] + c_eta[i] * eta[i]
        acc[i] = a + sgn(xt[i] + v[i]) * beta1[i]
    if adapt == 0:
        dW.fill(0.0)
        dV.fill(0.0)
        return 0
    for i in range(2):
        E[i] = yy[i] - xd[i] + xt[i] + v[i] + v[i]      # xtilde + e + 2 v
        zd[i], zd[2 + i] = xd[i], dxd[i]
    layer_sigma(V, zd, lp, lw)                          # sigma_d, sigma_d' at [x_d; x_d']
    layer_rates(W, V, zd, E, dW, dV, lp, lw)            # (5-9)
    return 0


class DNNOFBObserver(DNNObserver):
    """DNN observer (5-8), (5-9) of the two-link robot for output-feedback tracking.

    Equations
    ---------
    (5-3), (5-4), (5-8), (5-9), with x the measured position, xtilde = x - xhat, e = x - x_d and
    v, eta the outputs of the filter (5-7) (``ofb_filter``):

        xhat'' = W^T sigma(V1^T xhat + V2^T xhat') + G(x) u - (k + 3 alpha) eta
                 + beta1 sgn(xtilde + v),                                          (5-8)
        W'  = Gw  proj[sigma_d (xtilde + e + 2 v)^T],
        V1' = Gv1 proj[x_d  (xtilde + e + 2 v)^T W^T sigma_d'],
        V2' = Gv2 proj[x_d' (xtilde + e + 2 v)^T W^T sigma_d'],                    (5-9)
        sigma_d = sigma(V1^T x_d + V2^T x_d'),   G(x) = M(x)^-1 (nominal p1, p2, p3).

    V = [V1; V2] is stored stacked, so the network is the chapter 4 f network with input
    [xhat; xhat'] and the laws are its laws evaluated at [x_d; x_d'] with the error above.

    Ports
    -----
    y : (2,) rad, measured position x (the encoder).  u : (2,) N m, applied torque.
    eta : (2,) rad, filter output eta.  xtilde_f : (2,) rad, filter output v of (5-7).
    x_d : (2,) rad and dx_d : (2,) rad/s, the desired trajectory x_d and its derivative x_d'.
    xhat : (4,) [xhat; xhat'].  xhat1 : (2,) rad.  dxhat : (2,) rad/s, the velocity estimate.
    xtilde : (2,) rad, x - xhat (feedthrough of y).  e : (2,) rad, x - x_d (feedthrough of y,
    x_d): wire both to the filter.  weights : (nw,) [W, V] flattened (C order), nw = (L+1) 2 +
    4 L, for drift metrics.  W_hat : (L+1, 2), V_hat : (4, L) = [V1; V2]: for the controller.

    States
    ------
    xhat : (4,) [xhat; xhat'].  W_f : (L+1, 2), W.  V_f : (4, L), [V1; V2].

    Parameters
    ----------
    L : int >= 1, hidden neurons (5.6: 7).  activation : ``sigmoid`` or ``tanh``.
    k, alpha : scalar, (2,) or diag, positive; must equal those of the filter driving eta and
    xtilde_f (``couplings``; 5.6: diag(25, 90), diag(22, 30)).  beta1 : scalar or (2,), positive (5.6: 0.2).
    gamma_w : scalar or (L+1,) diagonal of Gamma_w (5.6: 0.2 I_8).
    gamma_v1, gamma_v2 : scalar or (2,) diagonal of Gamma_v1, Gamma_v2 (5.6: 0.2 I_2).
    adapt : bool, False freezes W, V at their initial values.
    proj_bound : positive float or none, Frobenius bound of W and of V (boundary layer 0.1
    bound); none switches proj off.  w_init : [lo, hi], uniform initial weights (5.6:
    [0.1, 0.3]).  xhat0 : (4,) initial [xhat; xhat'] (5.6: 0).
    p1, p2, p3 : kg m^2, positive, the nominal inertia parameters of G = M^-1 (3.473, 0.196,
    0.242); they may differ from the plant's on purpose.

    Choices
    -------
    * G(x) is M(x)^-1 at the measured position y (Assumption 5.2: G known), from the nominal
      p1, p2, p3. Nominal values for which M(q) is singular somewhere are accepted (the motion
      may avoid it), but where det M <= 0 at the measured q the run stops with an error naming
      this block, p1 and the time.
    * sigma_d, sigma_d' are evaluated at [x_d; x_d'] with the current V (as (5-9) defines), so
      the weight laws see the trajectory, not the estimate; the network in (5-8) sees the
      estimate [xhat; xhat'].
    * Gamma proj[.]: the projection of ``dnn_observer`` (blocks/nn.py), one per weight matrix
      in the metric of its gain (the same map as the text's for its scalar gains); the weight
      draw order (W, then V, C order, from the diagram's seed) is that of ``dnn_observer``.
    * Couplings: k, alpha must be those of the filter driving eta and xtilde_f (checked when
      the diagram is compiled). p1, p2, p3 are not coupled to the controller's: both should
      hold the one known G of Assumption 5.2 (ch5_ofb.yaml writes them once under
      ``parameters:``), but a model-error study may change either on purpose.
    * ``w_init: [0, 0]`` with ``adapt: false`` removes the network (W = 0); with ``adapt:
      true`` W starts at 0 and learns (sigma_d has a bias row).
    * sgn(0) = 0.
    """

    type_name = "dnn_ofb_observer"
    in_ports = {"y": Port("n", "rad"), "u": Port("n", "N*m"), "eta": Port("n", "rad"),
                "xtilde_f": Port("n", "rad"), "x_d": Port("n", "rad"),
                "dx_d": Port("n", "rad/s")}
    out_ports = {"xhat": Port("nx"), "xhat1": Port("n", "rad"), "dxhat": Port("n", "rad/s"),
                 "xtilde": Port("n", "rad"), "weights": Port("nw"), "e": Port("n", "rad"),
                 "W_hat": Port(("Lf1", "n")), "V_hat": Port(("nx", "L_f"))}
    states = {"xhat": "nx", "W_f": ("Lf1", "n"), "V_f": ("nx", "L_f")}
    feedthrough = {"xtilde": ("y",), "e": ("y", "x_d")}
    couplings = {"eta": ("k", "alpha"), "xtilde_f": ("k", "alpha")}
    coupling_reasons = {p: "(5-10) differentiates the filter (5-7), and the -(k + 3 alpha) eta "
                           "of (5-8) cancels its terms in (5-11)-(5-12) only with the same k and "
                           "alpha" for p in couplings}
    _weights = ("W_f", "V_f")
    kernels = Kernels(output=dnn_ofb_observer_output, derivative=dnn_ofb_observer_derivative)

    def __init__(self, *, L: int = 7, activation: str = "sigmoid", k=(25.0, 90.0),
                 alpha=(22.0, 30.0), beta1=0.2, gamma_w=0.2, gamma_v1=0.2, gamma_v2=0.2,
                 adapt: bool = True, proj_bound: float | str | None = 10.0,
                 w_init=(0.1, 0.3), xhat0=0.0, p1: float = 3.473, p2: float = 0.196,
                 p3: float = 0.242):
        self.n = self.m = n = 2
        self.order = 2
        self.L = self.L_f = as_int(self, "L", L, 1)
        if activation not in ACTIVATIONS:
            raise self.param_error("activation", f"must be one of {ACTIVATIONS}, "
                                                 f"got {activation!r}")
        self.activation = activation
        self.nx, self.ny, self.Lf1 = 2 * n, n, self.L + 1
        self.nw = self.Lf1 * n + self.nx * self.L
        self.k, self.alpha, self.beta1 = self._positive_gains(k=k, alpha=alpha, beta1=beta1)
        self.gwf = self._gain_col(gamma_w, "gamma_w", self.Lf1)
        self.gvf = np.vstack([self._gain_col(gamma_v1, "gamma_v1", n),
                              self._gain_col(gamma_v2, "gamma_v2", n)])
        self._weight_options(adapt, proj_bound, w_init)
        self.xhat0 = as_array(self, "xhat0", xhat0, (self.nx,))
        self.p1, self.p2, self.p3 = as_positive_floats(self, p1=p1, p2=p2, p3=p3)
        self._c_eta = -(self.k + 3.0 * self.alpha)
        self._f = AdaptiveLayer(self.L, activation, self.gwf, self.gvf, self.proj, n)
        self._C = np.ones((1, n))                       # xtilde = x - xhat (order 2)
        self._scratch(n)
        self._E = np.empty(n)
        self._zd = np.empty(self.nx)
        self.kernel_params = OFBObserverParams(
            N=2, n=n, C=self._C, c_eta=self._c_eta, beta1=self.beta1, adapt=int(self.adapt),
            p1=self.p1, p2=self.p2, p3=self.p3, f=self._f.lp)
        self.kernel_work = OFBObserverWork(xt=self._xt, E=self._E, d=self._d, tn=self._tn,
                                           zd=self._zd, f=self._f.lw)

    def _proj_parts(self, w: dict) -> list:
        return [w["W_f"], w["V_f"]]

    def derivative(self, t, x, u, dx):
        """The kernel; where M(q) is singular, the error naming p1 and the measured q2."""
        if dnn_ofb_observer_derivative(t, x, u, dx, self.kernel_params, self.kernel_work):
            nominal_mass_matrix(self, t, float(u[0][1]))
