"""What algebraic loops cost, and that loop-free diagrams pay nothing for them.

    python bench/bench_loops.py [--baseline SITE] [--rounds 7] [--steps 10000]

Part 1 (with ``--baseline``, a folder holding another build of fmuloop, e.g. made with
``git archive <rev> | tar -x -C /tmp/base && pip install --no-deps --target /tmp/base_site
/tmp/base``): the cost of a step (the master's loop alone, ``Master.run`` after the blocks
started, over ``--steps`` steps, best of 3 in a process) of the loop-free diagrams pd_robot and ch3_identifier_rise, interpreted,
with this checkout and with the baseline, each measurement in its own subprocess, the two
alternating, best of ``--rounds``. Part 2: the cost of a step of small diagrams with a loop (the sum/gain loop,
solved with its exact Jacobian; y = u - tanh(y), Newton with a difference Jacobian) against
the same diagrams with the feedback wire cut (a constant in its place).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
from pathlib import Path

from docs_report import run  # noqa: E402  (bench/docs_report.py, next to this script)

ROOT = Path(__file__).resolve().parents[1]
LOOP_FREE = {"pd_robot": ["log=[plant.q]", "metrics={}", "plots=[]"],
             "ch3_identifier_rise": ["log=[plant.q]", "metrics={}", "plots=[]"]}

_CHILD = r"""
import json, sys, time
from fmuloop.runner.app.api import compile_diagram, load_diagram
spec, steps = json.loads(sys.argv[1]), int(sys.argv[2])
d = load_diagram(spec["diagram"], [f"simulation.stop_time={steps * spec['h']:g}", *spec["set"]])
best = float("inf")
for _ in range(3):         # the master's loop alone: blocks started, passes built before
    with compile_diagram(d) as c:
        c.start()
        t0 = time.perf_counter()
        c.master.run()
        best = min(best, time.perf_counter() - t0)
print(best / steps * 1e6)
"""

def _child(spec: dict, steps: int, site: str | None) -> float:
    env = dict(os.environ)
    if site:
        env["PYTHONPATH"] = site + os.pathsep + env.get("PYTHONPATH", "")
    out = subprocess.run([sys.executable, "-c", _CHILD, json.dumps(spec), str(steps)],
                         capture_output=True, text=True, env=env, cwd=ROOT, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def hot_path(baseline: str, steps: int, rounds: int) -> None:
    print(f"loop-free diagrams, interpreted: us/step of Master.run ({steps} steps), best of "
          f"{rounds} alternating subprocess rounds; baseline {baseline}")
    print(f"{'diagram':22s} {'this':>9s} {'baseline':>9s} {'ratio':>7s}")
    for name, sets in LOOP_FREE.items():
        spec = {"diagram": str(ROOT / "diagrams" / f"{name}.yaml"), "h": 1e-3, "set": sets}
        best = {"this": math.inf, "baseline": math.inf}
        for _ in range(rounds):
            best["this"] = min(best["this"], _child(spec, steps, None))
            best["baseline"] = min(best["baseline"], _child(spec, steps, baseline))
        print(f"{name:22s} {best['this']:9.2f} {best['baseline']:9.2f} "
              f"{best['this'] / best['baseline']:7.3f}")


def _loop(kind: str, closed: bool) -> dict:
    f = {"sum_gain": {"type": "gain", "params": {"k": 4.0}},
         "tanh": {"type": "math_function", "params": {"f": "tanh"}}}[kind]
    back = "f.y -> s.in2" if closed else "c.y -> s.in2"
    return {"simulation": {"stop_time": 1.0, "step": 1e-3},
            "blocks": {"u": {"type": "sine", "params": {"amplitude": 2.0}},
                       "c": {"type": "constant", "params": {"value": [0.3]}},
                       "s": {"type": "sum", "params": {"signs": "+-"}}, "f": f},
            "connections": ["u.y -> s.in1", "s.y -> f.u", back], "log": ["s.y"]}


def loop_cost(steps: int, rounds: int) -> None:
    import tempfile
    print(f"\ndiagrams with a loop and the same with the feedback cut: us/step of Master.run, "
          f"best of {rounds} alternating rounds")
    with tempfile.TemporaryDirectory() as tmp:
        specs = {}
        for kind in ("sum_gain", "tanh"):
            for closed in (True, False):
                p = Path(tmp) / f"{kind}_{closed}.json"
                p.write_text(json.dumps(_loop(kind, closed)))
                specs[(kind, closed)] = {"diagram": str(p), "h": 1e-3, "set": []}
        best = {k: math.inf for k in specs}
        for _ in range(rounds):
            for k, spec in specs.items():
                best[k] = min(best[k], _child(spec, steps, None))
    for kind in ("sum_gain", "tanh"):
        a, b = best[(kind, True)], best[(kind, False)]
        print(f"{kind:10s} loop {a:8.2f}   cut {b:8.2f}   loop / cut {a / b:6.2f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", help="a folder with another fmuloop (on PYTHONPATH)")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--steps", type=int, default=10000)
    a = ap.parse_args(argv)
    print(f"python {sys.version.split()[0]}, {os.cpu_count()} cpus, load "
          f"{os.getloadavg()[0]:.1f}")
    if a.baseline:
        hot_path(a.baseline, a.steps, a.rounds)
    loop_cost(a.steps, a.rounds)
    return 0


if __name__ == "__main__":
    raise SystemExit(run(main, __file__))
