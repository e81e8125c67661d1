"""Benchmark: the cost per step of lossless results (issue 25) against the code before them.

    python bench/bench_lossless.py [--base COMMIT] [--repeat 5] [--only pd_robot/compiled]

Before (A): the commit ``--base`` (default: the one issue 25's branch started from), exported
into a temporary folder and imported from there (``compare_checkouts.export`` and ``site``). After (B): this
checkout. Each side runs in its own long-lived worker process (a package can be imported
once per process); the script asks them in turns, A then B then B then A ..., for the same
run, so a slow spell of a loaded machine falls on both.

Runs: pd_robot and the Chapter 4 study (ch4_observer), interpreted and compiled, each
supervised (the lossless path: its rows in memory shared with the parent) and in-process,
results written to a temporary folder, no plots. Per run the loop's microseconds per step
(``RunResult.wall_time / steps``, the time loop with its recording and metrics, where it
runs); printed: the best of ``--repeat`` of each side and the ratio B / A.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from compare_checkouts import export, site  # noqa: E402  (bench/, next to this script)
from docs_report import run  # noqa: E402  (bench/docs_report.py, next to this script)

ROOT = Path(__file__).resolve().parents[1]
BASE = "95faa42"                      # where issue 25's branch started
#: (diagram, backend, simulated seconds): compiled runs are longer (0.5-9 us per step)
CASES = [("pd_robot", "interpreted", 10), ("pd_robot", "compiled", 200),
         ("ch4_observer", "interpreted", 4), ("ch4_observer", "compiled", 40)]


def worker() -> None:
    """Serve runs: one JSON request per stdin line, one JSON answer per stdout line."""
    from fmuloop.runner.app.api import load_diagram, run_diagram
    for line in sys.stdin:
        q = json.loads(line)
        d = load_diagram(q["diagram"], [f"simulation.stop_time={q['stop']}",
                                        f"simulation.backend={q['backend']}"])
        with tempfile.TemporaryDirectory() as out:
            t0 = time.perf_counter()
            res = run_diagram(d, out_dir=out, plots=False, supervise=q["supervise"])
            total = time.perf_counter() - t0
        print(json.dumps({"us": 1e6 * res.wall_time / res.steps, "total": total,
                          "backend": res.backend.get("backend")}), flush=True)


def unpack(commit: str, where: Path) -> Path:
    """A folder from which the package of ``commit`` imports (compare_checkouts.py: the tree
    exported with ``git archive``, mapped as pyproject.toml maps it)."""
    return site(export(commit, where / "src"), where / "pkg")


class Side:
    def __init__(self, name: str, path: Path | None, cache: Path):
        env = {**os.environ, "FMULOOP_CACHE_DIR": str(cache)}
        if path is not None:
            env["PYTHONPATH"] = str(path)
        self.name = name
        self.p = subprocess.Popen([sys.executable, __file__, "--worker"], env=env,
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                  cwd=ROOT)

    def run(self, **q) -> dict:
        self.p.stdin.write(json.dumps(q) + "\n")
        self.p.stdin.flush()
        line = self.p.stdout.readline()
        if not line:
            raise RuntimeError(f"worker {self.name} died")
        return json.loads(line)

    def close(self) -> None:
        self.p.stdin.close()
        self.p.wait()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--base", default=BASE)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--only", default=None, metavar="DIAGRAM/BACKEND",
                    help="one case, e.g. pd_robot/compiled")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.worker:
        return worker()
    with tempfile.TemporaryDirectory(prefix="bench_lossless_") as tmp:
        tmp = Path(tmp)
        base = Side("A", unpack(a.base, tmp / "base"), tmp / "cache-a")
        new = Side("B", None, tmp / "cache-b")
        try:
            print(f"A = {a.base} (before), B = this checkout; loop us/step, best of "
                  f"{a.repeat}, runs alternating")
            print(f"{'diagram':14s} {'backend':11s} {'mode':11s} {'A us/step':>10s} "
                  f"{'B us/step':>10s} {'B/A':>6s}")
            for diagram, backend, stop in CASES:
                if a.only is not None and a.only != f"{diagram}/{backend}":
                    continue
                for supervise in (True, False):
                    q = {"diagram": str(ROOT / "diagrams" / f"{diagram}.yaml"), "stop": stop,
                         "backend": backend, "supervise": supervise}
                    base.run(**{**q, "stop": 0.01}), new.run(**{**q, "stop": 0.01})  # warm
                    best = {"A": [], "B": []}
                    for k in range(a.repeat):
                        order = (base, new) if k % 2 == 0 else (new, base)
                        for side in order:
                            r = side.run(**q)
                            assert r["backend"] == backend, r
                            best[side.name].append(r["us"])
                    ua, ub = min(best["A"]), min(best["B"])
                    mode = "supervised" if supervise else "in-process"
                    print(f"{diagram:14s} {backend:11s} {mode:11s} {ua:10.3f} {ub:10.3f} "
                          f"{ub / ua:6.3f}", flush=True)
        finally:
            base.close()
            new.close()


if __name__ == "__main__":
    raise SystemExit(run(main, __file__))
