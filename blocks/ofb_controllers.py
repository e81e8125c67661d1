"""The DNN observer-based output-feedback (OFB) tracking controller of chapter 5, (5-23)."""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .base import Block, Kernels, Port, as_gain_vector, as_positive_floats, require_positive
from .nn import AdaptiveLayer, hidden_layer
from .nnkernels import layer_forward
from .plants import nominal_mass, nominal_mass_matrix

#: status of the kernels: the nominal M(q) is singular at the measured q2
SINGULAR_M = 1


# ------------------------------------------------------------------ kernel data (named)
class OFBControllerParams(NamedTuple):
    """``p`` of ``ofb_controller``'s kernel, per joint 1, 2: the gains ``K``, ``K alpha``
    (``Ka``), ``beta2`` (``b``), the nominal robot's ``p1``, ``p2``, ``p3`` and the
    network's layer ``f`` (forward pass only)."""

    K1: float
    K2: float
    Ka1: float
    Ka2: float
    b1: float
    b2: float
    p1: float
    p2: float
    p3: float
    f: tuple


class OFBControllerWork(NamedTuple):
    """``w``: scratch ``zd`` = [x_d; x_d'] (4), ``nn`` = W^T sigma_d (2), the layer's ``f``."""

    zd: Any
    nn: Any
    f: tuple


# ------------------------------------------------------------------ kernels (see blocks.base)
def ofb_controller_output(t, x, u, y, p, w):
    """u = M(q) [x_d'' - W^T sigma_d - K (xhat' - x_d') - K alpha (xhat - x_d) - beta2 sgn(e +
    v)] (5-23) and u_nn = -M W^T sigma_d; SINGULAR_M where M(q) has no inverse."""
    K1, K2, Ka1, Ka2, b1, b2 = p.K1, p.K2, p.Ka1, p.Ka2, p.b1, p.b2
    p1, p2, p3, lp = p.p1, p.p2, p.p3, p.f
    zd, nn, lw = w.zd, w.nn, w.f
    yy, xd, dxd, ddxd, xh, v, W, V = u
    yu, ynn = y
    zd[0], zd[1] = xd[0], xd[1]
    zd[2], zd[3] = dxd[0], dxd[1]
    layer_forward(W, V, zd, nn, lp, lw)                          # W^T sigma_d
    n1, n2 = nn.tolist()
    q1, q2 = yy.tolist()
    r1, r2 = xd.tolist()
    s1, s2 = dxd.tolist()
    a1, a2 = ddxd.tolist()
    h1, h2, dh1, dh2 = xh.tolist()
    v1, v2 = v.tolist()
    m11, m12, m22, det, ok = nominal_mass(q2, p1, p2, p3)
    if not ok:
        return SINGULAR_M
    z1, z2 = q1 - r1 + v1, q2 - r2 + v2                          # e + v
    w1 = (a1 - n1 - K1 * (dh1 - s1) - Ka1 * (h1 - r1)
          - (b1 if z1 > 0.0 else (-b1 if z1 < 0.0 else 0.0)))
    w2 = (a2 - n2 - K2 * (dh2 - s2) - Ka2 * (h2 - r2)
          - (b2 if z2 > 0.0 else (-b2 if z2 < 0.0 else 0.0)))
    yu[0] = m11 * w1 + m12 * w2                                  # G^-1 [...] = M [...]
    yu[1] = m12 * w1 + m22 * w2
    ynn[0] = -(m11 * n1 + m12 * n2)
    ynn[1] = -(m12 * n1 + m22 * n2)
    return 0


class OFBController(Block):
    """Output-feedback tracking law (5-23) from the DNN observer's estimates and weights.

    Equations
    ---------
    (5-23) with (5-24): e = x - x_d, ehat = xhat - x_d, ehat' = xhat' - x_d',

        u = G(x)^-1 [ x_d'' - W^T sigma_d - (k + alpha)(ehat' + alpha ehat) - beta2 sgn(e + v) ],
        sigma_d = sigma(V1^T x_d + V2^T x_d'),   G(x)^-1 = M(x) (nominal p1, p2, p3),

    where W, V = [V1; V2] are the observer's current weight estimates and v is the filter
    output of (5-7).

    Ports
    -----
    y : (2,) rad, measured position x (the encoder).  x_d : (2,) rad, dx_d : (2,) rad/s,
    ddx_d : (2,) rad/s^2, the desired trajectory and its derivatives.
    xhat : (4,) [xhat; xhat'] of ``dnn_ofb_observer``.  v : (2,) rad, the filter output v
    (``ofb_filter.xtilde_f``).  W_hat : (L+1, 2), V_hat : (4, L): the observer's weights.
    u : (2,) N m, the torque (direct feedthrough of every input).  u_nn : (2,) N m, its network
    part -M(x) W^T sigma_d (feedthrough of y, x_d, dx_d, W_hat, V_hat).

    States
    ------
    None.

    Parameters
    ----------
    k, alpha : scalar, (2,) or diag, positive; must equal those of the filter (``v``) and of
    the observer (``xhat``) (``couplings``; 5.6: diag(25, 90), diag(22, 30)).
    beta2 : scalar or (2,), positive (5.6: 0.2).
    L : int >= 1, activation : ``sigmoid``/``tanh``: must be the observer's (``couplings``;
    7, sigmoid).
    p1, p2, p3 : kg m^2, positive: the nominal inertia parameters of G^-1 = M(x) (3.473,
    0.196, 0.242), which may be made wrong on purpose.

    Choices
    -------
    * (5-23) prints (k + alpha)(ehat + alpha ehat); by (5-24), r_tr = r_es + ehat' + alpha ehat,
      the term is (k + alpha)(ehat' + alpha ehat) with the measurable ehat' = xhat' - x_d'.
    * G(x)^-1 = M(x) at the measured position, from the nominal p1, p2, p3 (Assumption 5.2).
      Where the nominal M(q) is singular or indefinite at the measured q (G = M^-1 does not
      exist) the run stops with an error naming this block, p1 and the time; nominal values
      for which that happens only elsewhere are accepted.
    * The feedforward W^T sigma_d uses the observer's weights through the ``W_hat``/``V_hat``
      ports (the same network the observer adapts), evaluated at [x_d; x_d'].
    * A digital loop (section 4.6: 1 kHz) holds u with a ``zero_order_hold`` between this
      block and the plant; this block itself is continuous (evaluated wherever it is asked).
    * p1, p2, p3 are not coupled to the observer's: both should hold the one known G of
      Assumption 5.2 (ch5_ofb.yaml writes them once under ``parameters:``), but a model-error
      study may change either on purpose.
    * sgn(0) = 0.
    """

    in_ports = {"y": Port(2, "rad"), "x_d": Port(2, "rad"), "dx_d": Port(2, "rad/s"),
                "ddx_d": Port(2, "rad/s^2"), "xhat": Port(4, "rad|rad/s"), "v": Port(2, "rad"),
                "W_hat": Port(("L1", 2)), "V_hat": Port((4, "L"))}
    out_ports = {"u": Port(2, "N*m"), "u_nn": Port(2, "N*m")}
    states = {}
    feedthrough = {"u": ("y", "x_d", "dx_d", "ddx_d", "xhat", "v", "W_hat", "V_hat"),
                   "u_nn": ("y", "x_d", "dx_d", "W_hat", "V_hat")}
    #: the same gains as the filter (v) and observer (xhat), the observer's network (W, V)
    couplings = {"v": ("k", "alpha"), "xhat": ("k", "alpha"),
                 "W_hat": ("L", "activation"), "V_hat": ("L", "activation")}
    coupling_reasons = {
        "v": "(5-22)-(5-25) cancel the filter's terms of (5-10) with the filter's k and alpha",
        "xhat": "(5-24) relates r_tr to r_es of the observer (5-5), (5-8) with the same k and "
                "alpha",
        "W_hat": "(5-23) evaluates the observer's network W^T sigma(V1^T x_d + V2^T x_d') of "
                 "(5-9), (5-17): the same sigma",
        "V_hat": "(5-23) evaluates the observer's network W^T sigma(V1^T x_d + V2^T x_d') of "
                 "(5-9), (5-17): the same sigma"}

    kernels = Kernels(output=ofb_controller_output)

    def __init__(self, *, k=(25.0, 90.0), alpha=(22.0, 30.0), beta2=0.2, L: int = 7,
                 activation: str = "sigmoid", p1: float = 3.473, p2: float = 0.196,
                 p3: float = 0.242):
        gains = []
        for name, val in (("k", k), ("alpha", alpha), ("beta2", beta2)):
            gains.append(as_gain_vector(self, name, val, 2))
            require_positive(self, name, gains[-1])
        self.k, self.alpha, self.beta2 = gains
        self.L = hidden_layer(self, L, activation).L          # checks L and activation
        self.activation = activation
        self.L1 = self.L + 1
        self.p1, self.p2, self.p3 = as_positive_floats(self, p1=p1, p2=p2, p3=p3)
        # plain floats for the hot path: K = k + alpha, K alpha, beta2
        self._K1, self._K2 = map(float, self.k + self.alpha)
        self._Ka1, self._Ka2 = map(float, (self.k + self.alpha) * self.alpha)
        self._b1, self._b2 = map(float, self.beta2)
        self._net = AdaptiveLayer(self.L, activation, None, None, None)   # forward pass only
        self._zd = np.empty(4)
        self._nn = np.empty(2)
        self.kernel_params = OFBControllerParams(
            K1=self._K1, K2=self._K2, Ka1=self._Ka1, Ka2=self._Ka2, b1=self._b1, b2=self._b2,
            p1=self.p1, p2=self.p2, p3=self.p3, f=self._net.lp)
        self.kernel_work = OFBControllerWork(zd=self._zd, nn=self._nn, f=self._net.lw)

    def output(self, t, x, u, y):
        """The kernel; where M(q) is singular, the error naming p1 and the measured q2."""
        if ofb_controller_output(t, x, u, y, self.kernel_params, self.kernel_work):
            nominal_mass_matrix(self, t, float(u[0][1]))
