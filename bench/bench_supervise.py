"""Benchmark: the cost of supervised runs (issue 13), a run's time loop in a forked child that
the parent watches, against the same run in this process.

    python bench/bench_supervise.py [--repeat 5] [--stop 10] [--no-fmu]

Diagrams: pd_robot, the Chapter 4 study (ch4_observer) and its FMU variant (ch4_observer_fmu,
the robot FMU built into a temporary folder; skipped with --no-fmu or without a C compiler),
``stop_time`` 10 s at 1 ms, results written to a temporary folder, no plots. Per run:

* loop us/step: ``RunResult.wall_time / steps``, the time loop (blocks started to last step)
  timed where it runs (in the child when supervised);
* outside ms: the rest of ``run_diagram`` (compile, fork, recorder and metrics set-up,
  publishing, reaping the child): the start-up and tear-down cost;
* total: the wall time of ``run_diagram``.

Repetitions alternate which path goes first; the ratios (supervised / in-process) are taken per
repetition and their median is printed, so the drift of a loaded machine cancels. The figures
of one machine: read the ratios, not the absolute numbers.
"""
from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
from pathlib import Path
from docs_report import run  # noqa: E402  (bench/docs_report.py, next to this script)

ROOT = Path(__file__).resolve().parents[1]

from fmuloop.runner.app.api import load_diagram, run_diagram  # noqa: E402


def one(d, supervise: bool, out: Path) -> tuple[float, float, float]:
    """(loop us/step, outside ms, total s) of one run."""
    t0 = time.perf_counter()
    res = run_diagram(d, out_dir=out, plots=False, supervise=supervise)
    total = time.perf_counter() - t0
    return 1e6 * res.wall_time / res.steps, 1e3 * (total - res.wall_time), total


def cases(stop: float, fmu_dir: Path | None) -> dict:
    over = [f"simulation.stop_time={stop}"]
    out = {"pd_robot": load_diagram(ROOT / "diagrams" / "pd_robot.yaml", over),
           "ch4_observer": load_diagram(ROOT / "diagrams" / "ch4_observer.yaml", over)}
    if fmu_dir is not None:
        from fmuloop.fmus.build import build
        fmu = build("two_link_robot", fmu_dir, fmi_version="2.0")[0]
        out["ch4_observer_fmu"] = load_diagram(ROOT / "diagrams" / "ch4_observer_fmu.yaml",
                                               over + [f"blocks.plant.path={fmu}"])
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--stop", type=float, default=10.0, help="simulated seconds (default 10)")
    ap.add_argument("--no-fmu", action="store_true", help="skip the FMU diagram")
    args = ap.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="bench_supervise_"))
    try:
        fmu_dir = None if args.no_fmu or shutil.which("gcc") is None else work / "fmus"
        diagrams = cases(args.stop, fmu_dir)
        print(f"{'diagram':18s} {'path':11s} {'loop us/step':>13s} {'outside ms':>11s} "
              f"{'total s':>8s}   (medians of {args.repeat}, alternating order)")
        for name, d in diagrams.items():
            runs = {False: [], True: []}
            one(d, False, work / "warm")               # imports, caches
            for rep in range(args.repeat):
                order = (False, True) if rep % 2 == 0 else (True, False)
                for sup in order:
                    runs[sup].append(one(d, sup, work / f"{name}-{rep}-{sup}"))
            for sup, label in ((False, "in-process"), (True, "supervised")):
                med = [statistics.median(r[k] for r in runs[sup]) for k in range(3)]
                print(f"{name:18s} {label:11s} {med[0]:13.2f} {med[1]:11.1f} {med[2]:8.3f}")
            pairs = list(zip(runs[True], runs[False]))
            ratio = [[s[k] / u[k] for s, u in pairs] for k in range(3)]
            med = [statistics.median(r) for r in ratio]
            extra = statistics.median(s[1] - u[1] for s, u in pairs)
            print(f"{name:18s} {'ratio':11s} {med[0]:13.3f} {med[1]:11.3f} {med[2]:8.3f}"
                  f"   (supervised / in-process; start-up + tear-down {extra:+.1f} ms; "
                  f"per-pair loop {min(ratio[0]):.3f}..{max(ratio[0]):.3f}, "
                  f"total {min(ratio[2]):.3f}..{max(ratio[2]):.3f})")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    raise SystemExit(run(main, __file__))
