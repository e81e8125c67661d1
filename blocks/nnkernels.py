"""Kernel forms (see :mod:`fmuloop.blocks.base`) of the network pieces of
:mod:`fmuloop.blocks.nn`: the activation and its slope, the smooth projection and the adaptive
layer W^T sigma(V^T z) with its weight laws. The classes of ``nn.py`` call these functions, so
the math is written once for both backends.

``ACTIVATION_KIND`` maps the ``activation`` parameter to the integer the kernels take, so the
choice of sigmoid or tanh is data (one compiled code for both). A projection is the tuple
``q = (on, bound^2, eps^2 + 2 eps bound, mode, G)`` with ``mode`` the metric of the gain:
``PROJ_IDENTITY`` (G unused), ``PROJ_ROWS`` (G an (r, 1) column scaling the rows) or
``PROJ_FULL`` (G an (r, r) matrix). An adaptive layer is ``lp = LayerParams(kind, gw, gv,
qw, qv)`` (gw, gv the (r, 1) row scalings of the laws) with the scratch ``lw =
LayerWork(xi, s, sd, wrow, GW, GV)``.

The functions that take these tuples only unpack them and hand the arrays on to functions of
plain arguments (``project_into``, ``sigma_into``, ``rates_into``): numba compiles a call that
it does not inline and that passes nested tuples of arrays into microseconds of moving the
tuples' fields (bench/bench_kernels.py: 1.8 us for the DNN observer's derivative), a call
with the same arrays as plain arguments into tens of ns; the small unpacking functions are
inlined.
"""
from __future__ import annotations

from typing import Any, NamedTuple

from .kernelops import (dot_into, inner, mul_into, one_minus_into, outer_rows_into, scale_rows_into,
                        sigmoid_into, sub_scaled_into, tanh_into)

ACTIVATION_KIND = {"sigmoid": 0, "tanh": 1}


class LayerParams(NamedTuple):
    """An adaptive layer's parameters: the activation ``kind``, the laws' row scalings
    ``gw``, ``gv`` ((r, 1) columns) and the projections ``qw``, ``qv`` of W and V."""

    kind: int
    gw: Any
    gv: Any
    qw: tuple
    qv: tuple


class LayerWork(NamedTuple):
    """An adaptive layer's scratch: ``xi`` = V^T z, ``s`` = sigma(xi) (with its bias row),
    ``sd`` = s'(xi), ``wrow``, and the projections' ``GW``, ``GV``."""

    xi: Any
    s: Any
    sd: Any
    wrow: Any
    GW: Any
    GV: Any
PROJ_IDENTITY, PROJ_ROWS, PROJ_FULL = 0, 1, 2


def activation_into(kind, xi, out):
    """sigma(xi) with a bias row: out[0] = 1, out[1:] = s(xi); s = sigmoid (kind 0, the
    overflow-free ``sigmoid_into``) or tanh (kind 1)."""
    out[0] = 1.0
    if kind == 0:
        sigmoid_into(xi, out[1:])
    else:
        tanh_into(xi, out[1:])


def activation_slope_into(kind, xi, sc, out):
    """ds_i/dxi_i, the non-zero part of sigma'(xi) (its Jacobian is [0; diag(out)]); ``sc``
    is scratch of the size of xi."""
    if kind == 0:
        sigmoid_into(xi, sc)
    else:
        tanh_into(xi, sc)
    activation_slope_from(kind, sc, out)


def activation_slope_from(kind, s, out):
    """The slope of ``activation_slope_into`` from the activation's own values s = s(xi)
    (without the bias row): s (1 - s) for the sigmoid, 1 - s^2 for tanh; the same numbers,
    without computing s(xi) again."""
    if kind == 0:
        one_minus_into(s, out)
        mul_into(out, s, out)
    else:
        mul_into(s, s, out)
        one_minus_into(out, out)


def project_rate(W, tau, q, GW):
    """The smooth projection of ``nn.SmoothProjection`` applied to the rate ``tau`` in place:
    tau -= min(f, 2) <W, tau> / <W, Gamma W> Gamma W when f(W) > 0 and <W, tau> > 0, with
    f = (||W||^2 - bound^2) / (eps^2 + 2 eps bound); ``GW`` is scratch of W's shape."""
    on, b2, den, mode, G = q
    project_into(W, tau, on, b2, den, mode, G, GW)


def project_into(W, tau, on, b2, den, mode, G, GW):
    """``project_rate`` with the projection's tuple ``q`` as its five arguments."""
    if on == 0:
        return
    w2 = inner(W, W)
    P = (w2 - b2) / den
    if P <= 0.0:
        return
    wt = inner(W, tau)
    if wt <= 0.0:
        return
    cap = P if P < 2.0 else 2.0
    if mode == PROJ_IDENTITY:
        sub_scaled_into(tau, cap * wt / w2, W)
        return
    if mode == PROJ_FULL:
        dot_into(G, W, GW)
    else:
        scale_rows_into(G, W, GW)
    sub_scaled_into(tau, cap * wt / inner(W, GW), GW)


def layer_sigma(V, z, lp, lw):
    """xi = V^T z and s = sigma(xi) into the layer's scratch ``lw.xi``, ``lw.s``."""
    sigma_into(lp.kind, V, z, lw.xi, lw.s)


def sigma_into(kind, V, z, xi, s):
    """``layer_sigma`` on the arrays: xi = V^T z, s = sigma(xi)."""
    dot_into(z, V, xi)
    activation_into(kind, xi, s)


def layer_forward(W, V, z, out, lp, lw):
    """out = W^T sigma(V^T z) (keeps xi, s for ``layer_rates``)."""
    sigma_into(lp.kind, V, z, lw.xi, lw.s)
    dot_into(lw.s, W, out)


def layer_rates(W, V, z, e, dW, dV, lp, lw):
    """dW = proj[Gw s e^T], dV = proj[Gv z ((W[1:] e) * s'(xi))^T] at the xi, s of the last
    ``layer_sigma``/``layer_forward``."""
    (on, b2, den, mode, G), qv = lp.qw, lp.qv
    rates_into(lp.kind, lp.gw, lp.gv, on, b2, den, mode, G, qv[0], qv[1], qv[2], qv[3], qv[4],
               W, V, z, e, dW, dV, lw.s, lw.sd, lw.wrow, lw.GW, lw.GV)


def rates_into(kind, gw, gv, on, b2, den, mode, G, von, vb2, vden, vmode, VG,
               W, V, z, e, dW, dV, s, sd, wrow, GW, GV):
    """``layer_rates`` on the arrays: the layer's ``lp`` and ``lw`` unpacked (the projections
    of W and V as ``project_into``'s arguments, V's prefixed ``v``)."""
    outer_rows_into(s, e, gw, dW)
    project_into(W, dW, on, b2, den, mode, G, GW)
    dot_into(W[1:], e, wrow)
    activation_slope_from(kind, s[1:], sd)
    mul_into(wrow, sd, wrow)
    outer_rows_into(z, wrow, gv, dV)
    project_into(V, dV, von, vb2, vden, vmode, VG, GV)
