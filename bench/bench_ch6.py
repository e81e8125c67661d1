"""Benchmark of Chapter 6 (diagrams/ch6_delay.yaml), ratios measured in one process/run:

1. microseconds per 1 ms step of the whole diagram through the engine against the fused NumPy
   loop of the same equations (bench/fused_ch6.py), same process, same run length;
2. the wall time of the Table 6-1 and 6-2 sweeps (12 runs) on local processes against serial
   (``--workers 1``), with the speed-up.

    python bench/bench_ch6.py [--stop 5] [--sweep-stop 20] [--workers 2] [--no-sweeps]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from docs_report import run  # noqa: E402  (bench/docs_report.py, next to this script)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

import fused_ch6  # noqa: E402

from fmuloop.runner.app.api import load_diagram, run_diagram  # noqa: E402

DIAGRAM = ROOT / "diagrams" / "ch6_delay.yaml"
SWEEPS = [ROOT / "diagrams" / "ch6_table6_1.yaml", ROOT / "diagrams" / "ch6_table6_2.yaml"]


def per_step(stop: float, repeat: int) -> tuple[float, float, dict, dict]:
    """Best-of-``repeat`` us/step of the engine (no signals logged: metrics only, as a tune
    evaluation runs) and of the fused loop."""
    d = load_diagram(DIAGRAM, [f"simulation.stop_time={stop}", "log=[]"])
    run_diagram(load_diagram(DIAGRAM, ["simulation.stop_time=0.01"]), plots=False)   # warm up
    eng, fus = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = run_diagram(d, plots=False)
        eng.append((time.perf_counter() - t0) / res.steps * 1e6)
        kw = fused_ch6.from_diagram(d)
        t0 = time.perf_counter()
        _, m = fused_ch6.ch6(**kw)
        fus.append((time.perf_counter() - t0) / res.steps * 1e6)
    return min(eng), min(fus), res.metrics, m


def sweep_wall(stop: float, workers: int) -> float:
    from fmuloop.runner.app.sweep import check_variants, load_sweep, run_sweep

    sets = [f"simulation.stop_time={stop}"]
    total = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for f in SWEEPS:
            sw = load_sweep(f)
            check_variants(sw, str(DIAGRAM), sets)
            t0 = time.perf_counter()
            rows, _ = run_sweep(sw, str(DIAGRAM), sets, Path(tmp) / f"{f.stem}-{workers}",
                                workers=workers, resume=False)
            total += time.perf_counter() - t0
            bad = [r["variant"] for r in rows if r["status"] != "ok"]
            if bad:
                raise SystemExit(f"{f.name}: variants {bad} failed")
    return total


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stop", type=float, default=5.0, help="run length of the per-step bench")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--sweep-stop", type=float, default=None,
                    help="run length of the sweep runs (default: the diagram's)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-sweeps", action="store_true")
    a = ap.parse_args(argv)
    eng, fus, me, mf = per_step(a.stop, a.repeat)
    print(f"ch6_delay.yaml through the engine (rk4, 1 ms) : {eng:8.1f} us/step")
    print(f"fused NumPy loop of the same equations      : {fus:8.1f} us/step")
    print(f"engine / fused                              : {eng / fus:8.2f}")
    print(f"  metrics agree: engine {me['rms_tracking']} / fused {mf['rms_tracking']}")
    if a.no_sweeps:
        return
    stop = a.sweep_stop or load_diagram(DIAGRAM).spec.simulation.stop_time
    serial = sweep_wall(stop, 1)
    par = sweep_wall(stop, a.workers)
    print(f"Tables 6-1 + 6-2 sweeps (12 runs of {stop:g} s): serial {serial:.1f} s, "
          f"{a.workers} workers {par:.1f} s, speed-up {serial / par:.2f}x")


if __name__ == "__main__":
    raise SystemExit(run(main, __file__))
