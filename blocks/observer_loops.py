"""The numba form of the DNN observer's derivative (``observers.observer_rates``): the same
equations (4-9), (4-12), (4-18) as explicit loops, one pass per product, which the compiled
backend runs in place of the NumPy form (``NUMBA_FORMS``, registered by
``runner/engine/compiled/jit.py`` as blocks/kernelops.py's are). Built from the array
operations, the NumPy form costs a call per operation on arrays of 2 to 16 numbers (about
three times the arithmetic); here each sigmoid layer is one loop over its neurons and each
weight law one loop over its matrix. Every sum is taken in the order of the NumPy form's
``dot_into`` (kernelops.py), every product in its order, so the two forms agree to rounding
(tests/compiled/test_equivalence_ch4.py runs the variants: tanh, order 3, frozen weights,
projections active in both metrics). Nothing here imports numba.

In the Chapter 4 step loop LLVM inlines the kernel, this form and its helpers into the loop
function (callgrind: one function, 46k of its 54k Ir per step): a form that it no longer
inlines costs more than the argument copies it saves (3e9cfd9 reverts packed forms that
were four calls: 58k Ir per step, about twice the CPU time).
"""
from __future__ import annotations

import math

from .kernelops import sgn
from .nnkernels import project_into
from .observers import observer_rates


def _act(kind, v):
    """s(v): the overflow-free sigmoid of ``kernelops.sigmoid_into`` (kind 0) or tanh."""
    if kind != 0:
        return math.tanh(v)
    if v >= 0.0:
        return 1.0 / (1.0 + math.exp(-v))
    ev = math.exp(v)
    return ev / (1.0 + ev)


def _slope(kind, s):
    """s'(v) from s = s(v), as ``nnkernels.activation_slope_from``."""
    return (1.0 - s) * s if kind == 0 else 1.0 - s * s


def _sigma_rows(kind, xh, V, r0, nx, out):
    """out[0] = 1, out[1 + j] = s(sum_k xh[k] V[r0 + k, j]) (a layer's sigma(V^T xhat))."""
    out[0] = 1.0
    for j in range(V.shape[1]):
        a = 0.0
        for k in range(nx):
            a += xh[k] * V[r0 + k, j]
        out[1 + j] = _act(kind, a)


def observer_rates_loops(N, n, C, m, c_eta, c_xt, beta1, adapt,
                         fkind, fgw, fgv, fon, fb2, fden, fmode, fG, fvon, fvb2, fvden, fvmode,
                         fvG, kind, gwg, gvg, gon, gb2, gden, gmode, gG, gvon, gvb2, gvden, gvmode,
                         gvG, xh, W_f, V_f, W_g, V_g, yy, uu, eta, xf, dxh, dW_f, dV_f, dW_g, dV_g,
                         xt, e, d, tn, xi_f, s_f, sd_f, wrow_f, GW_f, GV_f,
                         xi_g, sg, sgu, sd_g, wg, wgi, GWg, GVg):
    """``observers.observer_rates`` as explicit loops (same arguments, same results)."""
    nx = N * n
    L1 = sg.shape[1]
    Lf1 = s_f.shape[0]
    if N == 2:                                             # xtilde (observer_xtilde)
        for i in range(n):
            xt[i] = yy[i] - xh[i]
    else:
        for i in range(d.shape[0]):
            d[i] = yy[i] - xh[i]
        for i in range(n):
            xt[i] = C[0, i] * d[i]
        for j in range(1, N - 1):
            for i in range(n):
                xt[i] += C[j, i] * d[j * n + i]
    for i in range(n):
        e[i] = xt[i] + xf[i]
    for i in range(nx - n):
        dxh[i] = xh[n + i]
    _sigma_rows(fkind, xh, V_f, 0, nx, s_f)                # W_f^T sigma(V_f^T xhat)
    for i in range(m):                                     # sigma_gi u_i
        _sigma_rows(kind, xh, V_g, i * nx, nx, sg[i])
        ui = uu[i]
        for j in range(L1):
            sgu[i * L1 + j] = sg[i, j] * ui
    for c in range(n):                                     # v of (4-12)
        a = 0.0
        for j in range(Lf1):
            a += s_f[j] * W_f[j, c]
        t = 0.0
        for r in range(m * L1):
            t += sgu[r] * W_g[r, c]
        a = a + t
        a += c_eta[c] * eta[c]
        a += c_xt[c] * xt[c]
        dxh[nx - n + c] = a + sgn(e[c]) * beta1[c]
    if adapt == 0:
        dW_f.fill(0.0)
        dV_f.fill(0.0)
        dW_g.fill(0.0)
        dV_g.fill(0.0)
    else:
        for j in range(Lf1):                                   # W_f' = Gw sigma_f e^T
            for c in range(n):
                dW_f[j, c] = (s_f[j] * e[c]) * fgw[j, 0]
        project_into(W_f, dW_f, fon, fb2, fden, fmode, fG, GW_f)
        for j in range(Lf1 - 1):                               # V_f' = Gv xhat ((W_f[1:] e) s')^T
            a = 0.0
            for c in range(n):
                a += W_f[1 + j, c] * e[c]
            wrow_f[j] = a * _slope(fkind, s_f[1 + j])
        for k in range(nx):
            for j in range(Lf1 - 1):
                dV_f[k, j] = (xh[k] * wrow_f[j]) * fgv[k, 0]
        project_into(V_f, dV_f, fvon, fvb2, fvden, fvmode, fvG, GV_f)
        for i in range(m):                                     # W_gi', V_gi'
            r0, g0 = i * nx, i * L1
            ui = uu[i]
            for j in range(L1):
                for c in range(n):
                    dW_g[g0 + j, c] = (sgu[g0 + j] * e[c]) * gwg[g0 + j, 0]
            for j in range(L1 - 1):
                a = 0.0
                for c in range(n):
                    a += W_g[g0 + 1 + j, c] * e[c]
                wgi[j] = (a * _slope(kind, sg[i, 1 + j])) * ui
            for k in range(nx):
                for j in range(L1 - 1):
                    dV_g[r0 + k, j] = (xh[k] * wgi[j]) * gvg[k, 0]
            project_into(V_g[r0:r0 + nx], dV_g[r0:r0 + nx], gvon, gvb2, gvden, gvmode, gvG, GVg)
            project_into(W_g[g0:g0 + L1], dW_g[g0:g0 + L1], gon, gb2, gden, gmode, gG, GWg)


def _form_of(impl):
    """numba: the form (a function of the same arguments, as ``overload`` takes it) that
    answers ``impl`` for any argument types."""
    names = ", ".join(impl.__code__.co_varnames[:impl.__code__.co_argcount])
    env = {"impl": impl}
    exec(f"def form({names}):\n    return impl\n", env)
    return env["form"]


#: the numba forms of this module (see blocks/kernelops.py's ``NUMBA_FORMS``)
NUMBA_FORMS = {observer_rates: _form_of(observer_rates_loops)}
