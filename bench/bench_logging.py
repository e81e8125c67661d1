"""Benchmark: what logging costs a compiled run, per step (issue 23: "signals.csv written every
step costs 2-5x the loop itself on pd_robot").

    python bench/bench_logging.py [--repeat 5] [--only pd_robot,ch4]

Per diagram, on the compiled backend, in this process and not supervised: the marginal CPU
microseconds per step of this process (all its threads: the loop, the recorder, the CSV
formatting and writing), (T(2n) - T(n)) / n, best of ``--repeat``, the cases in turns:

* ``bare``: nothing logged and no metrics, no output folder (the loop alone);
* ``memory``: the diagram's log and metrics, kept in memory (``out_dir=None``);
* ``files``: the same into an output folder (signals.csv, metrics.json, run.json), as
  ``fmuloop run --out`` writes them.

CPU time, not wall time: a loaded machine moves it far less.
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from docs_report import run  # noqa: E402  (bench/docs_report.py, next to this script)

from fmuloop.runner.app.api import load_diagram, run_diagram  # noqa: E402

CASES = {"pd_robot": (ROOT / "diagrams" / "pd_robot.yaml", 100000),
         "ch4": (ROOT / "diagrams" / "ch4_observer.yaml", 10000)}
KINDS = ("bare", "memory", "files")


def runner(path: Path, kind: str):
    extra = ["log=[]", "metrics={}"] if kind == "bare" else []

    def go(stop: float) -> float:
        d = load_diagram(path, overrides=["simulation.backend=compiled", "plots=[]",
                                          f"simulation.stop_time={stop:.9g}", *extra])
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "out" if kind == "files" else None
            t0 = time.process_time()
            res = run_diagram(d, out_dir=out, plots=False, supervise=False)
            dt = time.process_time() - t0
        if res.backend.get("backend") != "compiled":
            raise SystemExit(f"{path.name}: not compiled: {res.backend}")
        return dt
    return go


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--only", default=",".join(CASES))
    args = ap.parse_args(argv)
    print(f"{'diagram':10s} " + " ".join(f"{k:>9s}" for k in KINDS)
          + f" {'memory/bare':>12s} {'files/bare':>11s}"
          f"   (marginal CPU us/step, best of {args.repeat})")
    for name in filter(None, args.only.split(",")):
        path, n = CASES[name]
        h = load_diagram(path).spec.simulation.step
        runs = {k: runner(path, k) for k in KINDS}
        best = {k: [math.inf, math.inf] for k in KINDS}
        for k in KINDS:
            runs[k](n * h)                          # load the compiled code once
        for _ in range(args.repeat):                # in turns: a slow spell hits all
            for k in KINDS:
                for i, m in enumerate((n, 2 * n)):
                    best[k][i] = min(best[k][i], runs[k](m * h))
        us = {k: 1e6 * (best[k][1] - best[k][0]) / n for k in KINDS}
        print(f"{name:10s} " + " ".join(f"{us[k]:9.3f}" for k in KINDS)
              + f" {us['memory'] / us['bare']:12.2f} {us['files'] / us['bare']:11.2f}",
              flush=True)


if __name__ == "__main__":
    raise SystemExit(run(main, __file__))
