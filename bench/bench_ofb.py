"""Benchmark of chapter 5: microseconds per 1 ms step of diagrams/ch5_ofb.yaml (rk4).

1. the proposed diagram through the engine (fmuloop.runner.app.api), full logging and with
   logging, metrics and plots reduced to one signal;
2. the fused NumPy loop of the same equations (bench/fused_ofb.py), in the same process, with
   the engine's initial weights, and how far its trajectory is from the engine's.

    python bench/bench_ofb.py [--stop 20] [--repeat 3]

Ratios measured in one process stay meaningful on a loaded machine; absolute figures do not.
"""
from __future__ import annotations

import argparse
import importlib.util
import time
from pathlib import Path

import numpy as np
from docs_report import run  # noqa: E402  (bench/docs_report.py, next to this script)

ROOT = Path(__file__).resolve().parents[1]

from fmuloop.runner.app.api import load_diagram, run_diagram  # noqa: E402
from fmuloop.runner.engine.master import block_rng  # noqa: E402

_spec = importlib.util.spec_from_file_location("fused_ofb", ROOT / "bench" / "fused_ofb.py")
fused = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fused)

DIAGRAM = ROOT / "diagrams" / "ch5_ofb.yaml"


def best(fn, repeat: int):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stop", type=float, default=20.0, help="run length (s)")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    stop = [f"simulation.stop_time={a.stop}"]
    d_full = load_diagram(DIAGRAM, stop)
    d_red = load_diagram(DIAGRAM, stop + ["log=[plant.q]", "metrics={}", "plots=[]"])
    steps = round(a.stop / 1e-3)
    e_full, res = best(lambda: run_diagram(d_full, out_dir=None, plots=False), a.repeat)
    e_red, _ = best(lambda: run_diagram(d_red, out_dir=None, plots=False), a.repeat)
    rng = block_rng(1, "dnn")                       # the engine's draw: W, then V
    W0, V0 = rng.uniform(0.1, 0.3, (8, 2)), rng.uniform(0.1, 0.3, (4, 7))
    f, (t, Q, U) = best(lambda: fused.ch5_ofb(a.stop, W0=W0, V0=V0), a.repeat)
    us = lambda s: 1e6 * s / steps  # noqa: E731
    print(f"ch5_ofb, {steps} steps of 1 ms (rk4), best of {a.repeat}:")
    print(f"  engine, full logging and metrics   : {us(e_full):8.1f} us/step ({e_full / f:.2f} x fused)")
    print(f"  engine, one logged signal          : {us(e_red):8.1f} us/step ({e_red / f:.2f} x fused)")
    print(f"  fused NumPy loop, same equations   : {us(f):8.1f} us/step")
    dq = np.max(np.abs(res.signals["plant.q"] - Q))
    du = np.max(np.abs(res.signals["zoh.y"] - U))
    print(f"  engine vs fused: max |q| diff {dq:.2e} rad, max |u| diff {du:.2e} N m")
    if a.stop >= 20.0:
        err, tau = fused.table_numbers(t, Q, U)
        print(f"  fused Table 5-1 numbers: error {np.round(err, 4)} deg, torque {np.round(tau, 4)} N m")


if __name__ == "__main__":
    raise SystemExit(run(main, __file__))
