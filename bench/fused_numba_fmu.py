"""Hand-written numba loops that drive the two-link robot FMU through ctypes function pointers:
the floor of the compiled ``fmu`` kernels (bench/bench_backends.py ``--fmu``, issue 23).

    python bench/fused_numba_fmu.py [--steps N] [--repeat R]

The FMU (build/fmus/two_link_robot.fmu, FMI 2) is extracted and instantiated with fmpy; the
loops call its C functions through ctypes function pointers that numba compiles to direct
calls, with the value references and values in preallocated arrays. Per step they make the
calls an FMI 2 master must make (FMI 2.0.x section 3.2.3, continuous-time mode):

* model exchange, classical RK4, per stage: ``fmi2SetTime`` (only when the time changed: the
  two middle stages share it), ``fmi2SetContinuousStates``, ``fmi2SetReal`` of the inputs,
  ``fmi2GetDerivatives``; the outputs q, q' are the states (no ``fmi2GetReal``); the FMU has no
  event indicators and sets completedIntegratorStepNotNeeded, so neither
  ``fmi2GetEventIndicators`` nor ``fmi2CompletedIntegratorStep`` is called;
* co-simulation, per communication step: ``fmi2GetReal`` of the outputs at t, ``fmi2SetReal``
  of the inputs, ``fmi2DoStep(t, h)``.

Two diagrams each: ``pd`` is diagrams/pd_robot.yaml (the PD law on q_d = [0.5 sin 2t,
0.5 cos 2t], the controller's arithmetic as pd_controller has it), ``alone`` the constant
torque [1, 0.5] into the FMU (bench_backends' "FMU alone" row). ``pd`` is checked against the
compiled engine's run of the same diagram (the largest difference of q is printed).
"""
from __future__ import annotations

import argparse
import ctypes
import math
from pathlib import Path

import numpy as np
from numba import njit

ROOT = Path(__file__).resolve().parents[1]
FMU = ROOT / "build" / "fmus" / "two_link_robot.fmu"
KP, KD, FS = 20.0, 10.0, (8.45, 2.35)
VR_TAU, VR_Y, VR_FS = (1, 2), (5, 6, 7, 8), (18, 19)

_I64, _D = ctypes.c_int64, ctypes.c_double


def _fn(lib, name: str, *args):
    """The C function ``name`` of the FMU's library with integer-register arguments (pointers
    and sizes as int64, the x86-64 ABI passes them alike) and doubles."""
    f = getattr(lib, name)
    f.restype, f.argtypes = ctypes.c_int, [_D if a == "d" else _I64 for a in args]
    return f


def open_fmu(kind: str):
    """(fmpy model, its library, the fmi2Component address) of an initialised instance in
    continuous-time mode (ME) or step mode (CS)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Model, FMU2Slave
    if not FMU.exists():
        from fmuloop.fmus.build import build
        build("two_link_robot", out=FMU.parent, fmi_version="2")
    md = read_model_description(str(FMU))
    cls = FMU2Model if kind == "me" else FMU2Slave
    m = cls(guid=md.guid, unzipDirectory=extract(str(FMU)), modelIdentifier="two_link_robot",
            instanceName="hand")
    m.instantiate()
    m.setupExperiment(startTime=0.0)
    m.enterInitializationMode()
    m.setReal(list(VR_FS), list(FS))
    m.exitInitializationMode()
    if kind == "me":
        m.newDiscreteStates()
        m.enterContinuousTimeMode()
    return m, m.dll, ctypes.cast(m.component, ctypes.c_void_p).value


def me_loop(lib, pd: bool):
    """The RK4 loop over the ME FMU: ``loop(c, n, h, x, log)`` (``log``: q per step)."""
    set_time = _fn(lib, "fmi2SetTime", "p", "d")
    set_x = _fn(lib, "fmi2SetContinuousStates", "p", "p", "p")
    set_real = _fn(lib, "fmi2SetReal", "p", "p", "p", "p")
    get_der = _fn(lib, "fmi2GetDerivatives", "p", "p", "p")
    use_pd = pd

    @njit(error_model="numpy")
    def stage(c, t, tlast, xs, vr, tau, k):
        if use_pd:
            qd1, qd2 = 0.5 * math.sin(2.0 * t), 0.5 * math.cos(2.0 * t)
            dqd1, dqd2 = 1.0 * math.cos(2.0 * t), -1.0 * math.sin(2.0 * t)
            tau[0] = -KP * (xs[0] - qd1) - KD * (xs[2] - dqd1)
            tau[1] = -KP * (xs[1] - qd2) - KD * (xs[3] - dqd2)
        st = 0
        if t != tlast:
            st |= set_time(c, t)
        st |= set_x(c, xs.ctypes.data, 4)
        st |= set_real(c, vr.ctypes.data, 2, tau.ctypes.data)
        st |= get_der(c, k.ctypes.data, 4)
        return st

    @njit(error_model="numpy")
    def loop(c, n, h, x, log):
        vr = np.array(VR_TAU, dtype=np.uint32)
        tau = np.array([1.0, 0.5])
        K = np.empty((4, 4))
        xs = np.empty(4)
        st = 0
        tlast = math.nan
        for i in range(n):
            t = i * h
            st |= stage(c, t, tlast, x, vr, tau, K[0])
            tlast = t
            for s in range(1, 4):
                ts = t + (0.5 if s < 3 else 1.0) * h
                a = 0.5 * h if s < 3 else h
                for j in range(4):
                    xs[j] = K[s - 1, j] * a + x[j]
                st |= stage(c, ts, tlast, xs, vr, tau, K[s])
                tlast = ts
            for j in range(4):
                x[j] = (K[0, j] * (h / 6.0) + K[1, j] * (h / 3.0) + K[2, j] * (h / 3.0)
                        + K[3, j] * (h / 6.0)) + x[j]
            log[i + 1, 0] = x[0]
            log[i + 1, 1] = x[1]
        return st
    return loop


def cs_loop(lib, pd: bool):
    """The doStep loop over the CS FMU: ``loop(c, n, h, x, log)`` (``x`` unused)."""
    get_real = _fn(lib, "fmi2GetReal", "p", "p", "p", "p")
    set_real = _fn(lib, "fmi2SetReal", "p", "p", "p", "p")
    do_step = _fn(lib, "fmi2DoStep", "p", "d", "d", "p")
    use_pd = pd

    @njit(error_model="numpy")
    def loop(c, n, h, x, log):
        vr_tau, vr_y = np.array(VR_TAU, dtype=np.uint32), np.array(VR_Y, dtype=np.uint32)
        tau, y = np.array([1.0, 0.5]), np.zeros(4)
        st = 0
        for i in range(n):
            t = i * h
            st |= get_real(c, vr_y.ctypes.data, 4, y.ctypes.data)
            if use_pd:
                qd1, qd2 = 0.5 * math.sin(2.0 * t), 0.5 * math.cos(2.0 * t)
                dqd1, dqd2 = 1.0 * math.cos(2.0 * t), -1.0 * math.sin(2.0 * t)
                tau[0] = -KP * (y[0] - qd1) - KD * (y[2] - dqd1)
                tau[1] = -KP * (y[1] - qd2) - KD * (y[3] - dqd2)
            st |= set_real(c, vr_tau.ctypes.data, 2, tau.ctypes.data)
            st |= do_step(c, t, h, 1)
            log[i, 0] = y[0]
            log[i, 1] = y[1]
        st |= get_real(c, vr_y.ctypes.data, 4, y.ctypes.data)
        log[n, 0] = y[0]
        log[n, 1] = y[1]
        return st
    return loop


class HandLoop:
    """One hand loop: ``run(n)`` runs n steps on a fresh instance, returns q per step."""

    def __init__(self, kind: str, pd: bool):
        self.kind, self.pd = kind, pd
        self.h = 1e-3
        m, lib, _ = open_fmu(kind)
        self._lib = lib
        self._loop = (me_loop if kind == "me" else cs_loop)(lib, pd)
        m.terminate()
        m.freeInstance()

    def run(self, n: int) -> np.ndarray:
        m, _, c = open_fmu(self.kind)
        log = np.zeros((n + 1, 2))
        x = np.zeros(4)
        try:
            st = self._loop(c, n, self.h, x, log)
        finally:
            m.terminate()
            m.freeInstance()
        if st > 1:
            raise RuntimeError(f"an FMI call failed (status {st})")
        return log


def marginal_us(loop: HandLoop, n: int, repeat: int) -> float:
    """(T(2n) - T(n)) / n in microseconds, best of ``repeat`` each, in turns (instantiation
    and the first call drop out)."""
    import time
    t1 = t2 = math.inf
    loop.run(10)
    for _ in range(repeat):
        for k, m in ((1, n), (2, 2 * n)):
            t0 = time.perf_counter()
            loop.run(m)
            dt = time.perf_counter() - t0
            if k == 1:
                t1 = min(t1, dt)
            else:
                t2 = min(t2, dt)
    return 1e6 * (t2 - t1) / n


def engine_q(kind: str, n: int) -> np.ndarray:
    """q per grid point of diagrams/pd_robot.yaml with the robot FMU, compiled backend."""
    from fmuloop.runner.app.api import load_diagram, run_diagram
    ov = ["blocks.plant.type=fmu", f"blocks.plant.path={FMU}", "blocks.plant.params={}",
          "blocks.plant.inputs={u: [tau1, tau2]}",
          "blocks.plant.outputs={q: [q1, q2], dq: [dq1, dq2]}",
          "blocks.plant.start={fs1: 8.45, fs2: 2.35}", f"blocks.plant.kind={kind}",
          "log=[plant.q]", "metrics={}", "plots=[]", "simulation.backend=compiled",
          f"simulation.stop_time={n * 1e-3:.9g}"]
    res = run_diagram(load_diagram(ROOT / "diagrams" / "pd_robot.yaml", overrides=ov),
                      out_dir=None, plots=False)
    return np.asarray(res.signals["plant.q"])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=200000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-check", action="store_true", help="skip the engine comparison")
    args = ap.parse_args(argv)
    print(f"{'hand loop':14s} {'us/step':>8s}   (marginal, best of {args.repeat})")
    for kind in ("me", "cs"):
        for pd in (True, False):
            loop = HandLoop(kind, pd)
            us = marginal_us(loop, args.steps, args.repeat)
            name = f"{'pd_robot' if pd else 'FMU alone'} {kind}"
            tail = ""
            if pd and not args.no_check:
                q = loop.run(2000)
                qe = engine_q(kind, 2000)
                k = min(len(q), len(qe))
                tail = f"   max |q - q_engine| = {np.max(np.abs(q[:k] - qe[:k])):.2g} rad"
            print(f"{name:14s} {us:8.3f}{tail}", flush=True)


if __name__ == "__main__":
    main()
