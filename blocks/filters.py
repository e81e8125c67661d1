"""Dynamic filters that stand in for the unmeasurable velocity error: (4-6)-(4-8) and (4-39).

Chapter 5's variant (5-7), used again in Chapter 6, adds the tracking error ``e`` to the
p-equation: :class:`OFBFilter` subclasses :class:`DynamicFilter`, redeclaring ``in_ports`` and
its derivative kernel, which adds ``e`` to ``dp`` after ``dynamic_filter_derivative``.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .base import Block, Kernels, Port, as_array, as_gain_vector, require_positive


# ------------------------------------------------------------------ kernel data (named)
class FilterParams(NamedTuple):
    """``p`` of the dynamic filters: ``K`` = k + alpha, ``alpha``, and the coefficients of
    (4-7) ``a_p`` = -(K + alpha), ``b_p`` = K^2 + 1 (n each)."""

    K: Any
    alpha: Any
    a_p: Any
    b_p: Any


# ------------------------------------------------------------------ kernels (see blocks.base)
def dynamic_filter_output(t, x, u, y, p, w):
    """eta = p - K xtilde (4-6), xtilde_f (``FilterParams``)."""
    K = p.K
    pp, xf = x
    xt = u[0]
    eta, xf_out = y
    for i in range(xt.shape[0]):
        eta[i] = pp[i] - K[i] * xt[i]
        xf_out[i] = xf[i]


def dynamic_filter_derivative(t, x, u, dx, p, w):
    """p' (4-7) and xtilde_f' (4-8)."""
    K, alpha, a_p, b_p = p.K, p.alpha, p.a_p, p.b_p
    pp, xf = x
    xt = u[0]
    dp, dxf = dx
    for i in range(xt.shape[0]):
        dp[i] = a_p[i] * pp[i] - xf[i] + b_p[i] * xt[i]
        dxf[i] = pp[i] - alpha[i] * xf[i] - K[i] * xt[i]


def ofb_filter_derivative(t, x, u, dx, p, w):
    """(5-7): the p' of (4-7) plus the tracking error e, and xtilde_f' (4-8)."""
    dynamic_filter_derivative(t, x, u, dx, p, w)
    dp, e = dx[0], u[1]
    for i in range(e.shape[0]):
        dp[i] += e[i]


class DynamicFilter(Block):
    """Second-order dynamic filter of Xian et al. [1] producing eta and xtilde_f from xtilde.

    Equations
    ---------
    (4-6)-(4-8), with K = k + alpha:

        eta  = p - K xtilde                                   (4-6)
        p'   = -(K + alpha) p - xtilde_f + (K^2 + 1) xtilde   (4-7)   [K + alpha = k + 2 alpha]
        xtilde_f' = p - alpha xtilde_f - K xtilde             (4-8)
        p(0) = K xtilde(0),  xtilde_f(0) = 0,

    so that eta = xtilde_f' + alpha xtilde_f. The N-th order filter (4-39) is the same system with
    xtilde -> xtilde_{N-1} and alpha -> alpha_{N-1} (K = k + alpha_{N-1}): it needs no ``order``
    parameter, only the right input (the DNN observer outputs xtilde_{N-1} on its ``xtilde``
    port).

    Ports
    -----
    xtilde : (n,) rad, the estimation error x1 - xhat1 (xtilde_{N-1} for order N).
    eta : (n,) rad, filter output (4-6) (direct feedthrough of xtilde).
    xtilde_f : (n,) rad, auxiliary filter output (the state xtilde_f, no feedthrough).

    States
    ------
    p : (n,) rad, internal filter variable.  xf : (n,) rad, xtilde_f.

    Parameters
    ----------
    n : int >= 1, number of channels.
    k : scalar or (n,) or diag, 1/s, positive (4.6: 7).
    alpha : scalar or (n,) or diag, 1/s, positive (4.6: 7). The DNN observer fed by ``eta`` /
        ``xtilde_f`` must use the same k and alpha (its ``couplings`` check it).
    xtilde0 : scalar or (n,), rad, or null (default): xtilde(0) for p(0) = (k + alpha) xtilde0;
        null takes it from the input at the start time.

    Choices
    -------
    * Input: the error xtilde itself (one port), not x1 and xhat1 separately, so that the same
      filter serves the N-th order observer (fed xtilde_{N-1}) and chapter 5/6 diagrams.
    * Initial condition p(0) = (k + alpha) xtilde(0), so eta(0) = 0: xtilde(0) is read from the
      input at the start time (the ``initialize`` hook of the block contract); the parameter
      ``xtilde0`` overrides it.
    * Gains are per channel (element-wise) when given as vectors / diag; the theory uses scalars.
    """

    in_ports = {"xtilde": Port("n", "rad")}
    out_ports = {"eta": Port("n", "rad"), "xtilde_f": Port("n", "rad")}
    states = {"p": "n", "xf": "n"}
    feedthrough = {"eta": ("xtilde",), "xtilde_f": ()}
    kernels = Kernels(output=dynamic_filter_output, derivative=dynamic_filter_derivative)

    def __init__(self, *, n: int = 2, k=7.0, alpha=7.0, xtilde0=None):
        if int(n) != n or n < 1:
            raise self.param_error("n", f"must be a positive integer, got {n!r}")
        self.n = int(n)
        self.k = as_gain_vector(self, "k", k, self.n)
        self.alpha = as_gain_vector(self, "alpha", alpha, self.n)
        require_positive(self, "k", self.k)
        require_positive(self, "alpha", self.alpha)
        self.xtilde0 = None if xtilde0 is None else as_array(self, "xtilde0", xtilde0, (self.n,))
        self.K = self.k + self.alpha                    # k + alpha
        self._a_p = -(self.K + self.alpha)              # -(k + 2 alpha)
        self._b_p = self.K * self.K + 1.0               # (k + alpha)^2 + 1
        self.kernel_params = FilterParams(K=self.K, alpha=self.alpha, a_p=self._a_p,
                                          b_p=self._b_p)

    def start(self, t0, rng):
        x0 = self.xtilde0 if self.xtilde0 is not None else 0.0
        return {"p": self.K * x0, "xf": np.zeros(self.n)}

    def initialize(self, t0, x, u):
        """p(0) = (k + alpha) xtilde(0) from the input at t0 (unless ``xtilde0`` is given)."""
        if self.xtilde0 is None:
            np.multiply(self.K, u[0], out=x[0])


class OFBFilter(DynamicFilter):
    """Dynamic filter of the output-feedback chapters: (4-6)-(4-8) driven by xtilde and the
    tracking error e.

    Equations
    ---------
    (5-7) (also used by (6-5), (6-6)), with K = k + alpha:

        eta = p - K xtilde,
        p'  = -(k + 2 alpha) p - v + (K^2 + 1) xtilde + e,
        v'  = p - alpha v - K xtilde,
        p(0) = K xtilde(0),  v(0) = 0,

    so that eta' = -(k + alpha) r_es - alpha eta + xtilde + e - v (5-10).

    Ports
    -----
    xtilde : (n,) rad, the estimation error x - xhat (5-3).
    e : (n,) rad, the tracking error x - x_d (5-4) (no feedthrough: it enters p' only).
    eta : (n,) rad, filter output (direct feedthrough of xtilde).
    xtilde_f : (n,) rad, the filter output v of (5-7) (the state v, no feedthrough).

    States
    ------
    p : (n,) rad.  xf : (n,) rad, v of (5-7).

    Parameters
    ----------
    n : int >= 1.  k, alpha : scalar, (n,) or diag, positive (5.6: k = diag(25, 90),
    alpha = diag(22, 30)).  xtilde0 : as for ``dynamic_filter``.

    Choices
    -------
    * The same block as ``dynamic_filter`` with one more input, not a copy: (4-7) plus e.
    * The output v of (5-7) keeps the port name ``xtilde_f`` of Chapter 4, so the observers'
      ``xtilde_f`` inputs wire to it unchanged.
    * p(0) = K xtilde(0) from the input at the start time, as for ``dynamic_filter``.
    """

    in_ports = {"xtilde": Port("n", "rad"), "e": Port("n", "rad")}
    kernels = Kernels(output=dynamic_filter_output, derivative=ofb_filter_derivative)
