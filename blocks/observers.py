"""The DNN velocity observer of chapter 4: (4-9), (4-12), (4-18) with its N-th order extension
(4-37)-(4-40). The two comparison observers of section 4.6 are in ``baseline_observers.py``."""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .base import Block, Kernels, Port, as_array, as_gain_vector, as_int, require_positive
from .kernelops import (add_into, copy_into, dot_into, flat_into, mul_into,
                        outer_rows_into, scale_into, sgn, sub_into)
from .nn import ACTIVATIONS, Activation, AdaptiveLayer, SmoothProjection, require_inside
from .nnkernels import (activation_into, activation_slope_from, project_into, rates_into,
                        sigma_into)


# ------------------------------------------------------------------ kernel data (named)
class GNetworks(NamedTuple):
    """The g networks' parameters: activation ``kind`` (nnkernels' code), the gains Gw_g,
    Gv_g as row scalings ``gw`` (m (L_g+1), 1), ``gv`` (N n, 1), and the projections' ``qw``,
    ``qv`` (nn.SmoothProjection)."""

    kind: int
    gw: Any
    gv: Any
    qw: Any
    qv: Any


class ObserverParams(NamedTuple):
    """``p`` of ``dnn_observer``'s kernels: order ``N``, ``n``, the (4-40) chain ``C``
    (N-1, n), inputs ``m``, the (4-12) gains ``c_eta`` = -(gamma K + 2 alpha), ``c_xt`` =
    gamma - alpha^2 and ``beta1``, ``adapt`` (0/1), the f network's layer ``f``
    (nnkernels' lp) and the g networks ``g``."""

    N: int
    n: int
    C: Any
    m: int
    c_eta: Any
    c_xt: Any
    beta1: Any
    adapt: int
    f: tuple
    g: GNetworks


class ObserverWork(NamedTuple):
    """``w`` of ``dnn_observer``'s kernels (scratch): ``xt`` (n), ``e`` = xt + xtilde_f (n),
    ``d`` (the size of y), ``tn`` (n), the f layer's ``f`` (nnkernels' lw), the g networks'
    ``xi_g`` (L_g), ``s_g`` (m, L_g+1), ``su_g`` (m (L_g+1)), ``sd_g`` (L_g), ``w_g``
    (m (L_g+1)), ``w_gi`` (L_g) and their projections' scratch ``GW_g``, ``GV_g``."""

    xt: Any
    e: Any
    d: Any
    tn: Any
    f: tuple
    xi_g: Any
    s_g: Any
    su_g: Any
    sd_g: Any
    w_g: Any
    w_gi: Any
    GW_g: Any
    GV_g: Any


# ------------------------------------------------------------------ kernels (see blocks.base)
def observer_xtilde(N, n, C, xh, yy, d, out):
    """xtilde_{N-1} = sum_j C[j] (x_{j+1} - xhat_{j+1}) of (4-40) (x1 - xhat1 for N = 2);
    ``d`` is scratch of the size of y."""
    if N == 2:
        sub_into(yy, xh[:n], out)
    else:
        sub_into(yy, xh[:d.shape[0]], d)
        mul_into(C[0], d[:n], out)
        for j in range(1, N - 1):
            for i in range(n):
                out[i] += C[j, i] * d[j * n + i]


def observer_estimates(x, yy, y, N, n, C, d):
    """The outputs common to the DNN observers: xhat, xhat1, dxhat, xtilde and the weight
    states x[1:] flattened (C order) into ``weights`` (the work in functions of plain arrays:
    see nnkernels.py on why)."""
    estimates_into(N, n, C, x[0], yy, d, y[0], y[1], y[2], y[3])
    weights_into(y[4], x[1:])


def estimates_into(N, n, C, xh, yy, d, xhat, xhat1, dxhat, xtilde):
    """xhat, xhat1, dxhat and xtilde of ``observer_estimates`` on the arrays."""
    copy_into(xhat, xh)
    copy_into(xhat1, xh[:n])
    copy_into(dxhat, xh[n:2 * n])
    observer_xtilde(N, n, C, xh, yy, d, xtilde)


def weights_into(weights, mats):
    """The weight matrices of the tuple ``mats`` flattened (C order) into ``weights``."""
    off = 0
    for a in mats:
        off = flat_into(weights, off, a)


def dnn_observer_output(t, x, u, y, p, w):
    """xhat, xhat1, dxhat, xtilde, weights; ``p`` has ``N``, ``n``, ``C`` and ``w`` a ``d``
    (``ObserverParams``, ``ObserverWork``; the OFB and delay observers' too)."""
    observer_estimates(x, u[0], y, p.N, p.n, p.C, w.d)


def dnn_observer_derivative(t, x, u, dx, p, w):
    """(4-9), (4-12), (4-18) (see ``DNNObserver``): xhat' and the projected weight laws. The
    tuples unpacked here, the arithmetic in ``observer_rates`` (see nnkernels.py on why)."""
    fp, gp, fw = p.f, p.g, w.f
    (fon, fb2, fden, fmode, fG), fqv = fp.qw, fp.qv
    (gon, gb2, gden, gmode, gG), gqv = gp.qw, gp.qv
    xh, W_f, V_f, W_g, V_g = x
    yy, uu, eta, xf = u
    dxh, dW_f, dV_f, dW_g, dV_g = dx
    observer_rates(
        p.N, p.n, p.C, p.m, p.c_eta, p.c_xt, p.beta1, p.adapt,
        fp.kind, fp.gw, fp.gv, fon, fb2, fden, fmode, fG, fqv[0], fqv[1], fqv[2], fqv[3], fqv[4],
        gp.kind, gp.gw, gp.gv, gon, gb2, gden, gmode, gG, gqv[0], gqv[1], gqv[2], gqv[3], gqv[4],
        xh, W_f, V_f, W_g, V_g, yy, uu, eta, xf, dxh, dW_f, dV_f, dW_g, dV_g,
        w.xt, w.e, w.d, w.tn, fw.xi, fw.s, fw.sd, fw.wrow, fw.GW, fw.GV,
        w.xi_g, w.s_g, w.su_g, w.sd_g, w.w_g, w.w_gi, w.GW_g, w.GV_g)


def observer_rates(N, n, C, m, c_eta, c_xt, beta1, adapt,
                   fkind, fgw, fgv, fon, fb2, fden, fmode, fG, fvon, fvb2, fvden, fvmode, fvG,
                   kind, gwg, gvg, gon, gb2, gden, gmode, gG, gvon, gvb2, gvden, gvmode, gvG,
                   xh, W_f, V_f, W_g, V_g, yy, uu, eta, xf, dxh, dW_f, dV_f, dW_g, dV_g,
                   xt, e, d, tn, xi_f, s_f, sd_f, wrow_f, GW_f, GV_f,
                   xi_g, sg, sgu, sd_g, wg, wgi, GWg, GVg):
    """``dnn_observer_derivative`` on the arrays: ``ObserverParams`` (the f layer's
    ``LayerParams`` prefixed ``f``, the g networks' ``GNetworks`` with their projections as
    ``project_into``'s arguments), the views and ``ObserverWork`` (the f layer's scratch
    suffixed ``_f``) unpacked."""
    nx = N * n
    L1 = sg.shape[1]
    observer_xtilde(N, n, C, xh, yy, d, xt)
    add_into(xt, xf, e)
    copy_into(dxh[:nx - n], xh[n:])
    acc = dxh[nx - n:]
    sigma_into(fkind, V_f, xh, xi_f, s_f)                # W_f^T sigma(V_f^T xhat)
    dot_into(s_f, W_f, acc)
    for i in range(m):                                     # sum_i W_gi^T sigma_gi u_i
        dot_into(xh, V_g[i * nx:(i + 1) * nx], xi_g)
        activation_into(kind, xi_g, sg[i])
        scale_into(sg[i], uu[i], sgu[i * L1:(i + 1) * L1])
    dot_into(sgu, W_g, tn)
    for i in range(n):                                     # v of (4-12)
        a = acc[i] + tn[i]
        a += c_eta[i] * eta[i]
        a += c_xt[i] * xt[i]
        acc[i] = a + sgn(e[i]) * beta1[i]
    if adapt == 0:
        dW_f.fill(0.0)
        dV_f.fill(0.0)
        dW_g.fill(0.0)
        dV_g.fill(0.0)
        return
    rates_into(fkind, fgw, fgv, fon, fb2, fden, fmode, fG, fvon, fvb2, fvden, fvmode, fvG,
               W_f, V_f, xh, e, dW_f, dV_f, s_f, sd_f, wrow_f, GW_f, GV_f)     # W_f', V_f'
    outer_rows_into(sgu, e, gwg, dW_g)                     # W_gi' = proj[Gw sigma_gi u_i e^T]
    dot_into(W_g, e, wg)
    for i in range(m):                                     # V_gi' = proj[Gv xhat u_i ...]
        r0, r1 = i * nx, (i + 1) * nx
        activation_slope_from(kind, sg[i][1:], sd_g)       # at the sigma_gi of v above
        mul_into(wg[i * L1 + 1:(i + 1) * L1], sd_g, wgi)
        scale_into(wgi, uu[i], wgi)
        dVi = dV_g[r0:r1]
        outer_rows_into(xh, wgi, gvg, dVi)
        project_into(V_g[r0:r1], dVi, gvon, gvb2, gvden, gvmode, gvG, GVg)
        project_into(W_g[i * L1:(i + 1) * L1], dW_g[i * L1:(i + 1) * L1], gon, gb2, gden, gmode,
                     gG, GWg)


def _proj_bound(block: Block, value):
    if value is None or (isinstance(value, str) and value.strip().lower() in ("none", "off")):
        return None
    try:
        b = float(value)          # YAML numbers arrive as numbers; the param is passed raw
    except (TypeError, ValueError) as err:
        raise block.param_error("proj_bound", f"must be a positive number or none, got "
                                              f"{value!r}") from err
    if not b > 0:
        raise block.param_error("proj_bound", f"must be positive (or none), got {b}")
    return b


class DNNObserver(Block):
    """Robust DNN observer of x2 = x1' (order 2) or x_N (order N) from the measured output.

    Equations
    ---------
    (4-9), (4-12), (4-18); order N: (4-37)-(4-40). With xhat = [xhat_1; ...; xhat_N]:

        xhat_j' = xhat_{j+1}  (j < N),
        xhat_N' = W_f^T sigma_f + sum_i W_gi^T sigma_gi u_i + v,
        v = -[gamma K + 2 alpha] eta + (gamma - alpha^2) xt + beta1 sgn(xt + xtilde_f),
        sigma_f = sigma(V_f^T xhat), sigma_gi = sigma(V_gi^T xhat),  K = k + alpha,
        W_f'  = proj[Gw_f sigma_f e^T],            V_f'  = proj[Gv_f xhat e^T W_f^T sigma_f'],
        W_gi' = proj[Gw_g sigma_gi u_i e^T],       V_gi' = proj[Gv_g xhat u_i e^T W_gi^T sigma_gi'],
        e = xt + xtilde_f,

    each proj taken in the metric of its gain (blocks/nn.py),

    where xt = xtilde_{N-1} of (4-40) (xt = x1 - xhat1 for N = 2), and V_f = [V_f1; ...; V_fN]
    stacks the per-state input weights of (4-18) (Gv block-diagonal, so the stacked law is exactly
    the set of laws V_fj' = proj[Gv xhat_j e^T W_f^T sigma_f']).

    Ports
    -----
    y : ((N-1) n,) measured [x1; ...; x_{N-1}] (rad for N = 2).
    u : (m,) control input (N m).
    eta : (n,) filter output eta (from ``dynamic_filter.eta``).
    xtilde_f : (n,) filter output xtilde_f (from ``dynamic_filter.xtilde_f``).
    xhat : (N n,) all state estimates.  xhat1 : (n,) rad, position estimate.
    dxhat : (n,) rad/s, the velocity estimate xhat_2 (= xhat1').
    xtilde : (n,) the filter-driving error xtilde_{N-1} (direct feedthrough of y); wire it to
    the filter's ``xtilde`` input.
    weights : (nw,) all weight estimates flattened [W_f, V_f, W_g, V_g] (C order), for drift
    metrics; sizes: W_f (L_f+1) n, V_f N n L_f, W_g m (L_g+1) n, V_g m N n L_g.

    States
    ------
    xhat : (N n,).  W_f : (L_f+1, n).  V_f : (N n, L_f).  W_g : (m (L_g+1), n), rows block i is
    W_gi.  V_g : (m N n, L_g), rows block i is V_gi = [V_gi1; ...; V_giN].

    Parameters
    ----------
    n : int, output dimension (2).  m : int, input dimension (2).  order : int N >= 2 (2).
    L_f, L_g : int >= 1, hidden neurons of the f and of each g_i network (4.6: 7).
    activation : str, ``sigmoid`` or ``tanh``.
    k, alpha, gamma, beta1 : scalar or (n,), positive (4.6: 7, 7, 8, 6); k and alpha must equal
    those of the block driving ``eta`` / ``xtilde_f`` (alpha is alpha_{N-1} for order N;
    ``couplings``, checked when the diagram is compiled).
    alpha_chain : list of N-2 scalars or (n,) vectors, positive, alpha_1 ... alpha_{N-2} of (4-40).
    gamma_wf, gamma_wg : scalar or (L+1,) diagonal of Gamma_wf, Gamma_wgi (4.6: 3 I_8).
    gamma_vf, gamma_vg : scalar or (n,) diagonal of Gamma_vfj, Gamma_vgij (4.6: 3 I_2), the
    same for every j.
    adapt : bool, False freezes all weights at their initial values.
    proj_bound : positive float or none, Frobenius bound of each weight matrix (W_f, V_f, each
    W_gi, each V_gi), boundary layer 0.1 bound; none switches proj off.
    w_init : [lo, hi], uniform initial weights (4.6: [-1, 1]; [0, 0] removes the network).
    xhat0 : (N n,) initial state estimate (0).

    Choices
    -------
    * Velocity estimate: the state xhat_2 (port ``dxhat``), as in (4-9).
    * Order N >= 3 (``order``): (4-40) prints xtilde_i with hats (xhat_{i-1}' + ...), which is
      not an error signal; read as tildes (xtilde_i = xtilde_{i-1}' + alpha_{i-1} xtilde_{i-1} +
      xtilde_{i-2}) it needs x_2 ... x_{N-1}, consistent with the text's remark that xtilde_1 ...
      xtilde_{N-1} are measurable and only x_N is not. So for order N the block measures
      y = [x1; ...; x_{N-1}] and estimates x_N; xtilde_{N-1} = sum_j C_j (x_j - xhat_j) with the
      coefficients C_j of the recursion computed once. For N = 2 this is exactly (4-4).
    * Weight initialisation: U[w_init] drawn from the diagram's ``rng`` in ``start()`` in the
      order W_f, V_f, W_g, V_g (C order), so runs repeat bit for bit for a seed.
    * proj: ``blocks.nn.SmoothProjection`` on every weight matrix separately (``proj_bound``),
      in the metric of that matrix's (diagonal) gain, so that ||W|| <= bound + 0.1 bound and
      tr(W~^T Gamma^-1 (tau - proj tau)) <= 0 hold for unequal diagonal gains too (the
      Euclidean projection of Gamma tau is sound only for Gamma = g I; for the gains of 4.6
      both are the same map); ``start()`` refuses a bound smaller than an initial weight norm.
    * The filter is a separate ``dynamic_filter`` block (4.6's block diagram); its k, alpha must
      match this block's: (4-10) differentiates the filter and (4-12)/(4-13) cancel its terms
      with this block's k, alpha (``couplings`` refuse a mismatch; the bundled diagram writes
      them once under ``parameters:``).
    """

    in_ports = {"y": Port("ny"), "u": Port("m", "N*m"),
                "eta": Port("n"), "xtilde_f": Port("n")}
    out_ports = {"xhat": Port("nx"), "xhat1": Port("n", "rad"), "dxhat": Port("n", "rad/s"),
                 "xtilde": Port("n"), "weights": Port("nw")}
    states = {"xhat": "nx", "W_f": ("Lf1", "n"), "V_f": ("nx", "L_f"),
              "W_g": ("mLg1", "n"), "V_g": ("mnx", "L_g")}
    feedthrough = {"xtilde": ("y",)}
    #: the filter driving eta / xtilde_f must use the same gains (issue 14 couplings)
    couplings = {"eta": ("k", "alpha"), "xtilde_f": ("k", "alpha")}
    coupling_reasons = {p: "(4-10) differentiates the filter (4-6)-(4-8) and v of (4-12) cancels "
                           "its terms in (4-13) only with the same k and alpha"
                        for p in couplings}
    #: weight states, in the order they are drawn at start and laid out in ``weights``
    _weights = ("W_f", "V_f", "W_g", "V_g")

    def __init__(self, *, n: int = 2, m: int = 2, order: int = 2, L_f: int = 7, L_g: int = 7,
                 activation: str = "sigmoid", k=7.0, alpha=7.0, gamma=8.0, beta1=6.0,
                 alpha_chain=(), gamma_wf=3.0, gamma_wg=3.0, gamma_vf=3.0, gamma_vg=3.0,
                 adapt: bool = True, proj_bound: float | str | None = 10.0,
                 w_init=(-1.0, 1.0), xhat0=0.0):
        self.n = n = as_int(self, "n", n, 1)
        self.m = m = as_int(self, "m", m, 1)
        self.order = N = as_int(self, "order", order, 2)
        self.L_f = as_int(self, "L_f", L_f, 1)
        self.L_g = as_int(self, "L_g", L_g, 1)
        if activation not in ACTIVATIONS:
            raise self.param_error("activation", f"must be one of {ACTIVATIONS}, "
                                                 f"got {activation!r}")
        self.activation = activation
        self.nx, self.ny = N * n, (N - 1) * n
        self.Lf1, self.mLg1, self.mnx = self.L_f + 1, m * (self.L_g + 1), m * N * n
        self.nw = (self.Lf1 * n + self.nx * self.L_f + self.mLg1 * n + self.mnx * self.L_g)
        self.k, self.alpha, self.gamma, self.beta1 = self._positive_gains(
            k=k, alpha=alpha, gamma=gamma, beta1=beta1)
        chain = [] if np.size(alpha_chain) == 0 else list(np.asarray(alpha_chain, dtype=float))
        if len(chain) != N - 2:
            raise self.param_error("alpha_chain", f"needs order - 2 = {N - 2} gains "
                                                  f"(alpha_1 ... alpha_(N-2)), got {len(chain)}")
        self.alpha_chain = [as_gain_vector(self, "alpha_chain", a, n) for a in chain]
        for a in self.alpha_chain:
            require_positive(self, "alpha_chain", a)
        self.gwf = self._gain_col(gamma_wf, "gamma_wf", self.Lf1)
        self.gwg = np.tile(self._gain_col(gamma_wg, "gamma_wg", self.L_g + 1), (m, 1))
        self.gvf = np.tile(self._gain_col(gamma_vf, "gamma_vf", n), (N, 1))
        self.gvg = self.gvf.copy() if gamma_vg is None else np.tile(
            self._gain_col(gamma_vg, "gamma_vg", n), (N, 1))
        self._weight_options(adapt, proj_bound, w_init)
        # one projection per weight matrix of the g networks, in the metric of its gain (row
        # scalings); the f network's are in its AdaptiveLayer
        self._proj_wg = self.proj.in_metric(self.gwg[:self.L_g + 1], (self.L_g + 1, n))
        self._proj_vg = self.proj.in_metric(self.gvg[:self.nx], (self.nx, self.L_g))
        self.xhat0 = as_array(self, "xhat0", xhat0, (self.nx,))
        # derived constants of (4-12)/(4-38) and the xtilde_{N-1} recursion of (4-40)
        K = self.k + self.alpha
        self._c_eta = -(self.gamma * K + 2.0 * self.alpha)
        self._c_xt = self.gamma - self.alpha * self.alpha
        self._C = self._chain_coefficients()              # (N-1, n)
        self._f = AdaptiveLayer(self.L_f, activation, self.gwf, self.gvf, self.proj, n)
        self._scratch(n)
        Lg = self.L_g
        act_g = Activation(Lg, activation)
        self.kernel_params = ObserverParams(
            N=N, n=n, C=self._C, m=m, c_eta=self._c_eta, c_xt=self._c_xt, beta1=self.beta1,
            adapt=int(self.adapt), f=self._f.lp,
            g=GNetworks(kind=act_g.code, gw=self.gwg, gv=self.gvg, qw=self._proj_wg.q,
                        qv=self._proj_vg.q))
        self.kernel_work = ObserverWork(
            xt=self._xt, e=self._e, d=self._d, tn=self._tn, f=self._f.lw, xi_g=np.empty(Lg),
            s_g=np.empty((m, Lg + 1)), su_g=np.empty(m * (Lg + 1)), sd_g=np.empty(Lg),
            w_g=np.empty(self.mLg1), w_gi=np.empty(Lg), GW_g=self._proj_wg.scratch,
            GV_g=self._proj_vg.scratch)

    kernels = Kernels(output=dnn_observer_output, derivative=dnn_observer_derivative)

    def _scratch(self, n: int) -> None:
        """Scratch of the error terms (shared with the subclasses)."""
        self._xt = np.empty(n)
        self._e = np.empty(n)
        self._d = np.empty(self.ny)
        self._tn = np.empty(n)

    def _positive_gains(self, **gains) -> list[np.ndarray]:
        """Per-channel gains (scalar, (n,) or diag), each checked positive, in the order given."""
        out = []
        for name, val in gains.items():
            out.append(as_gain_vector(self, name, val, self.n))
            require_positive(self, name, out[-1])
        return out

    def _weight_options(self, adapt, proj_bound, w_init) -> None:
        """``adapt``, ``proj_bound`` (the projection) and ``w_init`` = [lo, hi]."""
        self.adapt = bool(adapt)
        self.proj = SmoothProjection(_proj_bound(self, proj_bound))
        wi = np.asarray(w_init, dtype=float)
        if wi.shape != (2,) or wi[0] > wi[1]:
            raise self.param_error("w_init", f"must be [lo, hi] with lo <= hi, got {w_init!r}")
        self.w_init = wi

    def _gain_col(self, value, name, size):
        g = as_gain_vector(self, name, value, size)
        require_positive(self, name, g)
        return g.reshape(size, 1)

    def _chain_coefficients(self) -> np.ndarray:
        """C with xtilde_{N-1} = sum_j C[j] * (x_{j+1} - xhat_{j+1}), from the tilde reading of
        (4-40): c_1 = e_1, c_2 = shift(c_1) + a_1 c_1, c_i = shift(c_{i-1}) + a_{i-1} c_{i-1}
        + c_{i-2} (shift: d/dt maps (x_j - xhat_j) to (x_{j+1} - xhat_{j+1}))."""
        N, n = self.order, self.n
        c = [np.zeros((N, n)) for _ in range(N)]
        c[1][0] = 1.0
        for i in range(2, N):
            sh = np.zeros((N, n))
            sh[1:] = c[i - 1][:-1]
            c[i] = sh + self.alpha_chain[i - 2] * c[i - 1] + (c[i - 2] if i >= 3 else 0.0)
        C = c[N - 1]
        if np.any(C[N - 1] != 0):        # would need x_N: cannot happen by construction
            raise RuntimeError("xtilde_{N-1} depends on x_N")
        return C[:N - 1].copy()

    def _proj_parts(self, w: dict) -> list:
        """The matrices that proj bounds one by one: W_f, V_f and each W_gi, V_gi."""
        return [w["W_f"], w["V_f"]] + np.split(w["W_g"], self.m) + np.split(w["V_g"], self.m)

    # ---------------------------------------------------------------- runtime
    def start(self, t0, rng):
        """xhat(0) and U[w_init] weights drawn in ``_weights`` order (C order each)."""
        lo, hi = self.w_init
        shapes = self.state_shapes()
        w = {k: rng.uniform(lo, hi, shapes[k]) for k in self._weights}
        require_inside(self, self.proj, self._proj_parts(w), "w_init")
        return {"xhat": self.xhat0.copy(), **w}
