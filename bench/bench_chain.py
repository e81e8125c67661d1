"""Benchmark: the compiled loop at scale, a chain of N first-order state_space blocks.

    python bench/bench_chain.py [--sizes 1,10,100,1000] [--repeat 3]

The diagram: a sine into x_1' = -x_1 + u, then x_k' = -x_k + x_(k-1) (y = x), k = 2 .. N, RK4
at 1 ms, the last block's output logged. Each N runs in a fresh process of its own, which
reports:

* ``load s``: the wall seconds of ``load_diagram`` on the YAML file (PyYAML, the schema),
  once, and whether the file loaded (the hostile-input limits of
  ``runner/frontend/safe_yaml.py``; a refused file is then loaded from the same diagram as a
  dict, and the line says so);
* ``cold s``: ``prepare_s`` of the first compiled run with an empty cache folder (code
  generation, cache check, numba compile);
* ``interp us`` and ``comp us``: marginal microseconds per step, (T(2n) - T(n)) / n from runs
  of n and 2n steps, T the run's ``wall_time`` (blocks started, the loop) less the compiled
  code's load (``prepare_s``), so the plan's build and the loading stay out (each diagram
  loaded once), best of ``--repeat``, the two backends in turns in the one process;
* ``peak MB``: the process's peak resident memory (``ru_maxrss``) after all of it.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from docs_report import run  # noqa: E402  (bench/docs_report.py, next to this script)

STEP = 1e-3


def chain(n: int) -> dict:
    """The chain diagram of ``n`` blocks as a dict (see the module docstring)."""
    blocks = {"src": {"type": "sine", "params": {"amplitude": 1.0, "frequency": 1.0}}}
    conns = []
    prev = "src.y"
    for k in range(1, n + 1):
        blocks[f"b{k}"] = {"type": "state_space",
                           "params": {"A": [[-1.0]], "B": [[1.0]], "C": [[1.0]], "D": [[0.0]]}}
        conns.append(f"{prev} -> b{k}.u")
        prev = f"b{k}.y"
    return {"simulation": {"stop_time": 0.01, "step": STEP, "solver": "rk4"},
            "blocks": blocks, "connections": conns, "log": [prev]}


def child(n: int, repeat: int, steps: tuple[int, int]) -> dict:
    """The figures of one N, in this process (run by ``main`` in a fresh one)."""
    import yaml

    from fmuloop.errors import FmuloopError
    from fmuloop.runner.app.api import load_diagram, run_diagram

    d = chain(n)
    with tempfile.TemporaryDirectory() as tmp:
        f = Path(tmp) / f"chain{n}.yaml"
        f.write_text(yaml.safe_dump(d, sort_keys=False))
        t0 = time.perf_counter()
        try:
            load = lambda ov: load_diagram(f, ov)             # noqa: E731
            load([])
            refused = None
        except FmuloopError as err:
            refused = str(err).splitlines()[0]
            load = lambda ov: load_diagram(chain(n), ov)      # noqa: E731
            load([])
        loaded = time.perf_counter() - t0

        def runner(backend):
            loaded: dict = {}

            def go(stop):          # each diagram loaded once: a run times the plan and the loop
                if stop not in loaded:
                    loaded[stop] = load([f"simulation.backend={backend}",
                                         f"simulation.stop_time={stop:.9g}"])
                res = run_diagram(loaded[stop], out_dir=None, plots=False)
                assert res.backend["backend"] == backend, res.backend
                return res
            return go
        comp, interp = runner("compiled"), runner("interpreted")
        t0 = time.perf_counter()
        first = comp(STEP)
        cold_wall = time.perf_counter() - t0
        cold = first.backend.get("prepare_s")
        best = {"interpreted": [math.inf, math.inf], "compiled": [math.inf, math.inf]}
        sizes = {"interpreted": steps[0], "compiled": steps[1]}
        for name, go in (("interpreted", interp), ("compiled", comp)):
            for k in (1, 2):
                go(k * sizes[name] * STEP)             # loaded (and the code) before timing
        for _ in range(repeat):
            for name, go in (("interpreted", interp), ("compiled", comp)):
                for j, k in enumerate((1, 2)):
                    res = go(k * sizes[name] * STEP)       # the run alone: start and loop
                    took = res.wall_time - (res.backend.get("prepare_s") or 0.0)
                    best[name][j] = min(best[name][j], took)
    us = {k: 1e6 * (b[1] - b[0]) / sizes[k] for k, b in best.items()}
    return {"n": n, "load_s": loaded, "refused": refused, "cold_s": cold,
            "cold_wall_s": cold_wall, "interp_us": us["interpreted"],
            "comp_us": us["compiled"], "groups": first.backend.get("groups"),
            "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="1,10,100,1000")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--child", type=int, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child is not None:
        n = a.child
        # steps of the interpreted and the compiled runs: about a second of work each (the
        # plan's build, 1 s at N = 1000, is in both runs of a pair and drops out)
        steps = (max(40, 40000 // n), max(2000, 2000000 // n))
        print(json.dumps(child(n, a.repeat, steps)))
        return 0
    print(f"{'N':>5s} {'load s':>7s} {'cold s':>7s} {'interp us':>10s} {'comp us':>9s} "
          f"{'us/block':>9s} {'interp/comp':>11s} {'peak MB':>8s}  (us per step, marginal, "
          f"best of {a.repeat}; load {os.getloadavg()[0]:.1f})")
    for n in map(int, a.sizes.split(",")):
        with tempfile.TemporaryDirectory() as cache:
            env = dict(os.environ, FMULOOP_CACHE_DIR=cache)
            out = subprocess.run([sys.executable, __file__, "--child", str(n), "--repeat",
                                  str(a.repeat)], env=env, capture_output=True, text=True)
        if out.returncode != 0:
            print(f"{n:5d} failed: {(out.stderr.strip().splitlines() or ['?'])[-1]}")
            continue
        r = json.loads(out.stdout.strip().splitlines()[-1])
        print(f"{n:5d} {r['load_s']:7.2f} {r['cold_s']:7.2f} {r['interp_us']:10.1f} "
              f"{r['comp_us']:9.2f} {r['comp_us'] / n:9.3f} {r['interp_us'] / r['comp_us']:11.1f} "
              f"{r['peak_mb']:8.0f}", flush=True)
        if r["refused"]:
            print(f"      the YAML file was refused ({r['refused']}); loaded as a dict")
    return 0


if __name__ == "__main__":
    raise SystemExit(run(main, __file__))
