"""Per-step cost of a co-simulation FMU: bare fmpy loops vs fmuloop's FMUBlock.

    python bench/bench_fmu.py [FMU] [--steps N]

FMU defaults to build/fmus/two_link_robot.fmu (built with ``fmuloop fmu build two_link_robot``
if missing). One "step" = set the 2 torque inputs, doStep(t, 1 ms), get the 4 outputs:

(a1) fmpy high-level API: ``setReal`` / ``doStep`` / ``getReal`` (allocates ctypes arrays per call)
(a2) fmpy low-level ``fmi2SetReal`` / ``fmi2DoStep`` / ``fmi2GetReal`` with ctypes arrays built once
(a3) the same C functions as untyped ctypes objects with prebuilt arguments (what the adapter does)
(b)  ``FMUBlock.output`` + ``FMUBlock.update`` on numpy port views, as the master calls them
(c)  model exchange: ``FMUBlock.output`` + ``FMUBlock.derivative`` once (one solver stage)

(d)  the whole engine (``run_diagram``) on a diagram source -> CS FMU, nothing logged: the
     same work as (a) plus the master's schedule, checks and recording hooks (marginal cost
     per step: runs of n and 2n steps, so loading the FMU and building the plan cancel)
(e)  the same with the plant's 4 outputs logged (in memory)

Then the native plant against the FMU plant inside the engine, on diagrams/pd_robot.yaml
(native, ME FMU, CS FMU; one signal logged). Ratios are against (a1), the bare fmpy loop.
"""
from __future__ import annotations

import argparse
import ctypes
import math
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np
from docs_report import run  # noqa: E402  (bench/docs_report.py, next to this script)

ROOT = Path(__file__).resolve().parents[1]


def _fmu_path(arg: str | None, fmi_version: str = "2") -> Path:
    """The robot FMU ``arg``, else build/fmus' (FMI 2 or 3), built if missing."""
    if arg:
        return Path(arg)
    name = "two_link_robot" + ("_fmi3" if fmi_version == "3" else "")
    p = ROOT / "build" / "fmus" / f"{name}.fmu"
    if not p.exists():
        from fmuloop.fmus.build import build
        build("two_link_robot", out=p.parent, fmi_version=fmi_version)
    return p


def _interleaved(loops: dict, steps: int, rounds: int) -> dict:
    """Run the loops in turn, ``rounds`` chunks of ``steps`` each; best chunk in us/step (the
    minimum over interleaved chunks is robust against other load on the machine)."""
    best = {k: math.inf for k in loops}
    for _ in range(rounds):
        for k, fn in loops.items():
            t0 = time.perf_counter()
            fn(steps)
            el = fn.last if getattr(fn, "marginal", False) else time.perf_counter() - t0
            best[k] = min(best[k], el / steps * 1e6)
    return best


def fmpy_loop(path: Path, mode: str):
    """A bare fmpy co-simulation loop; mode: "high" (setReal/doStep/getReal), "typed"
    (fmpy's fmi2SetReal... with prebuilt arrays) or "raw" (untyped ctypes, prebuilt args)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    vin, vout = [vr["tau1"], vr["tau2"]], [vr[n] for n in ("q1", "q2", "dq1", "dq2")]
    d = extract(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="bench")
    if True:
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        h = 1e-3
        if mode == "raw":
            fns = []
            for n in ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal"):
                fn = fmu.dll[n]
                fn.argtypes, fn.restype = None, ctypes.c_int
                fns.append(fn)
            r_set, r_step, r_get = fns
            c = ctypes.c_void_p(fmu.component)
            cvin = (ctypes.c_uint * 2)(*vin)
            cvout = (ctypes.c_uint * 4)(*vout)
            u = (ctypes.c_double * 2)()
            y = (ctypes.c_double * 4)()
            n2, n4, one, dbl = ctypes.c_size_t(2), ctypes.c_size_t(4), ctypes.c_int(1), ctypes.c_double
            ch = dbl(h)

            def loop(n, t=[0.0]):
                tt = t[0]
                for k in range(n):
                    u[0] = math.sin(tt)
                    u[1] = 0.5
                    if r_set(c, cvin, n2, u) > 1 or r_step(c, dbl(tt), ch, one) > 1 \
                            or r_get(c, cvout, n4, y) > 1:
                        raise RuntimeError("FMI call failed")
                    tt += h
                t[0] = tt
        elif mode == "typed":
            c = fmu.component
            cvin = (ctypes.c_uint * 2)(*vin)
            cvout = (ctypes.c_uint * 4)(*vout)
            u = (ctypes.c_double * 2)()
            y = (ctypes.c_double * 4)()
            f_set, f_step, f_get = fmu.fmi2SetReal, fmu.fmi2DoStep, fmu.fmi2GetReal

            def loop(n, t=[0.0]):
                tt = t[0]
                for k in range(n):
                    u[0] = math.sin(tt)
                    u[1] = 0.5
                    f_set(c, cvin, 2, u)
                    f_step(c, tt, h, 1)
                    f_get(c, cvout, 4, y)
                    tt += h
                t[0] = tt
        else:
            def loop(n, t=[0.0]):
                tt = t[0]
                for k in range(n):
                    fmu.setReal(vin, [math.sin(tt), 0.5])
                    fmu.doStep(tt, h)
                    fmu.getReal(vout)
                    tt += h
                t[0] = tt

    def cleanup():
        fmu.terminate()
        fmu.freeInstance()
        shutil.rmtree(d, ignore_errors=True)
    return loop, cleanup


def block_loop(path: Path, kind: str):
    from fmuloop.fmus.block import FMUBlock
    blk = FMUBlock(path=str(path), kind=kind, inputs={"u": ["tau1", "tau2"]},
                   outputs={"x": ["q1", "q2", "dq1", "dq2"]}, step=1e-3 if kind == "cs" else None,
                   name="plant")
    x0 = blk.start(0.0, np.random.default_rng(0))
    xv = (np.array(x0["x"]),) if x0 else ()
    uv, yv, dxv = (np.zeros(2),), (np.zeros(4),), (np.zeros(4),)
    u0 = uv[0]
    h = 1e-3
    if True:
        if kind == "cs":
            def loop(n, t=[0.0]):
                tt = t[0]
                out, upd = blk.output, blk.update
                for k in range(n):
                    u0[0] = math.sin(tt)
                    u0[1] = 0.5
                    out(tt, xv, uv, yv)
                    upd(tt, xv, uv)
                    tt += h
                t[0] = tt
        else:
            def loop(n, t=[0.0]):
                tt = t[0]
                out, der = blk.output, blk.derivative
                for k in range(n):
                    u0[0] = math.sin(tt)
                    out(tt, xv, uv, yv)
                    der(tt, xv, uv, dxv)
                    tt += h
                t[0] = tt
    return loop, blk.stop


def source_to_fmu(path: Path, log: bool) -> dict:
    return {"simulation": {"stop_time": 1.0, "step": 1e-3, "solver": "rk4"},
            "blocks": {"src": {"type": "expression", "params": {"expr": ["sin(t)", "0.5"]}},
                       "plant": {"type": "fmu", "path": str(path), "kind": "cs",
                                 "inputs": {"u": ["tau1", "tau2"]},
                                 "outputs": {"x": ["q1", "q2", "dq1", "dq2"]}}},
            "connections": ["src.y -> plant.u"], "log": ["plant.x"] if log else []}


def engine_loop(diagram: dict | Path, overrides=()):
    """The whole engine through ``run_diagram``. Setup (loading and instantiating the FMU,
    building the plan: a few ms) is taken out by timing runs of n and 2n steps and charging
    only the difference: the marginal cost per step. ``loop(n)`` runs 2n + n steps; the
    reported time is rescaled by _interleaved's division by n."""
    from fmuloop.runner.app.api import load_diagram, run_diagram

    def timed(n):
        d = load_diagram(diagram, [f"simulation.stop_time={n * 1e-3:g}", *overrides])
        t0 = time.perf_counter()
        run_diagram(d, plots=False)
        return time.perf_counter() - t0

    def loop(n):
        marginal = timed(2 * n) - timed(n)          # seconds for n steps, setup cancelled
        # _interleaved times this whole call; sleep-free correction: report via attribute
        loop.last = marginal
    loop.last = 0.0
    loop.marginal = True
    return loop, lambda: None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("fmu", nargs="?")
    ap.add_argument("--steps", type=int, default=5000, help="steps per chunk")
    ap.add_argument("--rounds", type=int, default=10, help="interleaved chunks per variant")
    a = ap.parse_args(argv)
    path = _fmu_path(a.fmu)
    from fmpy import read_model_description
    if read_model_description(str(path)).fmiVersion != "2.0":
        ap.error(f"{path.name}: the bare fmpy loops are written for an FMI 2.0 co-simulation FMU")
    made = {"(a1) fmpy setReal/doStep/getReal (allocating API)": fmpy_loop(path, "high"),
            "(a2) fmpy fmi2SetReal/fmi2DoStep/fmi2GetReal, prebuilt": fmpy_loop(path, "typed"),
            "(a3) untyped ctypes calls, prebuilt args (floor)": fmpy_loop(path, "raw"),
            "(b)  FMUBlock output+update (cs)": block_loop(path, "cs"),
            "(c)  FMUBlock output+derivative (me, one stage)": block_loop(path, "me"),
            "(d)  engine: source -> CS FMU, nothing logged": engine_loop(source_to_fmu(path, False)),
            "(e)  engine: source -> CS FMU, plant.x logged": engine_loop(source_to_fmu(path, True))}
    pd = ROOT / "diagrams" / "pd_robot.yaml"
    one = ["log=[plant.q]", "metrics={}", "plots=[]"]
    fmu = ["blocks.plant.type=fmu", f"blocks.plant.path={path}", "blocks.plant.params={}",
           "blocks.plant.inputs={u: [tau1, tau2]}",
           "blocks.plant.outputs={q: [q1, q2], dq: [dq1, dq2]}",
           "blocks.plant.start={fs1: 8.45, fs2: 2.35}"]
    made.update({
        "(f)  pd_robot, native plant": engine_loop(pd, one),
        "(g)  pd_robot, ME FMU plant": engine_loop(pd, one + fmu + ["blocks.plant.kind=me"]),
        "(h)  pd_robot, CS FMU plant": engine_loop(pd, one + fmu + ["blocks.plant.kind=cs"])})
    try:
        best = _interleaved({k: v[0] for k, v in made.items()}, a.steps, a.rounds)
    finally:
        for _, cleanup in made.values():
            cleanup()
    print(f"{path.name}: best of {a.rounds} interleaved chunks of {a.steps} steps, python "
          f"{sys.version.split()[0]}, {os.cpu_count()} cpus, load {os.getloadavg()[0]:.1f}")
    base = best["(a1) fmpy setReal/doStep/getReal (allocating API)"]
    native = best["(f)  pd_robot, native plant"]
    for label, us in best.items():
        ratio = f"{us / base:5.2f}x (a1)" if label[1] in "abcde" else f"{us / native:5.2f}x (f)"
        print(f"{label:<58s} {us:7.2f} us/step  {ratio}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run(main, __file__))
