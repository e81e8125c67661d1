"""Benchmark: the cost per step of lossless results (issue 25) against the code before them.

    python bench/bench_lossless.py [--base COMMIT] [--repeat 7] [--only pd_robot/compiled]

Before (A): the commit ``--base`` (default: e4c0cad, the code before the lossless path),
exported into a temporary folder and imported from there (``compare_checkouts.export`` and
``site``). After (B): this checkout. Every run is what a user runs: ``fmuloop run DIAGRAM
--no-plots --no-progress`` in a fresh process (``python -m fmuloop.runner``), supervised with
``--timeout`` (a limit never reached), else in-process; the two sides run in turns, A then B
then B then A ..., so a slow spell of a loaded machine falls on both.

Runs: pd_robot and the Chapter 4 study (ch4_observer), interpreted and compiled, each
supervised (the lossless path: its rows in memory shared with the parent) and in-process,
results written to a temporary folder. Per run, from its run.json: the loop's microseconds
per step, ``(wall_time_s - backend.prepare_s) / steps``: the time loop with its recording and
metrics, where it runs (in the child when supervised), without the one-time load of the
compiled code from the disk cache (``prepare_s``: the same code in A and B and in both modes,
0.3-1.3 s, which swamps the loop of a short run), and the wall time of the whole command.
Printed: the best of ``--repeat`` of each side and the ratio B / A.

Why fresh processes: a long-lived worker that calls ``run_diagram`` again and again (this
script's first version) keeps the compiled code in memory after its first
in-process run, whereas each supervised child loaded it again inside its timed loop: its
supervised runs looked 3x as slow per step as its in-process ones, which no CLI user sees.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from compare_checkouts import export, site  # noqa: E402  (bench/, next to this script)
from docs_report import run  # noqa: E402  (bench/docs_report.py, next to this script)

ROOT = Path(__file__).resolve().parents[1]
BASE = "e4c0cad"                      # the code before the lossless path (issue 25)
#: (diagram, backend, simulated seconds): compiled runs are longer (1-20 us per step)
CASES = [("pd_robot", "interpreted", 10), ("pd_robot", "compiled", 400),
         ("ch4_observer", "interpreted", 4), ("ch4_observer", "compiled", 40)]


def unpack(commit: str, where: Path) -> Path:
    """A folder from which the package of ``commit`` imports (compare_checkouts.py: the tree
    exported with ``git archive``, mapped as pyproject.toml maps it)."""
    return site(export(commit, where / "src"), where / "pkg")


class Side:
    """One checkout: ``fmuloop run`` with its package and a compile cache of its own."""

    def __init__(self, name: str, path: Path | None, tmp: Path):
        self.env = {**os.environ, "FMULOOP_CACHE_DIR": str(tmp / f"cache-{name}")}
        self.env.pop("PYTHONPATH", None)
        if path is not None:
            self.env["PYTHONPATH"] = str(path)
        self.name, self.out = name, tmp / f"out-{name}"

    def run(self, diagram: str, stop: float, backend: str, supervise: bool) -> dict:
        shutil.rmtree(self.out, ignore_errors=True)
        cmd = [sys.executable, "-m", "fmuloop.runner", "run", diagram, "--set",
               f"simulation.stop_time={stop}", "--backend", backend, "--no-plots",
               "--no-progress", "--out", str(self.out)]
        cmd += ["--timeout", "1e6"] if supervise else []
        t0 = time.perf_counter()
        p = subprocess.run(cmd, env=self.env, cwd=self.out.parent, capture_output=True,
                           text=True)
        total = time.perf_counter() - t0
        if p.returncode != 0:
            raise RuntimeError(f"{self.name}: {' '.join(cmd)} failed:\n{p.stderr}")
        info = json.loads((self.out / "run.json").read_text(encoding="utf-8"))
        b = info.get("backend") or {}
        assert b.get("backend") == backend, info
        loop = info["wall_time_s"] - float(b.get("prepare_s") or 0.0)
        return {"us": 1e6 * loop / info["steps"], "total": total}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--base", default=BASE)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--only", default=None, metavar="DIAGRAM/BACKEND",
                    help="one case, e.g. pd_robot/compiled")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench_lossless_") as tmp:
        tmp = Path(tmp)
        base = Side("A", unpack(a.base, tmp / "base"), tmp)
        new = Side("B", None, tmp)
        print(f"A = {a.base} (before), B = this checkout; `fmuloop run` in a fresh process per "
              f"run; loop us/step (without the load of the compiled code) and the command's "
              f"wall s, best of {a.repeat}, runs alternating")
        print(f"{'diagram':14s} {'backend':11s} {'mode':11s} {'A us/step':>10s} "
              f"{'B us/step':>10s} {'B/A':>6s} {'A run s':>8s} {'B run s':>8s}")
        for diagram, backend, stop in CASES:
            if a.only is not None and a.only != f"{diagram}/{backend}":
                continue
            for supervise in (True, False):
                q = {"diagram": str(ROOT / "diagrams" / f"{diagram}.yaml"), "stop": stop,
                     "backend": backend, "supervise": supervise}
                base.run(**{**q, "stop": 0.01}), new.run(**{**q, "stop": 0.01})  # caches
                got = {"A": [], "B": []}
                for k in range(a.repeat):
                    for side in ((base, new) if k % 2 == 0 else (new, base)):
                        got[side.name].append(side.run(**q))
                ua, ub = (min(r["us"] for r in got[s]) for s in "AB")
                ta, tb = (min(r["total"] for r in got[s]) for s in "AB")
                mode = "supervised" if supervise else "in-process"
                print(f"{diagram:14s} {backend:11s} {mode:11s} {ua:10.3f} {ub:10.3f} "
                      f"{ub / ua:6.3f} {ta:8.2f} {tb:8.2f}", flush=True)


if __name__ == "__main__":
    raise SystemExit(run(main, __file__))
