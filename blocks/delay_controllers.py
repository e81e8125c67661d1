"""The predictor-PD output-feedback controller of Chapter 6 for an input-delayed plant (6-22)."""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .base import Block, Kernels, Port, as_array, as_count, as_gain_vector, require_positive
from .kernelops import dot_into


# ------------------------------------------------------------------ kernel data (named)
class PredictorPDParams(NamedTuple):
    """``p`` of ``predictor_pd_controller``: ``alpha``, ``K`` = k + alpha (n), ``B`` and
    its inverse ``B_inv`` (n, n)."""

    alpha: Any
    K: Any
    B: Any
    B_inv: Any


class PredictorPDWork(NamedTuple):
    """``w``: scratch ``s`` = ehat' + alpha ehat and ``z`` = B u (n each)."""

    s: Any
    z: Any


# ------------------------------------------------------------------ kernels (see blocks.base)
def predictor_pd_output(t, x, u, y, p, w):
    """u = -B^-1 K (ehat' + alpha ehat + B ez_past) / (1 + w K), ez = ez_past + w u (6-22).
    ``PredictorPDParams``; ``w`` the scratch ``s``, ``z``."""
    alpha, K, B, B_inv = p.alpha, p.K, p.B, p.B_inv
    s, z = w.s, w.z
    xh, dxh, qd, dqd, past, wt = u
    uu, ez = y
    n = s.shape[0]
    for i in range(n):
        s[i] = (xh[i] - qd[i]) * alpha[i] + dxh[i] - dqd[i]     # ehat' + alpha ehat
    dot_into(B, past, z)
    wk = float(wt[0])
    for i in range(n):
        v = (z[i] + s[i]) * K[i]
        if wk != 0.0:
            v /= wk * K[i] + 1.0
        z[i] = -v                                               # z = B u
    dot_into(B_inv, z, uu)
    for i in range(n):
        ez[i] = wk * uu[i] + past[i]


def as_input_gain(block: Block, value, n: int) -> np.ndarray:
    """The ``B`` parameter of Chapter 6: a symmetric positive-definite (n, n) matrix (the best
    guess of G = M^-1, section 6.2), e.g. ``inv([[3.5, 0.2], [0.2, 0.2]])``."""
    B = as_array(block, "B", value, (n, n))
    if not np.allclose(B, B.T, rtol=1e-10, atol=1e-12):
        raise block.param_error("B", f"must be symmetric (section 6.2), got {B.tolist()}")
    ev = np.linalg.eigvalsh(0.5 * (B + B.T))
    if not np.all(ev > 0):
        raise block.param_error("B", f"must be positive definite (section 6.2); eigenvalues "
                                     f"{np.round(ev, 6).tolist()}")
    return B


class PredictorPDController(Block):
    """Predictor-PD controller u = -B^-1 (k + alpha)(ehat' + alpha ehat + B e_z) of (6-22).

    Equations
    ---------
    (6-22) with ehat = xhat - x_d (6-22) and e_z of (6-7):

        u = -B^-1 K (ehat' + alpha ehat + B e_z),  K = k + alpha,
        ehat' = xhat' - x_d',  e_z = ez_past + w u,

    solved for u in closed form (no algebraic loop): with z = B u,
    z_i = -K_i (s_i + (B ez_past)_i) / (1 + w K_i), s = ehat' + alpha ehat, u = B^-1 z.

    Ports
    -----
    xhat : (n,) rad, the observer's position estimate.  dxhat : (n,) rad/s, its velocity
    estimate (the state xhat' of (6-10)).  q_d : (n,) rad, dq_d : (n,) rad/s, the desired
    trajectory.  ez_past : (n,) N m s, ez_weight : (1,) s, from ``predictor_integral``.
    u : (n,) N m.  ez : (n,) N m s, e_z(t) = ez_past + ez_weight u of (6-7), the predictor
    term as used (both outputs: direct feedthrough of every input).

    States
    ------
    none.

    Parameters
    ----------
    n : int >= 1 (2).
    k, alpha : scalar, (n,) or diag, 1/s, positive: the gains of the filter (5-7) and of the
        observer (6-10) (the same symbols; couplings check them against the observer).
    B : (n, n) symmetric positive definite, required: the best guess of G(x) = M(x)^-1 (6.6:
        ``inv([[3.5, 0.2], [0.2, 0.2]])``).

    Choices
    -------
    * (6-22) prints e' (unmeasurable); the controller uses the measurable ehat' = xhat' -
      x_d', xhat' being the observer's velocity state, as (6-23) requires (ALGORITHMS.md).
    * Signs as printed: e = x - x_d, xtilde = x - xhat, u enters the plant (6-52) positively.
    * e_z includes u(t) itself: (6-22) is solved for u in closed form rather than integrating
      the history only up to the previous grid point (which would lag e_z by one step).
    * k, alpha per joint (element-wise) when given as vectors; the theory uses scalars.
    """

    in_ports = {"xhat": Port("n", "rad"), "dxhat": Port("n", "rad/s"), "q_d": Port("n", "rad"),
                "dq_d": Port("n", "rad/s"), "ez_past": Port("n", "N*m*s"),
                "ez_weight": Port(1, "s")}
    out_ports = {"u": Port("n", "N*m"), "ez": Port("n", "N*m*s")}
    feedthrough = {"u": ("xhat", "dxhat", "q_d", "dq_d", "ez_past", "ez_weight"),
                   "ez": ("xhat", "dxhat", "q_d", "dq_d", "ez_past", "ez_weight")}
    #: the observer wired to ``xhat`` shares k, alpha and B (issue 14's coupling check)
    couplings = {"xhat": ("k", "alpha", "B")}
    coupling_reasons = {"xhat": "(6-22) cancels the terms of r_tr (6-6) and of the observer "
                                "(6-10) only with the observer's k, alpha and B"}

    kernels = Kernels(output=predictor_pd_output)

    def __init__(self, *, B, n: int = 2, k=10.0, alpha=10.0):
        self.n = as_count(self, "n", n)
        self.k = as_gain_vector(self, "k", k, self.n)
        self.alpha = as_gain_vector(self, "alpha", alpha, self.n)
        require_positive(self, "k", self.k)
        require_positive(self, "alpha", self.alpha)
        self.B = as_input_gain(self, B, self.n)
        self.B_inv = np.linalg.inv(self.B)
        self.K = self.k + self.alpha
        self.kernel_params = PredictorPDParams(alpha=self.alpha, K=self.K, B=self.B,
                                               B_inv=self.B_inv)
        self.kernel_work = PredictorPDWork(s=np.empty(self.n), z=np.empty(self.n))
