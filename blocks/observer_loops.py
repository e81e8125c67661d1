"""The numba forms of ``DNNObserver``'s kernels (``observers.dnn_observer_derivative``,
``observers.dnn_observer_estimates``): the same equations (4-9), (4-12), (4-18) as explicit
loops, one pass per product, which the compiled backend runs in place of the NumPy forms
(``NUMBA_FORMS``, registered by ``runner/engine/compiled/jit.py`` as blocks/kernelops.py's
are). Built from the array operations, the NumPy form costs a call per operation on arrays of
2 to 16 numbers (about three times the arithmetic); here each sigmoid layer is one loop over
its neurons and each weight law one loop over its matrix. Every sum is taken in the order of
the NumPy form's ``dot_into`` (kernelops.py), every product in its order, so the two forms
agree to rounding (tests/compiled/test_equivalence_ch4.py runs the variants: tanh, order 3,
frozen weights, projections active in both metrics).

Each form is one function of the kernel's own tuples: ``p`` and ``w`` are packed
(``observers.ObserverData``, ``WorkData``; packing.py), so the call from the step loop copies
the 14 views and 4 packed arrays (~150 words), not the 44 arrays of the unpacked arguments
(~370 words, copied twice: into the kernel, then into its 70-argument call of the loops); the
arrays are rebuilt here from ``tab`` (``P_ARRAYS``, ``W_ARRAYS`` order). Nothing here imports
numba.
"""
from __future__ import annotations

import math

from .kernelops import sgn
from .nnkernels import project_into
from .observers import P_ARRAYS, W_ARRAYS, dnn_observer_derivative, dnn_observer_estimates

# the packed arrays' rows in ``tab`` (module constants: numba folds them)
(_C, _CETA, _CXT, _BETA1, _FGW, _FGV, _FG, _FVG, _GW, _GV, _GG, _GVG) = range(len(P_ARRAYS))
(_XT, _E, _D, _TN, _FXI, _FS, _FSD, _FWROW, _FGWS, _FGVS, _XIG, _SG, _SGU, _SDG, _WG, _WGI,
 _GWS, _GVS) = range(len(W_ARRAYS))


def _act(kind, v):
    """s(v): the overflow-free sigmoid of ``kernelops.sigmoid_into`` (kind 0) or tanh, without
    a branch on the sign of v: 1 / (1 + e^-v) for v >= 0 and e^v / (1 + e^v) else are both
    num / (1 + e^-|v|), the same operations on the same numbers (a branch on a sign the
    predictor cannot know cost ~60 ns of the derivative's 21 sigmoids)."""
    if kind != 0:
        return math.tanh(v)
    ev = math.exp(-abs(v))
    num = 1.0 if v >= 0.0 else ev
    return num / (1.0 + ev)


def _slope(kind, s):
    """s'(v) from s = s(v), as ``nnkernels.activation_slope_from``."""
    return (1.0 - s) * s if kind == 0 else 1.0 - s * s


#: the relative margin of ``_project``'s quick test (its sum of n <= 10^4 squares is within
#: n eps of the ordered one)
_QUICK = 1e-9


def _project(W, tau, on, b2, den, mode, pb, pt, kG, wb, wt, kS):
    """``nnkernels.project_into`` with G = packed p array ``kG``, scratch = packed w array
    ``kS``: the same result, with its first test, ||W||^2 <= bound^2 (no projection), taken
    on four interleaved partial sums (rows i mod 4) when that is clear by a margin of
    ``_QUICK``: the ordered sum is one chain of dependent adds (4 cycles each, 132 per
    derivative), which the interleaved one cuts four times; the projection itself, and any
    case near the bound, is ``project_into``'s, on its own sums."""
    if on != 0:
        r, c = W.shape
        s0 = s1 = s2 = s3 = 0.0
        i = 0
        while i + 4 <= r:
            for j in range(c):
                s0 += W[i, j] * W[i, j]
                s1 += W[i + 1, j] * W[i + 1, j]
                s2 += W[i + 2, j] * W[i + 2, j]
                s3 += W[i + 3, j] * W[i + 3, j]
            i += 4
        while i < r:
            for j in range(c):
                s0 += W[i, j] * W[i, j]
            i += 1
        if (s0 + s1) + (s2 + s3) < b2 * (1.0 - _QUICK):
            return
    G = pb[pt[kG, 0]:pt[kG, 0] + pt[kG, 1] * pt[kG, 2]].reshape((pt[kG, 1], pt[kG, 2]))
    GW = wb[wt[kS, 0]:wt[kS, 0] + wt[kS, 1] * wt[kS, 2]].reshape((wt[kS, 1], wt[kS, 2]))
    project_into(W, tau, on, b2, den, mode, G, GW)


def _sigma_rows(kind, xh, V, r0, nx, out, o0):
    """out[o0] = 1, out[o0 + 1 + j] = s(sum_k xh[k] V[r0 + k, j]) (a layer's sigma(V^T xhat))."""
    out[o0] = 1.0
    for j in range(V.shape[1]):
        a = 0.0
        for k in range(nx):
            a += xh[k] * V[r0 + k, j]
        out[o0 + 1 + j] = _act(kind, a)


def observer_rates_loops(t, x, u, dx, p, w):
    """``observers.dnn_observer_derivative`` as explicit loops (same arguments, same
    results)."""
    xh, W_f, V_f, W_g, V_g = x
    yy, uu, eta, xf = u
    dxh, dW_f, dV_f, dW_g, dV_g = dx
    N, n, m, adapt, fkind, kind = p.N, p.n, p.m, p.adapt, p.fkind, p.gkind
    fon, fb2, fden, fmode = p.qw_f
    fvon, fvb2, fvden, fvmode = p.qv_f
    gon, gb2, gden, gmode = p.qw_g
    gvon, gvb2, gvden, gvmode = p.qv_g
    pb, pt, wb, wt = p.buf, p.tab, w.buf, w.tab
    # the arrays rebuilt from the packed buffers: slices (numba's reshape is a call of ~10
    # ns, so the matrices only where they are needed: C, the projections' G and scratch)
    c_eta = pb[pt[_CETA, 0]:pt[_CETA, 0] + pt[_CETA, 1]]
    c_xt = pb[pt[_CXT, 0]:pt[_CXT, 0] + pt[_CXT, 1]]
    beta1 = pb[pt[_BETA1, 0]:pt[_BETA1, 0] + pt[_BETA1, 1]]
    fgw = pb[pt[_FGW, 0]:pt[_FGW, 0] + pt[_FGW, 1]]           # (r, 1) columns: their 1-D
    fgv = pb[pt[_FGV, 0]:pt[_FGV, 0] + pt[_FGV, 1]]
    gwg = pb[pt[_GW, 0]:pt[_GW, 0] + pt[_GW, 1]]
    gvg = pb[pt[_GV, 0]:pt[_GV, 0] + pt[_GV, 1]]
    xt = wb[wt[_XT, 0]:wt[_XT, 0] + wt[_XT, 1]]
    e = wb[wt[_E, 0]:wt[_E, 0] + wt[_E, 1]]
    d = wb[wt[_D, 0]:wt[_D, 0] + wt[_D, 1]]
    s_f = wb[wt[_FS, 0]:wt[_FS, 0] + wt[_FS, 1]]
    wrow_f = wb[wt[_FWROW, 0]:wt[_FWROW, 0] + wt[_FWROW, 1]]
    sgu = wb[wt[_SGU, 0]:wt[_SGU, 0] + wt[_SGU, 1]]
    wgi = wb[wt[_WGI, 0]:wt[_WGI, 0] + wt[_WGI, 1]]
    sg = wb[wt[_SG, 0]:wt[_SG, 0] + wt[_SG, 1] * wt[_SG, 2]]   # (m, L1) row by row
    nx = N * n
    L1 = wt[_SG, 2]
    Lf1 = s_f.shape[0]
    if N == 2:                                             # xtilde (observer_xtilde)
        for i in range(n):
            xt[i] = yy[i] - xh[i]
    else:
        C = pb[pt[_C, 0]:pt[_C, 0] + pt[_C, 1] * pt[_C, 2]].reshape((pt[_C, 1], pt[_C, 2]))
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
    _sigma_rows(fkind, xh, V_f, 0, nx, s_f, 0)             # W_f^T sigma(V_f^T xhat)
    for i in range(m):                                     # sigma_gi u_i
        _sigma_rows(kind, xh, V_g, i * nx, nx, sg, i * L1)
        ui = uu[i]
        for j in range(L1):
            sgu[i * L1 + j] = sg[i * L1 + j] * ui
    for c in range(n):                                     # v of (4-12)
        a = 0.0
        for j in range(Lf1):
            a += s_f[j] * W_f[j, c]
        tg = 0.0
        for r in range(m * L1):
            tg += sgu[r] * W_g[r, c]
        a = a + tg
        a += c_eta[c] * eta[c]
        a += c_xt[c] * xt[c]
        dxh[nx - n + c] = a + sgn(e[c]) * beta1[c]
    if adapt == 0:
        dW_f.fill(0.0)
        dV_f.fill(0.0)
        dW_g.fill(0.0)
        dV_g.fill(0.0)
    else:
        # the loops over the n = 2 outputs outside, over the neurons inside (each element,
        # each sum in its order)
        for c in range(n):                                     # W_f' = Gw sigma_f e^T
            ec = e[c]
            for j in range(Lf1):
                dW_f[j, c] = (s_f[j] * ec) * fgw[j]
        _project(W_f, dW_f, fon, fb2, fden, fmode, pb, pt, _FG, wb, wt, _FGWS)
        for j in range(Lf1 - 1):                               # V_f' = Gv xhat ((W_f[1:] e) s')^T
            wrow_f[j] = 0.0
        for c in range(n):
            ec = e[c]
            for j in range(Lf1 - 1):
                wrow_f[j] += W_f[1 + j, c] * ec
        for j in range(Lf1 - 1):
            wrow_f[j] = wrow_f[j] * _slope(fkind, s_f[1 + j])
        for k in range(nx):
            for j in range(Lf1 - 1):
                dV_f[k, j] = (xh[k] * wrow_f[j]) * fgv[k]
        _project(V_f, dV_f, fvon, fvb2, fvden, fvmode, pb, pt, _FVG, wb, wt, _FGVS)
        for i in range(m):                                     # W_gi', V_gi'
            r0, g0 = i * nx, i * L1
            ui = uu[i]
            for c in range(n):
                ec = e[c]
                for j in range(L1):
                    dW_g[g0 + j, c] = (sgu[g0 + j] * ec) * gwg[g0 + j]
            for j in range(L1 - 1):
                wgi[j] = 0.0
            for c in range(n):
                ec = e[c]
                for j in range(L1 - 1):
                    wgi[j] += W_g[g0 + 1 + j, c] * ec
            for j in range(L1 - 1):
                wgi[j] = (wgi[j] * _slope(kind, sg[i * L1 + 1 + j])) * ui
            for k in range(nx):
                for j in range(L1 - 1):
                    dV_g[r0 + k, j] = (xh[k] * wgi[j]) * gvg[k]
            _project(V_g[r0:r0 + nx], dV_g[r0:r0 + nx], gvon, gvb2, gvden, gvmode, pb, pt, _GVG,
                     wb, wt, _GVS)
            _project(W_g[g0:g0 + L1], dW_g[g0:g0 + L1], gon, gb2, gden, gmode, pb, pt, _GG, wb,
                     wt, _GWS)


def observer_output_loops(t, x, u, y, p, w):
    """``observers.dnn_observer_estimates`` as explicit loops: xhat, xhat1, dxhat, xtilde and
    the weights flattened (C order)."""
    xh, W_f, V_f, W_g, V_g = x
    yy = u[0]
    xhat, xhat1, dxhat, xtilde, weights = y
    N, n = p.N, p.n
    for i in range(xh.shape[0]):
        xhat[i] = xh[i]
    for i in range(n):
        xhat1[i] = xh[i]
        dxhat[i] = xh[n + i]
    if N == 2:
        for i in range(n):
            xtilde[i] = yy[i] - xh[i]
    else:
        pb, pt, wb, wt = p.buf, p.tab, w.buf, w.tab
        C = pb[pt[_C, 0]:pt[_C, 0] + pt[_C, 1] * pt[_C, 2]].reshape((pt[_C, 1], pt[_C, 2]))
        d = wb[wt[_D, 0]:wt[_D, 0] + wt[_D, 1]]
        for i in range(d.shape[0]):
            d[i] = yy[i] - xh[i]
        for i in range(n):
            xtilde[i] = C[0, i] * d[i]
        for j in range(1, N - 1):
            for i in range(n):
                xtilde[i] += C[j, i] * d[j * n + i]
    o = 0
    for a in (W_f, V_f, W_g, V_g):     # each matrix as one flat loop (C order; rows of 2-7
        v = a.reshape(a.size)          # would be a loop each)
        for k in range(v.shape[0]):
            weights[o + k] = v[k]
        o += v.shape[0]


def _form_of(impl):
    """numba: the form (a function of the same arguments, as ``overload`` takes it) that
    answers ``impl`` for any argument types."""
    names = ", ".join(impl.__code__.co_varnames[:impl.__code__.co_argcount])
    env = {"impl": impl}
    exec(f"def form({names}):\n    return impl\n", env)
    return env["form"]


#: the numba forms of this module (see blocks/kernelops.py's ``NUMBA_FORMS``)
NUMBA_FORMS = {dnn_observer_derivative: _form_of(observer_rates_loops),
               dnn_observer_estimates: _form_of(observer_output_loops)}
