"""Benchmark: the interpreted and the compiled backend against a fused numba loop of the same
equations (bench/fused_numba.py), all in this process, plus cold compile and warm start.

    python bench/bench_backends.py [--repeat 5] [--only pd_robot,ch4] [--fmu] [--sweep]

Per diagram: the marginal microseconds per step, (T(2n) - T(n)) / n from runs of n and 2n
steps (so building, loading and compiling drop out), best of ``--repeat``, with the diagram's
full log kept in memory (``out_dir=None``) and its metrics; then the ratios. Cold compile and
warm start are the compiled backend's ``prepare_s`` (code generation, cache check, numba
compile or load) of ``fmuloop run --backend compiled`` in a fresh process, first with an empty
cache folder, then again. A diagram without a fused loop here shows ``-`` for it.

``--fmu``: pd_robot and Chapter 4 with the two-link robot FMU as the plant (model exchange
and co-simulation), compiled, against the same diagram with the native plant compiled (the
marginal us per step of each, the pair in turns), and the FMU diagram interpreted; then the
floor: the constant -> robot FMU diagram compiled, and the hand-written numba loops of
bench/fused_numba_fmu.py that make the same FMI calls (pd_robot and the constant input).

``--sweep``: the wall time of ``fmuloop sweep diagrams/ch4_observer.yaml
diagrams/ch4_snr_sweep.yaml`` (12 runs of 10 s) end to end, interpreted, compiled with an empty
cache folder (cold: the parent compiles before its workers fork) and compiled again (warm),
same worker count, with fmuloop's byte code compiled first (``byte_compile``); in
``--sweep-rounds`` rounds of the three, each round with a cache folder of its own, then the
best of each compared (every round is printed).
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from docs_report import run  # noqa: E402  (bench/docs_report.py, next to this script)

ROOT = Path(__file__).resolve().parents[1]

from fmuloop.runner.app.api import load_diagram, run_diagram  # noqa: E402
from timing import best  # noqa: E402  (bench/timing.py, next to this script)

_spec = importlib.util.spec_from_file_location("fused_numba", ROOT / "bench" / "fused_numba.py")
fused_numba = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fused_numba)

#: diagram, steps n for the interpreted and for the compiled runs, fused loop(stop_time)
CASES = {
    "pd_robot": (ROOT / "diagrams" / "pd_robot.yaml", 2000, 20000,
                 lambda T: fused_numba.pd_robot(stop_time=T)),
    "fig3_2": (ROOT / "diagrams" / "ch3_identifier_rise.yaml", 2000, 4000,
               lambda T: fused_numba.ch3(stop_time=T)),
    "ch4": (ROOT / "diagrams" / "ch4_observer.yaml", 1000, 4000,
            lambda T: fused_numba.ch4(stop_time=T)),
}
#: the robot FMU variants: (diagram, overrides, steps n compiled, the native case they equal,
#: overrides of both: the FMU's ports are q and dq, the native pd_robot's plant logs x)
_FMU = ROOT / "build" / "fmus" / "two_link_robot.fmu"
_ON_PD = ["blocks.plant.type=fmu", f"blocks.plant.path={_FMU}", "blocks.plant.params={}",
          "blocks.plant.inputs={u: [tau1, tau2]}",
          "blocks.plant.outputs={q: [q1, q2], dq: [dq1, dq2]}",
          "blocks.plant.start={fs1: 8.45, fs2: 2.35}"]
FMU_CASES = {
    f"{name}_{kind}": (path, ov + [f"blocks.plant.kind={kind}"], n, native, both)
    for kind in ("me", "cs")
    for name, path, ov, n, native, both in (
        ("pd_robot", ROOT / "diagrams" / "pd_robot.yaml", _ON_PD, 200000, "pd_robot",
         ["log=[plant.q]", "metrics={}"]),
        ("ch4", ROOT / "diagrams" / "ch4_observer_fmu.yaml", [f"blocks.plant.path={_FMU}"],
         20000, "ch4", []))}
SWEEP = (ROOT / "diagrams" / "ch4_observer.yaml", ROOT / "diagrams" / "ch4_snr_sweep.yaml")


def marginal_us(run, n: int, h: float, repeat: int) -> float:
    """(T(2n) - T(n)) / n in microseconds, each T the best of ``repeat``, the runs of n and 2n
    steps taken in turns: taken one set after the other, a slow spell of this machine during
    the first set gave a compiled Chapter 4 loop below its fused one, or an interpreted run of
    6 us per step."""
    t1 = t2 = math.inf
    for _ in range(repeat):
        t1 = min(t1, best(lambda: run(n * h), 1))
        t2 = min(t2, best(lambda: run(2 * n * h), 1))
    return 1e6 * (t2 - t1) / n


def engine(path: "Path | dict", backend: str, overrides=()):
    def run(stop_time: float):
        d = load_diagram(path, overrides=[f"simulation.backend={backend}", "plots=[]",
                                          f"simulation.stop_time={stop_time:.9g}",
                                          *overrides])
        res = run_diagram(d, out_dir=None, plots=False)
        if res.backend.get("backend") != backend:
            raise SystemExit(f"{getattr(path, 'name', 'diagram')}: expected the {backend} backend, "
                             f"got {res.backend}")
    return run


def start_times(path: Path) -> tuple[float, float]:
    """prepare_s of a cold and of a warm ``fmuloop run --backend compiled`` (fresh processes,
    an empty cache folder first)."""
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, FMULOOP_CACHE_DIR=str(Path(tmp) / "cache"))
        for i in range(2):
            res = Path(tmp) / f"run{i}"
            subprocess.run([sys.executable, "-m", "fmuloop.runner", "run", str(path),
                            "--backend", "compiled", "--out", str(res), "--no-plots",
                            "--set", "simulation.stop_time=0.1"],
                           env=env, check=True, capture_output=True)
            info = json.loads((res / "run.json").read_text())["backend"]
            out.append(info["prepare_s"])
            assert info["cache"] == ("built" if i == 0 else "loaded"), info
    return out[0], out[1]


def byte_compile() -> None:
    """Byte-compile fmuloop's modules where they are, as ``pip install .`` leaves them. From an
    editable install under ``PYTHONDONTWRITEBYTECODE`` (this machine's environment) Python
    would compile every module from source in each process, 0.2-0.3 s of each sweep's parent
    process, interpreted or compiled alike. Nothing happens where they are compiled already."""
    import compileall

    import fmuloop.blocks
    import fmuloop.fmus
    import fmuloop.runner
    for pkg in (fmuloop, fmuloop.blocks, fmuloop.fmus, fmuloop.runner):
        for path in pkg.__path__:
            compileall.compile_dir(path, quiet=1)


def sweep_times(workers: int, rounds: int) -> list[tuple[float, float, float]]:
    """Wall seconds of the ch4 SNR sweep, interpreted, compiled cold and compiled warm, for
    each of ``rounds`` rounds (each with an empty cache folder of its own): a round runs all
    three one after the other, so a slow spell of the machine hits them alike."""
    byte_compile()
    out = []
    for _ in range(rounds):
        with tempfile.TemporaryDirectory() as tmp:
            env = dict(os.environ, FMULOOP_CACHE_DIR=str(Path(tmp) / "cache"))
            times = []
            for i, backend in enumerate(("interpreted", "compiled", "compiled")):
                t0 = time.perf_counter()
                subprocess.run([sys.executable, "-m", "fmuloop.runner", "sweep",
                                *map(str, SWEEP), "--backend", backend, "--out",
                                str(Path(tmp) / f"s{i}"), "--workers", str(workers)],
                               env=env, check=True, capture_output=True)
                times.append(time.perf_counter() - t0)
            out.append(tuple(times))
    return out


def fmu_table(repeat: int) -> None:
    """The robot FMU as the plant, compiled, against the same diagram with the native plant
    compiled: marginal us per step, each pair in turns in this process."""
    if not _FMU.exists():
        from fmuloop.fmus.build import build
        build("two_link_robot", out=_FMU.parent, fmi_version="2")
    print(f"\n{'diagram':12s} {'FMU comp':>10s} {'native comp':>12s} {'FMU/native':>11s} "
          f"{'FMU interp':>11s}   (marginal us/step, best of {repeat})")
    for name, (path, ov, n, native, both) in FMU_CASES.items():
        npath = CASES[native][0]
        h = load_diagram(npath).spec.simulation.step
        fc, nc = engine(path, "compiled", both + ov), engine(npath, "compiled", both)
        fc(n * h)
        nc(n * h)
        uf = un = math.inf
        for _ in range(repeat):              # in turns: a slow spell hits both
            uf = min(uf, marginal_us(fc, n, h, 1))
            un = min(un, marginal_us(nc, n, h, 1))
        ui = marginal_us(engine(path, "interpreted", both + ov), max(500, n // 20), h, 2)
        print(f"{name:12s} {uf:10.3f} {un:12.3f} {uf / un:11.2f} {ui:11.2f}", flush=True)
    for kind in ("me", "cs"):              # the floor: the FMU's calls and an almost empty loop
        alone = {"simulation": {"stop_time": 1.0, "step": 1e-3, "solver": "rk4"},
                 "blocks": {"src": {"type": "constant", "params": {"value": [1.0, 0.5]}},
                            "plant": {"type": "fmu", "path": str(_FMU), "kind": kind,
                                      "inputs": {"u": ["tau1", "tau2"]},
                                      "outputs": {"q": ["q1", "q2"]},
                                      "start": {"fs1": 8.45, "fs2": 2.35}}},
                 "connections": ["src.y -> plant.u"], "log": []}
        fa = engine(alone, "compiled")
        fa(200000 * 1e-3)
        ua = marginal_us(fa, 200000, 1e-3, repeat)
        print(f"{'FMU alone ' + kind:12s} {ua:10.3f}   (constant -> robot FMU, compiled: the "
              "FMI calls' floor)", flush=True)
    hand = importlib.util.spec_from_file_location("fused_numba_fmu",
                                                  ROOT / "bench" / "fused_numba_fmu.py")
    fnf = importlib.util.module_from_spec(hand)
    hand.loader.exec_module(fnf)
    for kind in ("me", "cs"):              # bench/fused_numba_fmu.py: the same calls by hand
        for pd in (True, False):
            us = fnf.marginal_us(fnf.HandLoop(kind, pd), 200000, repeat)
            what = "pd_robot" if pd else "FMU alone"
            print(f"{'hand ' + ('pd ' if pd else 'alone ') + kind:12s} {us:10.3f}   ({what}, "
                  "hand-written numba loop over the FMU's C functions)", flush=True)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--only", default=",".join(CASES), help="diagrams, comma-separated")
    ap.add_argument("--fmu", action="store_true",
                    help="also the pd_robot and ch4 diagrams with the robot FMU (ME and CS), "
                         "compiled, against the native plant compiled")
    ap.add_argument("--sweep", action="store_true", help="also time the ch4 SNR sweep")
    ap.add_argument("--workers", type=int, default=2, help="sweep worker processes")
    ap.add_argument("--sweep-rounds", type=int, default=3,
                    help="rounds of the three sweeps (the best of each is compared)")
    args = ap.parse_args(argv)
    print(f"{'diagram':12s} {'interpreted':>12s} {'compiled':>10s} {'fused numba':>12s} "
          f"{'interp/comp':>12s} {'comp/fused':>11s} {'cold s':>8s} {'warm s':>8s}"
          f"   (marginal us/step, best of {args.repeat})")
    for name in filter(None, args.only.split(",")):
        path, n_int, n_comp, fused = CASES[name]
        h = load_diagram(path).spec.simulation.step
        cold, warm = start_times(path)
        comp = engine(path, "compiled")
        comp(n_comp * h)                     # load the compiled code in this process once
        ui = marginal_us(engine(path, "interpreted"), n_int, h, args.repeat)
        uc = marginal_us(comp, n_comp, h, args.repeat)
        if fused is not None:
            fused(n_comp * h)                # compile the fused loop once
            uf = marginal_us(fused, n_comp, h, args.repeat)
            tail = f"{uf:12.3f} {ui / uc:12.1f} {uc / uf:11.2f}"
        else:
            tail = f"{'-':>12s} {ui / uc:12.1f} {'-':>11s}"
        print(f"{name:12s} {ui:12.2f} {uc:10.3f} {tail} {cold:8.2f} {warm:8.2f}", flush=True)
    if args.fmu:
        fmu_table(args.repeat)
    if args.sweep:
        rounds = sweep_times(args.workers, args.sweep_rounds)
        for k, (si, sc, sw) in enumerate(rounds):
            print(f"ch4_snr_sweep round {k + 1}: interpreted {si:.1f} s, compiled cold "
                  f"{sc:.1f} s, compiled warm {sw:.1f} s", flush=True)
        si, sc, sw = (min(r[i] for r in rounds) for i in range(3))
        print(f"ch4_snr_sweep (12 runs, {args.workers} workers, end to end, best of "
              f"{len(rounds)} each): interpreted {si:.1f} s, compiled cold {sc:.1f} s, "
              f"compiled warm {sw:.1f} s; interpreted/warm {si / sw:.1f}x, "
              f"interpreted/cold {si / sc:.1f}x")


if __name__ == "__main__":
    raise SystemExit(run(main, __file__))
