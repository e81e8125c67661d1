"""The DNN observer of Chapter 6 for a plant with a delayed input: (6-10), (6-11). It is the
f network of ``dnn_observer`` (the same forward pass and weight laws, inherited), with the known
input term B u_tau and the filter feedback -(k + 3 alpha) eta of (6-10) in place of Chapter 4's
g networks and v."""
from __future__ import annotations

from typing import Any, NamedTuple


from fmuloop.errors import ParameterError

from .base import Kernels, Port
from .delay_controllers import as_input_gain
from .kernelops import copy_into, dot_into
from .nnkernels import layer_forward, layer_rates
from .observers import DNNObserver, dnn_observer_output

#: dnn_observer's parameter names -> this block's (errors of the shared checks are renamed)
_RENAMED = {"L_f": "L", "gamma_wf": "gamma_w", "gamma_vf": "gamma_v", "m": "n"}


# ------------------------------------------------------------------ kernel data (named)
class DelayObserverParams(NamedTuple):
    """``p`` of ``delay_dnn_observer``'s kernels: order ``N`` (2), ``n``, the chain ``C``
    (1, n), the input gain ``B``, ``c_eta`` = k + 3 alpha, ``alpha``, ``adapt`` (0/1) and
    the network's layer ``f`` (nnkernels' lp)."""

    N: int
    n: int
    C: Any
    B: Any
    c_eta: Any
    alpha: Any
    adapt: int
    f: tuple


class DelayObserverWork(NamedTuple):
    """``w``: scratch ``xt``, ``e``, ``d``, ``tn`` and the layer's ``f``."""

    xt: Any
    e: Any
    d: Any
    tn: Any
    f: tuple


# ------------------------------------------------------------------ kernels (see blocks.base)
def delay_dnn_observer_derivative(t, x, u, dx, p, w):
    """(6-10), (6-11) (see ``DelayDNNObserver``): xhat' and the projected weight laws.
    ``DelayObserverParams``, ``DelayObserverWork``."""
    n, B, c_eta, alpha, adapt, lp = p.n, p.B, p.c_eta, p.alpha, p.adapt, p.f
    e, tn, lw = w.e, w.tn, w.f
    xh, W, V = x
    yy, ut, eta = u
    dxh, dW, dV = dx
    copy_into(dxh[:n], xh[n:])
    acc = dxh[n:]
    layer_forward(W, V, xh, acc, lp, lw)                # W^T sigma(V1^T xhat + V2^T xhat')
    dot_into(B, ut, tn)
    for i in range(n):                                  # + B u_tau - (k + 3 alpha) eta
        a = acc[i] + tn[i]
        acc[i] = a - c_eta[i] * eta[i]
    if adapt == 0:
        dW.fill(0.0)
        dV.fill(0.0)
        return
    for i in range(n):
        e[i] = (yy[i] - xh[i]) * alpha[i] + eta[i]      # alpha xtilde + eta
    layer_rates(W, V, xh, e, dW, dV, lp, lw)


class DelayDNNObserver(DNNObserver):
    """DNN observer of x and x' of the input-delayed system (6-1) from the measured x.

    Equations
    ---------
    (6-10), (6-11), with xtilde = x - xhat (6-3) and eta from the filter (5-7):

        xhat'' = W^T sigma + B u_tau - (k + 3 alpha) eta,
        sigma  = sigma(V1^T xhat + V2^T xhat'),
        W'  = proj[Gw sigma (alpha xtilde + eta)^T],
        V1' = proj[Gv xhat  (alpha xtilde + eta)^T W^T sigma'],
        V2' = proj[Gv xhat' (alpha xtilde + eta)^T W^T sigma'],

    V = [V1; V2] stacked (the state of ``dnn_observer``'s f network with xhat = [x; x'] as its
    input), so the laws are ``dnn_observer``'s f-network laws with the error alpha xtilde + eta.

    Ports
    -----
    y : (n,) rad, the measured position x.  u_tau : (n,) N m, the delayed input the plant sees,
    as the controller knows it (``predictor_integral.u_tau``).  eta : (n,) rad, from
    ``ofb_filter.eta``.
    xhat : (2n,) [xhat; xhat'].  xhat1 : (n,) rad.  dxhat : (n,) rad/s, the velocity estimate
    xhat'.  xtilde : (n,) rad, x - xhat (feedthrough of y; wire it to the filter).
    weights : (nw,) [W, V] flattened (C order), (L+1) n + 2 n L values.

    States
    ------
    xhat : (2n,).  W : (L+1, n).  V : (2n, L).

    Parameters
    ----------
    n : int >= 1 (2).  L : int >= 1, hidden neurons (not given in 6.6).
    activation : ``sigmoid`` or ``tanh``.
    k, alpha : scalar or (n,), positive: the filter's gains (coupled to ``eta``'s block).
    B : (n, n) symmetric positive definite, required: the best guess of G (6.6).
    gamma_w : scalar or (L+1,) diagonal of Gamma_w.  gamma_v : scalar or (n,) diagonal of
    Gamma_v1 = Gamma_v2 (not given in 6.6).
    adapt : bool, False freezes the weights.  proj_bound : positive or none, the Frobenius
    bound of W and of V (boundary layer 0.1 bound).  w_init : [lo, hi], uniform initial
    weights.  xhat0 : (2n,) initial [xhat; xhat'] (6.6: 0).

    Choices
    -------
    * (6-11) and the definition of sigma' print xhat where the V2 term needs xhat' (and the
      argument of sigma'); the block uses xhat' there (ALGORITHMS.md reading note).
    * u_tau is the input delayed by the controller's delay (the delay the designer knows),
      so with a plant-delay mismatch (Table 6-2) the observer sees what the controller
      believes, not what the plant gets.
    * Gamma_v1 = Gamma_v2 (one ``gamma_v``), as ``dnn_observer`` does for its V_fj.
    * Weight initialisation U[w_init] from the diagram's rng in the order W, V; proj as in
      ``dnn_observer`` (a bound below an initial norm is refused).
    """

    in_ports = {"y": Port("n", "rad"), "u_tau": Port("n", "N*m"), "eta": Port("n", "rad")}
    out_ports = {"xhat": Port("nx"), "xhat1": Port("n", "rad"), "dxhat": Port("n", "rad/s"),
                 "xtilde": Port("n", "rad"), "weights": Port("nw")}
    states = {"xhat": "nx", "W": ("Lf1", "n"), "V": ("nx", "L_f")}
    feedthrough = {"xtilde": ("y",)}
    #: the filter wired to ``eta`` shares k and alpha
    couplings = {"eta": ("k", "alpha")}
    coupling_reasons = {"eta": "(6-10) feeds back -(k + 3 alpha) eta of the filter (5-7), and "
                               "(5-10), (6-5) hold only with the filter's k and alpha"}

    def __init__(self, *, B, n: int = 2, L: int = 10, activation: str = "sigmoid", k=10.0,
                 alpha=10.0, gamma_w=1.0, gamma_v=1.0, adapt: bool = True,
                 proj_bound: float | str | None = 10.0, w_init=(-1.0, 1.0), xhat0=0.0):
        try:
            super().__init__(n=n, m=n, order=2, L_f=L, L_g=1, activation=activation, k=k,
                             alpha=alpha, gamma_wf=gamma_w, gamma_vf=gamma_v, adapt=adapt,
                             proj_bound=proj_bound, w_init=w_init, xhat0=xhat0)
        except ParameterError as err:
            raise self.param_error(_RENAMED.get(err.param, err.param), err.msg) from err
        self.L = self.L_f
        self.B = as_input_gain(self, B, self.n)
        self.nw = self.Lf1 * self.n + self.nx * self.L_f
        self._c_eta = self.k + 3.0 * self.alpha            # (k + 3 alpha) of (6-10)
        self.kernel_params = DelayObserverParams(
            N=2, n=self.n, C=self._C, B=self.B, c_eta=self._c_eta, alpha=self.alpha,
            adapt=int(self.adapt), f=self._f.lp)
        self.kernel_work = DelayObserverWork(xt=self._xt, e=self._e, d=self._d, tn=self._tn,
                                             f=self._f.lw)

    _weights = ("W", "V")
    kernels = Kernels(output=dnn_observer_output, derivative=delay_dnn_observer_derivative)

    def _proj_parts(self, w: dict) -> list:
        """proj bounds W and V, each on its own."""
        return [w["W"], w["V"]]
