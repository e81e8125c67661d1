"""Benchmark: CPU time per compiled step of the lossless path (issue 25), a count of work that a
loaded machine barely moves, against the code before it.

    python bench/bench_handoff.py [--base COMMIT] [--repeat 5]

A is the commit ``--base`` (default e4c0cad, before the lossless path; exported as
bench_lossless.py does), B this checkout, each in a long-lived worker process that runs
pd_robot (200 s) and the Chapter 4 study (ch4_observer, 40 s) on the compiled backend,
supervised and in-process, into a temporary folder; asked in turns (A B B A ...). Per run, in
the process running the loop (the child when supervised), the CPU time of the thread
(``time.thread_time``: time the thread ran, not time it waited for a core) of

* the loop: ``CompiledMaster._run`` (the machine code, the hand-off, the recorder's flushes,
  the metrics, the supervised child's flush marks; not the load of the code),
* the hand-off: ``CompiledMaster._emit`` (the rows to the recorder, its flushes: formatting
  and writing the CSV, the metrics, the marks): all a compiled step pays outside the kernel,

per step, the best of ``--repeat``. Wall-clock figures: bench_lossless.py.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from bench_lossless import BASE, unpack  # noqa: E402  (bench/, next to this script)
from docs_report import run  # noqa: E402  (bench/docs_report.py, next to this script)

ROOT = Path(__file__).resolve().parents[1]
CASES = [("pd_robot", 200), ("ch4_observer", 40)]

WORKER = r'''
import json, os, sys, tempfile, time
from fmuloop.runner.engine.compiled import loop
from fmuloop.runner.app.api import load_diagram, run_diagram
clock, acc = time.thread_time, {}
emit, run = loop.CompiledMaster._emit, loop.CompiledMaster._run

def timed_emit(self, first, rows):
    t0 = clock()
    emit(self, first, rows)
    acc["emit"] += clock() - t0
    acc["steps"] += rows

def timed_run(self):
    acc.update(emit=0.0, steps=0)
    t0 = clock()
    try:
        run(self)
    finally:
        acc["loop"] = clock() - t0
        with open(os.environ["HANDOFF_FILE"], "w") as f:
            json.dump(acc, f)

loop.CompiledMaster._emit, loop.CompiledMaster._run = timed_emit, timed_run
for line in sys.stdin:
    q = json.loads(line)
    d = load_diagram(q["diagram"], [f"simulation.stop_time={q['stop']}",
                                    "simulation.backend=compiled"])
    with tempfile.TemporaryDirectory() as out:
        run_diagram(d, out_dir=out, plots=False, supervise=q["supervise"])
    with open(os.environ["HANDOFF_FILE"]) as f:
        a = json.load(f)
    print(json.dumps({k: 1e6 * a[k] / a["steps"] for k in ("loop", "emit")}), flush=True)
'''


class Worker:
    def __init__(self, name: str, path: Path | None, tmp: Path):
        env = {**os.environ, "FMULOOP_CACHE_DIR": str(tmp / f"cache-{name}"),
               "HANDOFF_FILE": str(tmp / f"handoff-{name}.json")}
        env.pop("PYTHONPATH", None)
        if path is not None:
            env["PYTHONPATH"] = str(path)
        self.name = name
        self.p = subprocess.Popen([sys.executable, "-c", WORKER], env=env, cwd=tmp,
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)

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
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench_handoff_") as tmp:
        tmp = Path(tmp)
        sides = {"A": Worker("A", unpack(a.base, tmp / "base"), tmp),
                 "B": Worker("B", None, tmp)}
        try:
            print(f"A = {a.base} (before), B = this checkout; CPU us per compiled step, best "
                  f"of {a.repeat}, runs alternating")
            print(f"{'diagram':13s} {'mode':11s} {'A loop':>8s} {'B loop':>8s} {'B/A':>6s} "
                  f"{'A hand-off':>10s} {'B hand-off':>10s}")
            for diagram, stop in CASES:
                for supervise in (True, False):
                    q = {"diagram": str(ROOT / "diagrams" / f"{diagram}.yaml"), "stop": stop,
                         "supervise": supervise}
                    for s in sides.values():                   # caches, warm code
                        s.run(**{**q, "stop": 0.01})
                    got = {"A": [], "B": []}
                    for k in range(a.repeat):
                        for name in ("AB" if k % 2 == 0 else "BA"):
                            got[name].append(sides[name].run(**q))
                    la, lb = (min(r["loop"] for r in got[s]) for s in "AB")
                    ea, eb = (min(r["emit"] for r in got[s]) for s in "AB")
                    mode = "supervised" if supervise else "in-process"
                    print(f"{diagram:13s} {mode:11s} {la:8.3f} {lb:8.3f} {lb / la:6.3f} "
                          f"{ea:10.3f} {eb:10.3f}", flush=True)
        finally:
            for s in sides.values():
                s.close()


if __name__ == "__main__":
    raise SystemExit(run(main, __file__))
