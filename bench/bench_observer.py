"""Benchmark of chapter 4: microseconds per 1 ms step (rk4: 4 stages per step).

1. the whole ch4 diagram (diagrams/ch4_observer.yaml) through the engine (fmuloop.runner.app.api);
2. the DNN observer block alone: one step = 4 x (output + derivative), the calls rk4 makes;
3. a fused NumPy loop of the same observer + filter equations (one rhs function on one state
   vector, rk4), in the same process, for the engine/block overhead comparison.

    python bench/bench_observer.py [--steps 2000]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from fmuloop.blocks.filters import DynamicFilter
from fmuloop.blocks.observers import DNNObserver
from fmuloop.runner.app.api import load_diagram, run_diagram
from docs_report import run  # noqa: E402  (bench/docs_report.py, next to this script)

DIAGRAM = Path(__file__).resolve().parents[1] / "diagrams" / "ch4_observer.yaml"


def bench_engine(stop: float = 10.0) -> float:
    d = load_diagram(DIAGRAM, overrides=[f"simulation.stop_time={stop}"])
    t0 = time.perf_counter()
    res = run_diagram(d, out_dir=None, plots=False)
    return (time.perf_counter() - t0) / res.steps * 1e6


def bench_block(steps: int) -> float:
    obs = DNNObserver()
    st = obs.start(0.0, np.random.default_rng(1))
    x = tuple(np.array(st[k], dtype=float) for k in obs.states)
    dx = tuple(np.zeros_like(v) for v in x)
    u = (np.array([0.1, 0.2]), np.array([1.0, -2.0]), np.array([0.01, 0.02]), np.array([0.0, 0.1]))
    y = tuple(np.zeros(s) for s in obs.out_shapes().values())
    out, der = obs.output, obs.derivative
    t0 = time.perf_counter()
    for i in range(steps):
        for _ in range(4):
            out(0.0, x, u, y)
            der(0.0, x, u, dx)
    return (time.perf_counter() - t0) / steps * 1e6


def fused_observer(seed: int = 1):
    """The same equations (4-6)-(4-9), (4-12), (4-18) for n = m = 2, L = 7, written as one rhs
    on one state vector [xhat(4), W_f(8x2), V_f(4x7), W_g(16x2), V_g(8x7), p(2), xf(2)]."""
    n, L = 2, 7
    k = a = 7.0
    g, b1, G = 8.0, 6.0, 3.0
    K = k + a
    rng = np.random.default_rng(seed)
    sizes = [(4,), (8, 2), (4, 7), (16, 2), (8, 7), (2,), (2,)]
    X = np.concatenate([np.zeros(4)] + [rng.uniform(-1, 1, s).ravel() for s in sizes[1:5]]
                       + [np.zeros(2), np.zeros(2)])
    offs = np.cumsum([0] + [int(np.prod(s)) for s in sizes])

    def views(V):
        return [V[offs[i]:offs[i + 1]].reshape(s) for i, s in enumerate(sizes)]

    def sig(z):
        s = 1.0 / (1.0 + np.exp(-z))
        return np.concatenate(([1.0], s)), s * (1.0 - s)

    def rhs(V, D, y, u):
        xh, Wf, Vf, Wg, Vg, p, xf = views(V)
        dxh, dWf, dVf, dWg, dVg, dp, dxf = views(D)
        xt = y - xh[:n]
        eta = p - K * xt
        e = xt + xf
        sf, sdf = sig(xh @ Vf)
        s1, sd1 = sig(xh @ Vg[:4])
        s2, sd2 = sig(xh @ Vg[4:])
        sgu = np.concatenate((s1 * u[0], s2 * u[1]))
        v = -(g * K + 2 * a) * eta + (g - a * a) * xt + b1 * np.sign(e)
        dxh[:2] = xh[2:]
        dxh[2:] = sf @ Wf + sgu @ Wg + v
        dWf[:] = G * np.outer(sf, e)
        dVf[:] = G * np.outer(xh, (Wf[1:] @ e) * sdf)
        dWg[:] = G * np.outer(sgu, e)
        we = Wg @ e
        dVg[:4] = G * np.outer(xh, we[1:8] * sd1 * u[0])
        dVg[4:] = G * np.outer(xh, we[9:16] * sd2 * u[1])
        dp[:] = -(K + a) * p - xf + (K * K + 1) * xt
        dxf[:] = p - a * xf - K * xt
    return X, rhs


def bench_fused(steps: int) -> float:
    X, rhs = fused_observer()
    h = 1e-3
    k1, k2, k3, k4 = (np.zeros_like(X) for _ in range(4))
    y, u = np.array([0.1, 0.2]), np.array([1.0, -2.0])
    t0 = time.perf_counter()
    for _ in range(steps):
        rhs(X, k1, y, u)
        rhs(X + 0.5 * h * k1, k2, y, u)
        rhs(X + 0.5 * h * k2, k3, y, u)
        rhs(X + h * k3, k4, y, u)
        X += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return (time.perf_counter() - t0) / steps * 1e6


def bench_block_with_filter(steps: int) -> float:
    """Observer + filter blocks, rk4-like: what the fused loop computes, through blocks."""
    obs, flt = DNNObserver(), DynamicFilter()
    st = obs.start(0.0, np.random.default_rng(1))
    x = tuple(np.array(st[k], dtype=float) for k in obs.states)
    dx = tuple(np.zeros_like(v) for v in x)
    xf_, dxf_ = (np.zeros(2), np.zeros(2)), (np.zeros(2), np.zeros(2))
    yo = tuple(np.zeros(s) for s in obs.out_shapes().values())
    yf = (np.zeros(2), np.zeros(2))
    uo = (np.array([0.1, 0.2]), np.array([1.0, -2.0]), yf[0], yf[1])
    uf = (yo[3],)
    t0 = time.perf_counter()
    for _ in range(steps):
        for _ in range(4):
            obs.output(0.0, x, uo, yo)
            flt.output(0.0, xf_, uf, yf)
            obs.derivative(0.0, x, uo, dx)
            flt.derivative(0.0, xf_, uf, dxf_)
    return (time.perf_counter() - t0) / steps * 1e6


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--stop", type=float, default=10.0, help="engine run length (s)")
    a = ap.parse_args(argv)
    print(f"whole ch4 diagram through the engine (rk4)   : {bench_engine(a.stop):8.1f} us/step")
    print(f"DNN observer block alone, 4x(output+deriv)   : {bench_block(a.steps):8.1f} us/step")
    print(f"DNN observer + filter blocks, 4x(out+deriv)  : "
          f"{bench_block_with_filter(a.steps):8.1f} us/step")
    print(f"fused NumPy observer + filter, rk4           : {bench_fused(a.steps):8.1f} us/step")


if __name__ == "__main__":
    raise SystemExit(run(main, __file__))
