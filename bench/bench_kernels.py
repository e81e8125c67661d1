"""Benchmark: every kernel of a diagram's blocks, called in CPython (as the interpreted master
calls it) and from numba-compiled code (as the compiled loop calls it), in ns per call.

    python bench/bench_kernels.py [DIAGRAM ...] [--calls 100000] [--cpu]

A kernel written in a form numba compiles badly (slice assignment between views, np.dot on
tiny arrays, unpacking ``x[0].tolist()`` instead of a name, a large kernel doing its work on
its nested tuples in a call numba does not inline) shows up here as hundreds of ns
where a few are expected (see the kernel contract in blocks/base.py). The blocks are built and
started as for a run; each kernel runs on the plan's own views with the block's (p, w).
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from fmuloop.blocks.base import kernel_functions
from fmuloop.runner.app.api import build, load_diagram
from fmuloop.runner.engine.master import block_rng
from docs_report import run  # noqa: E402  (bench/docs_report.py, next to this script)

ROOT = Path(__file__).resolve().parents[1]
_VIEWS = {"output": ("x", "u", "y"), "derivative": ("x", "u", "dx"), "update": ("x", "u"),
          "accept": ("x", "u")}


def compiled_loop(kernel):
    """A numba loop calling ``kernel`` n times on the given arguments."""
    from numba import njit

    from fmuloop.runner.engine.compiled.jit import failed, jitable
    jitable(kernel)

    @njit(error_model="numpy", _nrt=False)     # as the compiled loop: no reference counts
    def loop(n, t, a, b, c, p, w):
        s = 0
        for i in range(n):
            if failed(kernel(t + 1e-9 * i, a, b, c, p, w)):
                s += 1
        return s

    @njit(error_model="numpy", _nrt=False)
    def loop2(n, t, a, b, p, w):
        s = 0
        for i in range(n):
            if failed(kernel(t + 1e-9 * i, a, b, p, w)):
                s += 1
        return s
    return loop, loop2


def per_call(fn, calls: int, repeat: int = 5, clock=time.perf_counter) -> float:
    best = 1e9
    for _ in range(repeat):
        t0 = clock()
        fn(calls)
        best = min(best, clock() - t0)
    return 1e9 * best / calls


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("diagrams", nargs="*", default=[str(ROOT / "diagrams" / "pd_robot.yaml")])
    ap.add_argument("--calls", type=int, default=100_000)
    ap.add_argument("--cpu", action="store_true",
                    help="this process's CPU time (time.process_time) instead of wall time: "
                         "on a loaded machine the time slices other processes take drop out")
    args = ap.parse_args(argv)
    clock = time.process_time if args.cpu else time.perf_counter
    print(f"{'block':10s} {'type':22s} {'method':10s} {'kernel':30s} {'CPython':>9s} "
          f"{'numba':>8s}   (ns/call)")
    for path in args.diagrams:
        d = load_diagram(path)
        blocks, plan = build(d)
        for s in plan.slots:
            s.blk.start(d.spec.simulation.start_time, block_rng(1, s.name))
        for s in plan.slots:
            p, w = s.blk.kernel_args()
            for method, names in _VIEWS.items():
                views = tuple(getattr(s, v) for v in names)
                for k in kernel_functions(s.blk, method):
                    def py(n, k=k, views=views):
                        for i in range(n):
                            k(0.1 + 1e-9 * i, *views, p, w)
                    loop, loop2 = compiled_loop(k)
                    jl = loop if len(views) == 3 else loop2
                    jl(1, 0.1, *views, p, w)
                    with np.errstate(all="ignore"):
                        tp = per_call(py, max(1, args.calls // 20), clock=clock)
                        tj = per_call(lambda n: jl(n, 0.1, *views, p, w), args.calls,
                                      clock=clock)
                    print(f"{s.name:10s} {s.blk.type_name:22s} {method:10s} "
                          f"{k.__name__[:30]:30s} {tp:9.0f} {tj:8.1f}")
        for b in blocks.values():
            b.stop()


if __name__ == "__main__":
    raise SystemExit(run(main, __file__))
