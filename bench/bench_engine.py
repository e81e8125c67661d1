"""Benchmark: fmuloop.runner.app.api.run_diagram against the hand-written fused NumPy loops of
bench/fused.py (same equations, RK4, 1 ms, same process).

    python bench/bench_engine.py [--repeat 3]

For each diagram it prints the engine's microseconds per step with full logging (the log: list
of the diagram, 1 sample per step) and with logging reduced to one signal, the fused loop's,
and the ratios. Wall time of run_diagram includes building the plan and computing metrics
(a few ms); the best of ``--repeat`` runs is reported. Plots are off.
"""
from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path
from docs_report import run  # noqa: E402  (bench/docs_report.py, next to this script)

ROOT = Path(__file__).resolve().parents[1]

from fmuloop.runner.app.api import load_diagram, run_diagram  # noqa: E402
from timing import best  # noqa: E402  (bench/timing.py, next to this script)

_spec = importlib.util.spec_from_file_location("fused", ROOT / "bench" / "fused.py")
fused = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fused)

CASES = {
    "pd_robot": (ROOT / "diagrams" / "pd_robot.yaml", 10_000, lambda: fused.pd_robot(),
                 ["log=[plant.q]", "metrics={}", "plots=[]"]),
    "ch3_identifier_rise": (ROOT / "diagrams" / "ch3_identifier_rise.yaml", 8_000,
                            lambda: fused.ch3(), ["log=[plant.q]", "metrics={}", "plots=[]"]),
}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    print(f"{'diagram':22s} {'engine log':>12s} {'engine 1sig':>12s} {'fused':>10s} "
          f"{'ratio log':>10s} {'ratio 1sig':>11s}   (us/step, best of {args.repeat})")
    for name, (path, steps, fused_fn, reduced) in CASES.items():
        d_full = load_diagram(path)
        d_red = load_diagram(path, overrides=reduced)
        e_full = best(lambda: run_diagram(d_full, out_dir=None, plots=False), args.repeat)
        e_red = best(lambda: run_diagram(d_red, out_dir=None, plots=False), args.repeat)
        f = best(fused_fn, args.repeat)
        us = lambda s: 1e6 * s / steps  # noqa: E731
        print(f"{name:22s} {us(e_full):12.1f} {us(e_red):12.1f} {us(f):10.1f} "
              f"{e_full / f:10.2f} {e_red / f:11.2f}")


if __name__ == "__main__":
    raise SystemExit(run(main, __file__))
