"""DNN identifiers: the robust multi-layer dynamic neural network of chapter 3 (Figure 3-2)."""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .base import (Block, Kernels, Port, as_array, as_gain_vector, as_positive_floats,
                   format_value, require_hurwitz, require_positive)
from .kernelops import copy_into, dot_into, outer_into
from .nn import SmoothProjection, hidden_layer, require_inside
from .nnkernels import activation_into, activation_slope_into, project_rate
from .plants import robot_mass_matrix


# ------------------------------------------------------------------ kernels (see blocks.base)
def dnn_identifier_output(t, x, u, y, p, w):
    """xhat, xtilde = x - xhat, W_hat, V_hat."""
    xh, W, V = x
    yxh, yxt, yW, yV = y
    xm = u[0]
    copy_into(yxh, xh)
    np.subtract(xm, xh, yxt)
    copy_into(yW, W)
    copy_into(yV, V)


class IdentifierParams(NamedTuple):
    """``p`` of ``dnn_identifier``'s kernels: the robust gain ``beta``, ``k`` used when
    ``use_k`` (0/1), ``As``, the robot's ``p1``, ``p2``, ``p3``, the activation ``kind``,
    the gains Gamma_w, Gamma_v as a number ``gws``/``gvs`` (0: the matrix ``Gw``/``Gv``) and
    the projections' ``qw``, ``qv``."""

    beta: Any
    k: Any
    use_k: int
    As: Any
    p1: float
    p2: float
    p3: float
    kind: int
    gws: float
    Gw: Any
    gvs: float
    Gv: Any
    qw: Any
    qv: Any


class IdentifierWork(NamedTuple):
    """``w`` (scratch): ``xt``, ``tmp4`` (4), ``xi``, ``sig`` (L+1), ``f`` (2), ``we``
    (L+1), ``xis``, ``d`` (L), ``tw`` (L+1, 2), ``tv`` (4, L), the activation's ``sc`` and
    the projections' ``GW_w``, ``GW_v``."""

    xt: Any
    tmp4: Any
    xi: Any
    sig: Any
    f: Any
    we: Any
    xis: Any
    d: Any
    tw: Any
    tv: Any
    sc: Any
    GW_w: Any
    GW_v: Any


def gained_outer(a, b, g, G, tmp, out):
    """out = Gamma a b^T with Gamma = g I (a number g > 0) or the matrix G (g = 0; ``tmp``
    scratch of out's shape)."""
    if g == 0.0:
        outer_into(a, b, tmp)
        dot_into(G, tmp, out)
    else:
        outer_into(a, b, out)
        if g != 1.0:
            np.multiply(out, g, out)


def dnn_identifier_derivative(t, x, u, dx, p, w):
    """(3-2) with (3-11) (see ``DNNIdentifier``): xhat' and the projected weight laws.
    A gain given as one number ``gws``/``gvs`` (0: the matrix ``Gw``/``Gv`` instead)."""
    beta, k, use_k, As, p1, p2, p3 = p.beta, p.k, p.use_k, p.As, p.p1, p.p2, p.p3
    kind, gws, Gw, gvs, Gv, qw, qv = p.kind, p.gws, p.Gw, p.gvs, p.Gv, p.qw, p.qv
    xt, tmp4, xi, sig, f, we, xis = w.xt, w.tmp4, w.xi, w.sig, w.f, w.we, w.xis
    d, tw, tv, sc, GWw, GWv = w.d, w.tw, w.tv, w.sc, w.GW_w, w.GW_v
    xh, W, V = x
    xm, uu, xs = u
    dxh, dW, dV = dx
    np.subtract(xm, xh, xt)
    dot_into(xh, V, xi)                             # As xhat + B (W^T sigma + M^-1 u) + ...
    activation_into(kind, xi, sig)
    dot_into(sig, W, f)
    m11, m12, m22 = robot_mass_matrix(float(xm[1]), p1, p2, p3)
    u1, u2 = uu.tolist()
    f1, f2 = f.tolist()
    det = m11 * m22 - m12 * m12
    np.sign(xt, dxh)
    np.multiply(dxh, beta, dxh)
    if use_k:
        np.multiply(k, xt, tmp4)
        np.add(dxh, tmp4, dxh)
    dot_into(As, xh, tmp4)
    np.add(dxh, tmp4, dxh)
    dxh[2] += f1 + (m22 * u1 - m12 * u2) / det
    dxh[3] += f2 + (m11 * u2 - m12 * u1) / det
    e = xt[2:]                                      # B^T xtilde
    gained_outer(sig, e, gws, Gw, tw, dW)          # W' = proj[Gamma_w sigma (B^T xt)^T]
    project_rate(W, dW, qw, GWw)
    dot_into(W, e, we)                              # V' = proj[Gamma_v x* (...)^T]
    dot_into(xs, V, xis)
    activation_slope_into(kind, xis, sc, d)
    np.multiply(d, we[1:], d)
    gained_outer(xs, d, gvs, Gv, tv, dV)
    project_rate(V, dV, qv, GWv)


def _gain_matrix(block: Block, param: str, value, n: int) -> tuple[float | None, np.ndarray]:
    """A symmetric positive-definite adaptation gain: scalar, diagonal or full (n, n).

    Returns ``(scalar, matrix)``; ``scalar`` is set when the gain is a multiple of the identity
    (then the block multiplies by a float instead of a matrix product)."""
    G = as_array(block, param, value, (n, n))
    if not np.allclose(G, G.T):
        raise block.param_error(param, "must be symmetric")
    if np.any(np.linalg.eigvalsh(G) <= 0):
        raise block.param_error(param, "must be positive definite")
    g0 = float(G[0, 0])
    scalar = g0 if np.array_equal(G, g0 * np.eye(n)) else None
    return scalar, G


def _projection(block: Block, param: str, value, eps) -> tuple[SmoothProjection, SmoothProjection]:
    """``proj_bound``: None / "none" (off), one positive bound for both W and V, or [bw, bv].

    The parameter is annotated with ``str`` so the runner passes it raw (``none`` is not an
    expression); numeric strings are accepted too."""
    if value is None or (isinstance(value, str) and value.strip().lower() in ("none", "off")):
        return SmoothProjection(None), SmoothProjection(None)
    try:
        b = np.atleast_1d(np.asarray(float(value) if isinstance(value, str) else value,
                                     dtype=float))
    except (TypeError, ValueError) as err:
        raise block.param_error(param, f"must be none, a positive number or [bound_W, bound_V], "
                                       f"got {value!r}") from err
    if b.shape not in ((1,), (2,)) or not np.all(np.isfinite(b)):
        raise block.param_error(param, f"must be none, a positive number or [bound_W, bound_V], "
                                       f"got {value!r}")
    require_positive(block, param, b)
    bw, bv = (float(b[0]), float(b[-1]))
    return SmoothProjection(bw, eps), SmoothProjection(bv, eps)


def warn_if_not_dissipative(block: Block) -> None:
    """Warn unless x~^T As x~ <= 0 for all x~ (As + As^T negative semidefinite), the bound the
    proof of Theorem 3.1 uses at (3-38)-(3-39); for As = [[0, I], [A1, A2]] that is A1 = -I
    and A2 + A2^T <= 0."""
    why = ("x~^T As x~ is then positive for some x~, but the proof of Theorem 3.1 bounds it by "
           "lambda_min{As} ||x~||^2 <= 0 at (3-38)-(3-39), which for As = [[0, I], [A1, A2]] "
           "needs A1 = -I and A2 + A2^T <= 0 (Hurwitz is not enough); the run goes on outside "
           "that argument")
    if not np.array_equal(block.A1, -np.eye(2)):
        block.param_warning("A1", f"= {format_value(block.A1)} is not -I: {why}")
    elif np.linalg.eigvalsh(block.A2 + block.A2.T).max() > 0:
        block.param_warning("A2", f"= {format_value(block.A2)} has A2 + A2^T not negative "
                                  f"semidefinite: {why}")


class DNNIdentifier(Block):
    """Robust multi-layer DNN identifier of the two-link robot (section 3.5 form of (3-3)).

    Equations
    ---------
    Section 3.5 / (3-3), (3-4), (3-11), with x = [q; q'] in R^4, B = [0_2; I_2]:

        xhat' = As xhat + B W^T sigma(V^T xhat) + B M(x)^-1 u + k xtilde + beta sgn(xtilde),
        xtilde = x - xhat,
        W'    = proj_Gw[ Gamma_w sigma(V^T xhat) (B^T xtilde)^T ],               (L+1) x 2
        V'    = proj_Gv[ Gamma_v x* (B^T xtilde)^T W^T sigma'(V^T x*) ],           4 x L

    with As = [[0, I], [A1, A2]], sigma = [1; s(.)] (bias row, blocks/nn.py), sigma' its
    (L+1) x L Jacobian, M(q) the robot inertia matrix of (3-43) (known, section 3.5), and
    proj_G the projection of blocks/nn.py in the metric of the gain G (for G = g I it is
    g proj[.] of (3-11)).

    Ports
    -----
    x : (4,) [rad, rad, rad/s, rad/s], measured plant state [q; q'].
    u : (2,) N m, applied joint torques.
    x_star : (4,) [rad, rad/s], the bounded "sample state" x* of (3-11) (wire x_d).
    xhat : (4,) identifier state.  xtilde : (4,) x - xhat (feedthrough from x).
    W_hat : (L+1, 2) output-layer estimate.  V_hat : (4, L) hidden-layer estimate.

    States
    ------
    xhat : (4,).  W_hat : (L+1, 2).  V_hat : (4, L).

    Parameters
    ----------
    L : int, number of hidden neurons (15).
    activation : "sigmoid" or "tanh".
    A1, A2 : (2, 2) 1/s^2, 1/s (scalar / diagonal accepted): the lower block row of As;
        As must be Hurwitz (checked); A1 != -I or A2 + A2^T not negative semidefinite is
        accepted with a warning (Choices).
    beta : (4,) sliding-mode gains (section 3.5: diag(1, 1, 30, 35)), non-negative.
    k : (4,) linear feedback gain on xtilde of (3-3), non-negative (default 0: dropped).
    gamma_w : (L+1, L+1) SPD adaptation gain of W (scalar / diagonal accepted).
    gamma_v : (4, 4) SPD adaptation gain of V (scalar / diagonal accepted).
    proj_bound : Frobenius-ball radius of proj(.) for W and V (one number or [bW, bV]);
        ``none`` switches the projection off; the initial weights must lie inside (checked at
        start).  proj_eps : boundary layer (default 0.1 bound).
    weight_init : [lo, hi], weights drawn uniformly from the ``rng`` given to ``start``.
    p1, p2, p3 : kg m^2, the (known) inertia parameters of M(q).
    xhat0 : (4,) initial identifier state.

    Choices
    -------
    * Transposes: (3-3) and section 3.5 print ``W sigma`` with W in R^{N x n}, while (3-5),
      (3-16) and the update law (3-11) (W' = sigma xtilde^T, N x n) need ``W^T sigma``; this block
      uses W^T sigma everywhere, W_hat being (L+1) x 2 (bias row first). Not a YAML option.
    * With B present the identification error that drives the weights is B^T xtilde (the
      velocity part of xtilde): x~^T B W~^T sigma = tr(W~^T sigma (B^T x~)^T). Hence W' is
      (L+1) x 2 and V' is 4 x L, so Gamma_v must be 4 x 4 (the text's Gamma_v = I_2 cannot
      multiply V); ``gamma_v: 1`` gives I_4. Gamma_w = I_15 of the text becomes I_{L+1}
      (bias row), ``gamma_w``.
    * x* is an input port (the diagram wires x_d, the natural bounded choice), ``x_star``.
    * A1, A2 are not given in the text: default A1 = -I, A2 = -2I (both joints s^2 + 2s + 1,
      As eigenvalues all -1), ``A1``/``A2``. The controller must use the same As (its
      ``couplings`` check it).
    * The proof of Theorem 3.1 bounds x~^T As x~ by lambda_min{As} ||x~||^2 (3-38)-(3-39), i.e.
      it needs x~^T As x~ <= 0 for every x~ (As + As^T negative semidefinite). With the zero
      upper-left block of As = [[0, I], [A1, A2]], x~^T As x~ = x~2^T (I + A1) x~1 +
      x~2^T A2 x~2, which is positive for some x~ unless A1 = -I and A2 + A2^T <= 0; Hurwitz
      alone does not give it. Other A1, A2 are accepted (they are valid identifiers) with a
      warning that the Lyapunov argument no longer applies. Even at A1 = -I the bound is only
      semidefinite (the position part of x~ gets no -lambda ||x~||^2 term; the sgn term and
      the velocity coupling carry it in the simulation).
    * Section 3.5 drops the k xtilde term of (3-3): ``k`` defaults to 0 (kept as a parameter).
    * No disturbance tau_d is given for this study: the identifier has no tau_d input and the
      diagram leaves the plant's tau_d unconnected.
    * proj(.) is the Frobenius-ball projection of blocks/nn.py in the metric of the gain,
      proj_G[G y], separately for W and V. (3-11) prints G proj[y]: equal for G = g I, but for
      another SPD G the G-image of a projected rate can point outwards (||W|| then leaves the
      ball) and the Lyapunov inequality tr(W~^T G^-1 (tau - proj tau)) <= 0 fails; proj_G keeps
      both for any SPD G. The default bound 10 is well above the norms of the Figure 3-2 run
      (||W|| ~ 0.32, ||V|| ~ 0.45 from start to end: at the text's gains the sliding-mode term
      does the identifying), so the nominal run is unaffected; ``proj_bound: none`` switches it
      off.
    * Weights are drawn in ``start`` as W (row-major, (L+1) x 2) then V (4 x L) from the run's
      ``rng``, uniform on ``weight_init`` (text: U[-0.1, 0.1]); x̂(0) = ``xhat0`` (text: 0).
    * sgn(0) = 0 (numpy sign).
    """

    in_ports = {"x": Port(4, "rad|rad/s"), "u": Port(2, "N*m"),
                "x_star": Port(4, "rad|rad/s")}
    out_ports = {"xhat": Port(4, "rad|rad/s"), "xtilde": Port(4, "rad|rad/s"),
                 "W_hat": Port(("L1", 2)), "V_hat": Port((4, "L"))}
    states = {"xhat": 4, "W_hat": ("L1", 2), "V_hat": (4, "L")}
    feedthrough = {"xtilde": ("x",)}
    kernels = Kernels(output=dnn_identifier_output, derivative=dnn_identifier_derivative)

    def __init__(self, *, L: int = 15, activation: str = "sigmoid", A1=-1.0, A2=-2.0,
                 beta=(1.0, 1.0, 30.0, 35.0), k=0.0, gamma_w=1.0, gamma_v=1.0,
                 proj_bound: float | list | str | None = 10.0, proj_eps=None, weight_init=(-0.1, 0.1),
                 p1: float = 3.473, p2: float = 0.196, p3: float = 0.242, xhat0=(0, 0, 0, 0)):
        self.act = hidden_layer(self, L, activation)
        self.L, self.activation = self.act.L, self.act.kind
        self.L1 = self.L + 1
        self.A1 = as_array(self, "A1", A1, (2, 2))
        self.A2 = as_array(self, "A2", A2, (2, 2))
        self.As = np.block([[np.zeros((2, 2)), np.eye(2)], [self.A1, self.A2]])
        require_hurwitz(self, "A1", self.As)
        warn_if_not_dissipative(self)
        self.beta = as_gain_vector(self, "beta", beta, 4)
        require_positive(self, "beta", self.beta, strict=False)
        self.k = as_gain_vector(self, "k", k, 4)
        require_positive(self, "k", self.k, strict=False)
        self._use_k = bool(np.any(self.k))
        self._gw, self.gamma_w = _gain_matrix(self, "gamma_w", gamma_w, self.L1)
        self._gv, self.gamma_v = _gain_matrix(self, "gamma_v", gamma_v, 4)
        if proj_eps is not None:
            require_positive(self, "proj_eps", proj_eps)
        pw, pv = _projection(self, "proj_bound", proj_bound, proj_eps)
        self.proj_w = pw.in_metric(self.gamma_w, (self.L1, 2))
        self.proj_v = pv.in_metric(self.gamma_v, (4, self.L))
        wi = np.asarray(weight_init, dtype=float)
        if wi.shape != (2,) or not wi[0] <= wi[1] or not np.all(np.isfinite(wi)):
            raise self.param_error("weight_init", f"must be an interval [lo, hi], got {weight_init!r}")
        self.weight_init = (float(wi[0]), float(wi[1]))
        self.p1, self.p2, self.p3 = as_positive_floats(self, p1=p1, p2=p2, p3=p3)
        if p1 * p2 - p2 * p2 - p3 * p3 <= 0:
            raise self.param_error("p1", "with p2, p3 makes M(q) singular for some q")
        self.xhat0 = as_array(self, "xhat0", xhat0, (4,))
        # scratch (never reallocated)
        L, L1 = self.L, self.L1
        self._xt = np.empty(4)
        self._tmp4 = np.empty(4)
        self._xi = np.empty(L)
        self._sig = np.empty(L1)
        self._f = np.empty(2)
        self._we = np.empty(L1)
        self._xis = np.empty(L)
        self._d = np.empty(L)
        self._tw = np.empty((L1, 2))
        self._tv = np.empty((4, L))
        self.kernel_params = IdentifierParams(
            beta=self.beta, k=self.k, use_k=int(self._use_k), As=self.As, p1=self.p1,
            p2=self.p2, p3=self.p3, kind=self.act.code, gws=self._gw or 0.0, Gw=self.gamma_w,
            gvs=self._gv or 0.0, Gv=self.gamma_v, qw=self.proj_w.q, qv=self.proj_v.q)
        self.kernel_work = IdentifierWork(
            xt=self._xt, tmp4=self._tmp4, xi=self._xi, sig=self._sig, f=self._f, we=self._we,
            xis=self._xis, d=self._d, tw=self._tw, tv=self._tv, sc=self.act._s,
            GW_w=self.proj_w.scratch, GW_v=self.proj_v.scratch)

    def start(self, t0, rng):
        lo, hi = self.weight_init
        W0 = rng.uniform(lo, hi, (self.L1, 2))
        V0 = rng.uniform(lo, hi, (4, self.L))
        require_inside(self, self.proj_w, [W0], "weight_init")
        require_inside(self, self.proj_v, [V0], "weight_init")
        return {"xhat": self.xhat0.copy(), "W_hat": W0, "V_hat": V0}
