"""The hand-fused numba loop of diagrams/ch4_observer.yaml (``ch4``, ``ch4_setup``), the
Chapter 4 baseline of bench/bench_backends.py (see bench/fused_numba.py, which exposes it):
robot with static friction under the PD law on the noisy, backward-differenced position, and
the four velocity estimators written out as scalar loops over one state vector."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numba import njit


@njit(error_model="numpy")
def _sgn(v):
    """sign(v), 0 at 0."""
    return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)


# --------------------------------------------------------------------------- ch4
#: state layout of the ch4 loop: robot q, q'; xian xhat, p; high-gain xhat, z; filter p, xf;
#: DNN xhat (4), W_f (8 x 2), V_f (4 x 7), W_g (16 x 2), V_g (8 x 7), all row major
_C4_Q, _C4_XI, _C4_HG, _C4_F, _C4_X = 0, 4, 8, 12, 16
_C4_WF, _C4_VF, _C4_WG, _C4_VG, _C4_NS = 20, 36, 64, 96, 152
#: logged columns (the diagram's ``log:`` order): plant.q, plant.dq, noise.y, ctrl.u, bd.y,
#: cd.y, xian.dxhat, high_gain.dxhat, dnn.dxhat, dnn.xhat1 (two each)
CH4_LOG = ("plant.q", "plant.dq", "noise.y", "ctrl.u", "bd.y", "cd.y", "xian.dxhat",
           "high_gain.dxhat", "dnn.dxhat", "dnn.xhat1")


@njit(error_model="numpy")
def _proj_identity(s, o, ds, size, on, b2, den):
    """The smooth projection (gain a multiple of I) of the rate ds[o:o+size] of the weight
    matrix s[o:o+size], in place: ds -= min(f, 2) <W, ds> / ||W||^2 W when f > 0, <W, ds> > 0,
    f = (||W||^2 - bound^2) / den."""
    if on == 0:
        return
    w2 = 0.0
    for j in range(o, o + size):
        w2 += s[j] * s[j]
    P = (w2 - b2) / den
    if P <= 0.0:
        return
    wt = 0.0
    for j in range(o, o + size):
        wt += s[j] * ds[j]
    if wt <= 0.0:
        return
    c = (P if P < 2.0 else 2.0) * wt / w2
    for j in range(o, o + size):
        ds[j] -= c * s[j]


@njit(error_model="numpy")
def ch4_rhs(t, s, ds, y, vb, prm, sf, sg, out):
    """The continuous part of diagrams/ch4_observer.yaml at (t, s) with the sampled signals
    held: y = noise.y, vb = bd.y. Writes ds and out = [ctrl.u (2), xian.dxhat (2)].
    The equations of the blocks written out: trajectory x_d = 0.5 [sin 2t, cos 2t]; PD law
    u = -kp (y - q_d) - kd (vb - q_d'); robot (4-41) with Fs tanh(q'); Xian [1]; high-gain
    [2]; the filter (4-6)-(4-8); the DNN observer (4-9), (4-12), (4-18) (sigmoid, L = 7,
    n = m = 2, projections in the identity metric). Scratch: sf (8) sigma_f, sg (2, 8) the
    sigma_gi (each sigmoid computed once per call and reused by the weight laws)."""
    p1, p2, p3, fd1, fd2, fs1, fs2 = prm[0], prm[1], prm[2], prm[3], prm[4], prm[5], prm[6]
    # ---- trajectory and PD law
    c0 = 2 * t
    sn, cs = math.sin(c0), math.cos(c0)
    qd1, qd2, dqd1, dqd2 = 0.5 * sn, 0.5 * cs, 1.0 * cs, -1.0 * sn
    u1 = -prm[7] * (y[0] - qd1) - prm[9] * (vb[0] - dqd1)
    u2 = -prm[8] * (y[1] - qd2) - prm[10] * (vb[1] - dqd2)
    out[0], out[1] = u1, u2
    # ---- robot
    q2, dq1, dq2 = s[1], s[2], s[3]
    s2, c2 = math.sin(q2), math.cos(q2)
    m11, m12, m22 = p1 + 2.0 * p3 * c2, p2 + p3 * c2, p2
    r1 = u1 + p3 * s2 * dq2 * dq1 + p3 * s2 * (dq1 + dq2) * dq2 - fd1 * dq1 - fs1 * math.tanh(dq1)
    r2 = u2 - p3 * s2 * dq1 * dq1 - fd2 * dq2 - fs2 * math.tanh(dq2)
    det = m11 * m22 - m12 * m12
    ds[0], ds[1] = dq1, dq2
    ds[2] = (m22 * r1 - m12 * r2) / det
    ds[3] = (m11 * r2 - m12 * r1) / det
    # ---- Xian [1] and high-gain [2] observers, dynamic filter
    for i in range(2):
        xt = y[i] - s[_C4_XI + i]
        d = prm[11 + i] * xt + s[_C4_XI + 2 + i]
        out[2 + i] = d
        ds[_C4_XI + i] = d
        ds[_C4_XI + 2 + i] = _sgn(xt) * prm[13 + i] + prm[15 + i] * xt
        xt = y[i] - s[_C4_HG + i]
        ds[_C4_HG + i] = prm[17 + i] * xt + s[_C4_HG + 2 + i]
        ds[_C4_HG + 2 + i] = prm[19 + i] * xt
    # ---- DNN observer with the filter: xtilde = y - xhat1, eta = p - K xtilde
    xh0, xh1, xh2, xh3 = s[_C4_X], s[_C4_X + 1], s[_C4_X + 2], s[_C4_X + 3]
    e1 = 0.0
    e2 = 0.0
    acc1 = 0.0
    acc2 = 0.0
    sf[0] = 1.0
    for j in range(7):                         # sigma_f = [1, s(V_f^T xhat)], W_f^T sigma_f
        o = _C4_VF + j
        a = xh0 * s[o] + xh1 * s[o + 7] + xh2 * s[o + 14] + xh3 * s[o + 21]
        sf[1 + j] = 1.0 / (1.0 + math.exp(-a))
    for j in range(8):
        acc1 += sf[j] * s[_C4_WF + 2 * j]
        acc2 += sf[j] * s[_C4_WF + 2 * j + 1]
    tn1 = 0.0
    tn2 = 0.0
    for i in range(2):                         # sum_i W_gi^T sigma_gi u_i
        ui = u1 if i == 0 else u2
        sg[i, 0] = 1.0
        for j in range(7):
            o = _C4_VG + 28 * i + j
            a = xh0 * s[o] + xh1 * s[o + 7] + xh2 * s[o + 14] + xh3 * s[o + 21]
            sg[i, 1 + j] = 1.0 / (1.0 + math.exp(-a))
        for j in range(8):
            v = sg[i, j] * ui
            o = _C4_WG + 16 * i + 2 * j
            tn1 += v * s[o]
            tn2 += v * s[o + 1]
    for i in range(2):
        xt = y[i] - s[_C4_X + i]
        pf, xf = s[_C4_F + i], s[_C4_F + 2 + i]
        K = prm[21 + i]
        eta = pf - K * xt
        ds[_C4_F + i] = prm[25 + i] * pf - xf + prm[27 + i] * xt
        ds[_C4_F + 2 + i] = pf - prm[23 + i] * xf - K * xt
        e = xt + xf
        a = (acc1 if i == 0 else acc2) + (tn1 if i == 0 else tn2)
        a += prm[29 + i] * eta
        a += prm[31 + i] * xt
        ds[_C4_X + 2 + i] = a + _sgn(e) * prm[33 + i]
        ds[_C4_X + i] = s[_C4_X + 2 + i]
        if i == 0:
            e1 = e
        else:
            e2 = e
    if prm[35] == 0.0:                         # adapt: false
        for j in range(_C4_WF, _C4_NS):
            ds[j] = 0.0
        return
    gwf, gvf, gwg, gvg, on, b2, den = prm[36], prm[37], prm[38], prm[39], prm[40], prm[41], prm[42]
    # W_f' = proj[Gw sigma_f e^T], V_f' = proj[Gv xhat ((W_f[1:] e) * s')^T]
    for j in range(8):
        ds[_C4_WF + 2 * j] = sf[j] * e1 * gwf
        ds[_C4_WF + 2 * j + 1] = sf[j] * e2 * gwf
    _proj_identity(s, _C4_WF, ds, 16, on, b2, den)
    for j in range(7):
        sc = sf[1 + j]
        w = (s[_C4_WF + 2 * (j + 1)] * e1 + s[_C4_WF + 2 * (j + 1) + 1] * e2) * ((1.0 - sc) * sc)
        o = _C4_VF + j
        ds[o] = xh0 * w * gvf
        ds[o + 7] = xh1 * w * gvf
        ds[o + 14] = xh2 * w * gvf
        ds[o + 21] = xh3 * w * gvf
    _proj_identity(s, _C4_VF, ds, 28, on, b2, den)
    # W_gi' = proj[Gw sigma_gi u_i e^T], V_gi' = proj[Gv xhat u_i ((W_gi[1:] e) * s')^T]
    for i in range(2):
        ui = u1 if i == 0 else u2
        og = _C4_WG + 16 * i
        for j in range(8):
            v = sg[i, j] * ui
            ds[og + 2 * j] = v * e1 * gwg
            ds[og + 2 * j + 1] = v * e2 * gwg
        for j in range(7):
            o = _C4_VG + 28 * i + j
            sc = sg[i, 1 + j]
            w = (s[og + 2 * (j + 1)] * e1 + s[og + 2 * (j + 1) + 1] * e2) * ((1.0 - sc) * sc)
            w = w * ui
            ds[o] = xh0 * w * gvg
            ds[o + 7] = xh1 * w * gvg
            ds[o + 14] = xh2 * w * gvg
            ds[o + 21] = xh3 * w * gvg
        _proj_identity(s, _C4_VG + 28 * i, ds, 28, on, b2, den)
        _proj_identity(s, og, ds, 16, on, b2, den)


@njit(error_model="numpy")
def _ch4_loop(n, h, prm, s, rng, X):
    """RK4 over the continuous states; at every grid point t_k (the sampled blocks run at the
    step, 1 kHz) the sampled outputs first (noise y_k = q(t_k) + n_k, the differences), the
    filter's p(0) = K xtilde(0) at t_0, the outputs logged, then the sampled updates (the next
    noise sample drawn, the histories shifted); the sampled outputs are held over the step."""
    ns = s.shape[0]
    k1, k2, k3, k4, tmp = np.empty(ns), np.empty(ns), np.empty(ns), np.empty(ns), np.empty(ns)
    sf, sg, out = np.empty(8), np.empty((2, 8)), np.empty(4)
    y, vb, vc, nk = np.empty(2), np.empty(2), np.empty(2), np.empty(2)
    hb, hc0, hc1 = np.empty(2), np.empty(2), np.empty(2)     # u_{k-1} (bd); u_{k-1}, u_{k-2} (cd)
    sig1, sig2, gb, gc = prm[43], prm[44], prm[45], prm[46]
    nk[0] = rng.standard_normal() * sig1                     # the noise block's start()
    nk[1] = rng.standard_normal() * sig2
    b1, b2, b3 = h / 6.0, h / 3.0, h / 3.0                   # the engine's B h of RK4
    for k in range(n + 1):
        t = k * h
        for i in range(2):                                   # sampled outputs at t_k
            y[i] = s[i] + nk[i]
            if k == 0:
                vb[i] = 0.0
                vc[i] = 0.0
            else:
                vb[i] = (y[i] - hb[i]) * gb
                vc[i] = (y[i] - hc1[i]) * gc
        if k == 0:                                           # filter: p(0) = K xtilde(0)
            for i in range(2):
                s[_C4_F + i] = prm[21 + i] * (y[i] - s[_C4_X + i])
        ch4_rhs(t, s, k1, y, vb, prm, sf, sg, out)
        for i in range(2):
            X[k, i] = s[i]
            X[k, 2 + i] = s[2 + i]
            X[k, 4 + i] = y[i]
            X[k, 6 + i] = out[i]
            X[k, 8 + i] = vb[i]
            X[k, 10 + i] = vc[i]
            X[k, 12 + i] = out[2 + i]
            X[k, 14 + i] = s[_C4_HG + 2 + i]
            X[k, 16 + i] = s[_C4_X + 2 + i]
            X[k, 18 + i] = s[_C4_X + i]
        if k == n:
            break
        nk[0] = rng.standard_normal() * sig1                 # sampled updates at t_k
        nk[1] = rng.standard_normal() * sig2
        for i in range(2):
            if k == 0:
                hc1[i] = y[i]
            else:
                hc1[i] = hc0[i]
            hc0[i] = y[i]
            hb[i] = y[i]
        for j in range(ns):
            tmp[j] = s[j] + 0.5 * h * k1[j]
        ch4_rhs(t + 0.5 * h, tmp, k2, y, vb, prm, sf, sg, out)
        for j in range(ns):
            tmp[j] = s[j] + 0.5 * h * k2[j]
        ch4_rhs(t + 0.5 * h, tmp, k3, y, vb, prm, sf, sg, out)
        for j in range(ns):
            tmp[j] = s[j] + 1.0 * h * k3[j]
        ch4_rhs(t + 1.0 * h, tmp, k4, y, vb, prm, sf, sg, out)
        for j in range(ns):
            s[j] += b1 * k1[j] + b2 * k2[j] + b3 * k3[j] + b1 * k4[j]
    return X


def _uniform(g, name):
    """The one value of a gain that must be a multiple of I here (the fused loop's metric)."""
    g = np.asarray(g, dtype=float).ravel()
    if not np.all(g == g[0]):
        raise ValueError(f"fused ch4: {name} must be a multiple of I, got {g}")
    return float(g[0])


_CH4_CACHE: dict = {}


def ch4_setup(path=None, overrides=()) -> tuple:
    """(prm, s0, seed, h) of diagrams/ch4_observer.yaml (or ``path`` with ``overrides``), read
    from the diagram's own blocks after their start(): the gains, the noise sigma and the
    DNN's initial weights (drawn by the block from its stream). Cached per (path, overrides)."""
    from fmuloop.runner.app.api import compile_diagram, load_diagram
    path = Path(path) if path is not None else \
        Path(__file__).resolve().parents[1] / "diagrams" / "ch4_observer.yaml"
    key = (str(path), tuple(overrides))
    if key in _CH4_CACHE:
        return _CH4_CACHE[key]
    d = load_diagram(path, overrides=list(overrides))
    sim = d.spec.simulation
    if sim.solver != "rk4":
        raise ValueError(f"fused ch4 integrates with rk4, the diagram says {sim.solver}")
    ref_q = [str(e).replace(" ", "") for e in d.spec.blocks["ref"].params.get("q", ())]
    if ref_q != ["0.5*sin(2*t)", "0.5*cos(2*t)"]:
        raise ValueError(f"fused ch4 has the reference 0.5 [sin 2t, cos 2t] written in, the "
                         f"diagram's is {ref_q}")
    with compile_diagram(d) as c:
        c.start()
        b = c.blocks
        x = {sl.name: sl.x for sl in c.plan.slots}
        plant, ctrl, xian, hg, filt, dnn, noise = (b[k] for k in (
            "plant", "ctrl", "xian", "high_gain", "filter", "dnn", "noise"))
        for k in ("bd", "cd", "noise"):
            if b[k].sample_period != sim.step:
                raise ValueError(f"fused ch4: {k} must sample at the step")
        if (dnn.order, dnn.n, dnn.m, dnn.L_f, dnn.L_g, dnn.activation) != (2, 2, 2, 7, 7,
                                                                          "sigmoid"):
            raise ValueError("fused ch4: the DNN observer must be order 2, n = m = 2, "
                             "L_f = L_g = 7, sigmoid")
        if xian.velocity != "xhat_dot" or hg.velocity != "z" or filt.xtilde0 is not None:
            raise ValueError("fused ch4: xian velocity xhat_dot, high_gain z, filter xtilde0 "
                             "from its input")
        q = dnn.proj.q
        prm = np.array([*plant.kernel_params, *ctrl.kernel_params,
                        *xian.K0, *xian.K1, *xian.K2, *hg._l1, *hg._l2,
                        *filt.K, *filt.alpha, *filt._a_p, *filt._b_p,
                        *dnn._c_eta, *dnn._c_xt, *dnn.beta1, float(dnn.adapt),
                        _uniform(dnn.gwf, "gamma_wf"), _uniform(dnn.gvf, "gamma_vf"),
                        _uniform(dnn.gwg, "gamma_wg"), _uniform(dnn.gvg, "gamma_vg"),
                        float(q[0]), float(q[1]), float(q[2]),
                        *noise.sigma, 1.0 / b["bd"].sample_period,
                        1.0 / (2 * b["cd"].sample_period)], dtype=float)
        s0 = np.concatenate([np.ravel(a) for k in ("plant", "xian", "high_gain", "filter", "dnn")
                             for a in x[k]])
    assert s0.size == _C4_NS and prm.size == 47, (s0.size, prm.size)
    _CH4_CACHE[key] = out = (prm, s0, int(sim.seed), float(sim.step))
    return out


def ch4(stop_time: float = 10.0, path=None, overrides=()) -> np.ndarray:
    """Rows of the diagram's logged signals (``CH4_LOG``, two columns each) per step of
    diagrams/ch4_observer.yaml (RK4 at its step), with the gains, initial weights and noise
    stream of the diagram (the noise drawn in the loop from the block's own generator,
    ``block_rng(seed, "noise")``, as the block draws it)."""
    from fmuloop.runner.engine.master import block_rng
    prm, s0, seed, h = ch4_setup(path, overrides)
    n = int(round(stop_time / h))
    return _ch4_loop(n, h, prm, s0.copy(), block_rng(seed, "noise"), np.empty((n + 1, 20)))
