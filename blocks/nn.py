"""Neural-network pieces shared by the DNN identifier, observers and controllers.

* ``sigma(xi)`` = [1, s(xi_1) ... s(xi_L)]: activation with a bias row (size L+1);
* ``sigma_jac(xi)`` = d sigma / d xi, the (L+1) x L Jacobian whose first row is zero;
* ``hidden_layer(block, L, activation)``: the checked ``L``/``activation`` parameters of a block;
* ``SmoothProjection``: the projection proj(.) of refs [88], [89] onto a Frobenius-norm ball
  with a boundary layer, taken in the metric of the adaptation gain (sound for any SPD gain),
  used in (3-11), (4-18), (5-9), (6-11) to keep weight estimates bounded;
* ``require_inside(block, proj, mats)``: initial weights must start inside the ball;
* ``AdaptiveLayer``: the network W^T sigma(V^T z) with the gradient-type weight laws shared by
  the DNN observers of chapters 4 and 5 ((4-18) for W_f, V_f and (5-9)).

All functions write into preallocated arrays (``out=``) so blocks can call them per step without
allocating; the math is in the kernels of ``nnkernels.py`` (both backends run it), which these
classes call with their ``q`` / ``lp``, ``lw`` tuples.
"""
from __future__ import annotations

import numpy as np

from .nnkernels import (ACTIVATION_KIND, PROJ_FULL, PROJ_IDENTITY, PROJ_ROWS, LayerParams,
                        LayerWork, activation_into,
                        activation_slope_into, layer_forward, layer_rates, layer_sigma,
                        project_rate)

ACTIVATIONS = ("sigmoid", "tanh")
#: the 1 x 1 stand-in for a matrix a kernel does not use (its tuple keeps one type)
_NO_MATRIX = np.zeros((1, 1))


class Activation:
    """sigma(xi) with a bias row and its Jacobian, for ``kind`` in ``ACTIVATIONS`` (the
    kernels ``activation_into`` / ``activation_slope_into`` of nnkernels.py).

    Scratch arrays of size L are kept so ``__call__`` and ``jac`` allocate nothing."""

    def __init__(self, L: int, kind: str = "sigmoid"):
        if kind not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {ACTIVATIONS}, got {kind!r}")
        self.L, self.kind = L, kind
        self.code = ACTIVATION_KIND[kind]
        self._s = np.empty(L)

    def __call__(self, xi: np.ndarray, out: np.ndarray) -> np.ndarray:
        """out[0] = 1, out[1:] = s(xi)."""
        activation_into(self.code, xi, out)
        return out

    def jac_diag(self, xi: np.ndarray, out: np.ndarray) -> np.ndarray:
        """The non-zero part of sigma'(xi): ds_i/dxi_i, length L (the Jacobian is
        [0; diag(out)])."""
        activation_slope_into(self.code, xi, self._s, out)
        return out

    def jac(self, xi: np.ndarray) -> np.ndarray:
        """The full (L+1) x L Jacobian (allocates; for tests and readability)."""
        d = np.empty(self.L)
        self.jac_diag(xi, d)
        return np.vstack([np.zeros(self.L), np.diag(d)])


def hidden_layer(block, L, activation: str) -> Activation:
    """The ``L`` (hidden neurons, a positive integer) and ``activation`` parameters of a DNN
    block, checked (errors are the block's ``ParameterError``): the ``Activation`` they give."""
    if int(L) != L or L < 1:
        raise block.param_error("L", f"must be a positive integer, got {L!r}")
    try:
        return Activation(int(L), activation)
    except ValueError as err:
        raise block.param_error("activation", str(err)) from err


class SmoothProjection:
    """Projection of a weight rate onto the Frobenius ball ||W|| <= bound (+ boundary layer
    ``eps``), taken in the metric of the adaptation gain Gamma, so that it is sound for any
    symmetric positive-definite Gamma (the Gamma-projection of ref [89]'s family).

    With f(W) = (||W||^2 - bound^2) / (eps^2 + 2 eps bound) (0 on the bound, 1 at bound + eps)
    and ``tau`` the unprojected rate (Gamma already applied, tau = Gamma y):

        proj(tau) = tau - min(f, 2) <W, tau> / <W, Gamma W> Gamma W   if f > 0 and <W, tau> > 0,
        proj(tau) = tau                                               otherwise,

    where Gamma W applies the gain to W as the law applies it to y: ``gamma`` None or a scalar
    (Gamma = g I: then Gamma W / <W, Gamma W> = W / ||W||^2 and the gain drops out), a vector or
    an (r, 1) column (diagonal Gamma scaling the rows of W), or an (r, r) matrix (left product).
    For any SPD Gamma:

    * d f(W)/dt = <grad f, proj(tau)> = 2 <W, tau> (1 - min(f, 2)) / (eps^2 + 2 eps bound), so
      f <= 1, i.e. ||W(t)|| <= bound + eps, is invariant (given ||W(0)|| <= bound + eps), and
      past f = 1 (the O(h^p) overshoot of a discrete integrator) the outward part of the rate
      is reversed in proportion to f - 1, which pulls W back; the cap 2 keeps the correction
      within twice the outward part (f = 1 would leave a tangential flow that integration
      error lets creep outwards);
    * Gamma^-1 (tau - proj tau) = c W with c >= 0, so for every ideal W* with ||W*|| <= bound
      and Wt = W* - W: tr(Wt^T Gamma^-1 (tau - proj tau)) = c <W* - W, W>
      <= c ||W|| (||W*|| - ||W||) <= 0 (active only where ||W|| > bound): the inequality the
      Lyapunov analyses of (3-33), (4-18), (5-9), (6-11) need.

    The correction is along Gamma W, not W, and can be as long as about sqrt(cond Gamma) ||tau||
    (cos(W, Gamma W) >= 2 sqrt(cond) / (cond + 1)), so an ill-conditioned Gamma needs a step
    small enough for that speed.

    With Gamma = g I this is g proj[y] of the text's ``Gamma proj[.]`` (3-11) as well as the
    Euclidean proj[Gamma y] of (4-18); for other Gamma those two are not sound (the Euclidean
    projection of Gamma y or the Gamma-image of a projected y can point outwards) and this one
    is. The map is continuous and piecewise smooth in (W, tau), hence locally Lipschitz, but not
    differentiable where f = 0 or <W, tau> = 0 ("smooth" in refs [88], [89] means the boundary
    layer that makes it continuous). ``bound=None`` switches it off (identity).
    """

    def __init__(self, bound: float | None, eps: float | None = None, gamma=None,
                 shape: tuple[int, ...] | None = None):
        if bound is not None and bound <= 0:
            raise ValueError("projection bound must be positive")
        self.bound = bound
        self.eps = (0.1 * bound if eps is None else eps) if bound is not None else 0.0
        if bound is not None:
            self._den = self.eps ** 2 + 2.0 * self.eps * bound
            self._b2 = bound * bound
        self._G, self._full = _metric(gamma)
        #: Gamma W scratch (allocated here when ``shape`` is given, else at first activation)
        self._GW = np.empty(shape) if shape is not None and self._G is not None \
            and bound is not None else None
        mode = PROJ_IDENTITY if self._G is None else (PROJ_FULL if self._full else PROJ_ROWS)
        #: the kernel form (nnkernels.project_rate): (on, bound^2, den, mode, G)
        self.q = (0, 0.0, 1.0, PROJ_IDENTITY, _NO_MATRIX) if bound is None else \
            (1, self._b2, self._den, mode, _NO_MATRIX if self._G is None else self._G)

    @property
    def scratch(self) -> np.ndarray:
        """The Gamma W scratch the kernel gets (a 1 x 1 dummy when none is needed)."""
        return _NO_MATRIX if self._GW is None else self._GW

    def in_metric(self, gamma, shape: tuple[int, ...] | None = None) -> "SmoothProjection":
        """The same ball and boundary layer in the metric of ``gamma`` (for the weight matrix
        of ``shape`` whose law has that gain)."""
        return SmoothProjection(self.bound, self.eps if self.bound is not None else None,
                                gamma, shape)

    def __call__(self, W: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Project the rate ``tau`` (same shape as ``W``) in place and return it."""
        if self.bound is None:
            return tau
        if self._G is not None and (self._GW is None or self._GW.shape != W.shape):
            self._GW = np.empty(W.shape)
        project_rate(W, tau, self.q, self.scratch)
        return tau


def _metric(gamma) -> tuple[np.ndarray | None, bool]:
    """``(G, full)`` for ``SmoothProjection``: G None for a multiple of the identity, an (r, 1)
    column for a diagonal gain (row scaling), or the (r, r) matrix with ``full`` True."""
    if gamma is None:
        return None, False
    G = np.asarray(gamma, dtype=float)
    if G.ndim == 2 and G.shape[0] == G.shape[1] and G.shape[0] > 1:
        if np.array_equal(G, np.diag(np.diag(G))):
            G = np.diag(G).copy()
        else:
            return G.copy(), True
    G = G.reshape(-1, 1)
    if np.all(G == G[0, 0]):
        return None, False
    return G.copy(), False


def require_inside(block, proj: SmoothProjection, mats, init_param: str) -> None:
    """``ParameterError`` on ``proj_bound`` if an initial weight matrix of ``mats`` lies outside
    the ball of ``proj`` (the bound on ||W(t)|| assumes ||W(0)|| <= bound)."""
    b = proj.bound
    if b is None:
        return
    worst = max(float(np.linalg.norm(p)) for p in mats)
    if worst > b:
        raise block.param_error("proj_bound", f"= {b:g} is below the norm {worst:.3g} of an "
                                              f"initial weight matrix; raise it or narrow "
                                              f"{init_param}")


class AdaptiveLayer:
    """One hidden layer W^T sigma(V^T z) and its weight laws, with preallocated scratch.

    With diagonal gains Gw (L+1 rows), Gv (one per row of V) and an error vector e (n,):

        W' = proj[Gw sigma(V^T z) e^T],      V' = proj[Gv z (e^T W^T sigma'(V^T z))],

    the form of (4-18) for the f network (z = xhat, e = xtilde + xtilde_f) and of (5-9)
    (z = [x_d; x_d'], e = xtilde + e + 2 v). ``e^T W^T sigma'`` is (W[1:] e) * s'(xi) since the
    Jacobian is [0; diag(s')]. Each proj is ``proj`` (the ball) in the metric of its matrix's
    gain (``SmoothProjection.in_metric``); for the scalar gains of the text it is the same map
    as Gw proj[.].

    ``sigma``/``forward`` evaluate the network at z and keep xi = V^T z and sigma(xi);
    ``rates`` uses them, so call it after ``sigma(V, z)`` (or ``forward``) at the same z. A
    layer used only forward (a controller's feedforward) takes ``gw = gv = proj = None``.
    """

    def __init__(self, L: int, activation: str, gw: np.ndarray | None, gv: np.ndarray | None,
                 proj: SmoothProjection | None, n: int = 2):
        self.act = Activation(L, activation)
        self.gw, self.gv = gw, gv                       # (L+1, 1), (nz, 1) row scalings
        if proj is not None:                            # W (L+1, n), V (nz, L)
            self.proj_w = proj.in_metric(gw, (L + 1, n))
            self.proj_v = proj.in_metric(gv, (gv.shape[0], L))
        self.xi = np.empty(L)
        self.s = np.empty(L + 1)
        self._sd = np.empty(L)
        self._w = np.empty(L)
        off = SmoothProjection(None)
        pw, pv = (self.proj_w, self.proj_v) if proj is not None else (off, off)
        #: the kernel forms (nnkernels.layer_*): parameters and scratch
        self.lp = LayerParams(kind=self.act.code, gw=_NO_MATRIX if gw is None else gw,
                              gv=_NO_MATRIX if gv is None else gv, qw=pw.q, qv=pv.q)
        self.lw = LayerWork(xi=self.xi, s=self.s, sd=self._sd, wrow=self._w, GW=pw.scratch,
                            GV=pv.scratch)

    def sigma(self, V: np.ndarray, z: np.ndarray) -> np.ndarray:
        """sigma(V^T z) (kept with xi = V^T z for ``rates``)."""
        layer_sigma(V, z, self.lp, self.lw)
        return self.s

    def forward(self, W: np.ndarray, V: np.ndarray, z: np.ndarray, out: np.ndarray) -> np.ndarray:
        """out = W^T sigma(V^T z)."""
        layer_forward(W, V, z, out, self.lp, self.lw)
        return out

    def rates(self, W, V, z, e, dW, dV) -> None:
        """Fill dW, dV with the projected weight laws at the last evaluated z."""
        layer_rates(W, V, z, e, dW, dV, self.lp, self.lw)
