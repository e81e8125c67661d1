"""Figure 3-2 with the CS robot FMU: one-step against iterative coupling, with and without
input interpolation; the distance to the model-exchange run and the cost per step.

    python bench/bench_coupling.py [--stop 8] [--steps 2000] [--rounds 5] [--seeds 2,3,4]
                                   [--fmu PATH] [--fmu3 PATH]

Part 1 runs diagrams/ch3_identifier_rise_fmu.yaml to ``--stop`` s (and to 3 s, the horizon of
tests/fmus/test_swap.py) with the plant as model exchange (the reference) and as
co-simulation in five ways: one-step (inputs held), one-step with extrapolated input slopes,
iterative (inputs held), iterative with interpolated inputs, the same with
``coupling_order: 3`` (cubic through the past communication points); it prints max
|q - q_ME| (rad), the iterations per step and the steps whose iteration stalled, for the FMI 2
robot FMU (inputs: first derivatives) and the FMI 3 one (inputs set at its stage times).
Then: the iterated runs (FMI 3) for the diagram's other weight seeds ``--seeds`` (how much of
the figure past the chatter onset is the draw of the sign term); the same diagram with the
sign term off (beta1 = 1e-12, a diagnostic: the coupling error of a smooth loop); the
reference's own spread (ME at 1 and 0.5 ms, and the CS runs, against ME at 0.25 ms). Part 2
times a step of each CS variant and of the ME run (``Master.run`` alone over ``--steps``
steps, the FMU instantiated before; the iterated ones with the FMI 3 robot too), in
interleaved rounds, best of ``--rounds``.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
from bench_fmu import _fmu_path as _fmu  # noqa: E402  (next to this script)
from docs_report import run  # noqa: E402  (bench/docs_report.py, next to this script)

ROOT = Path(__file__).resolve().parents[1]
DIAGRAM = ROOT / "diagrams" / "ch3_identifier_rise_fmu.yaml"
VARIANTS = {
    "ME (reference)": ["blocks.plant.kind=me"],
    "CS one-step, held": ["blocks.plant.kind=cs"],
    "CS one-step, extrapolated": ["blocks.plant.kind=cs", "blocks.plant.interpolate_inputs=true"],
    "CS iterative, held": ["blocks.plant.kind=cs", "simulation.coupling=iterative"],
    "CS iterative, interpolated": ["blocks.plant.kind=cs", "simulation.coupling=iterative",
                                   "blocks.plant.interpolate_inputs=true"],
    "CS iterative, interp., cubic": ["blocks.plant.kind=cs", "simulation.coupling=iterative",
                                     "blocks.plant.interpolate_inputs=true",
                                     "simulation.coupling_order=3"],
}
ITERATED = ["CS iterative, interpolated", "CS iterative, interp., cubic"]


def _run(fmu: Path, stop: float, extra: list[str]):
    from fmuloop.runner.app.api import load_diagram, run_diagram
    d = load_diagram(DIAGRAM, [f"blocks.plant.path={fmu}", f"simulation.stop_time={stop:g}",
                               *extra])
    return run_diagram(d, plots=False, supervise=False)


def accuracy(fmu: Path, stop: float, variants=tuple(VARIANTS)[1:], extra=(), title="") -> None:
    print(f"\nmax |q - q_ME| (rad) of Figure 3-2 at 1 ms, {fmu.name}{title}")
    print(f"{'variant':28s} {'to 3 s':>10s} {f'to {stop:g} s':>10s} {'it/step':>8s} "
          f"{'max it':>6s} {'stalled':>8s} {'final residual':>15s}")
    me = _run(fmu, stop, VARIANTS["ME (reference)"] + list(extra))
    three = me.t <= 3.0 + 1e-9
    for name in variants:
        r = _run(fmu, stop, VARIANTS[name] + list(extra))
        e = np.abs(r.signals["plant.q"] - me.signals["plant.q"]).max(axis=1)
        c = r.solve.get("coupling")
        it = f"{c['iterations_mean']:8.3f} {c['iterations_max']:6d} " \
             f"{c['unconverged_steps']:8d} {c['final_residual_max']:15.3g}" if c else \
            f"{'-':>8s} {'-':>6s} {'-':>8s} {'-':>15s}"
        print(f"{name:28s} {e[three].max():10.3e} {e.max():10.3e} {it}")


def seeds(fmu: Path, stop: float, which: list[int]) -> None:
    """The iterated runs for other weight seeds of the identifier and the controller: past
    the chatter onset (~4.5 s) the distance to ME is the draw of the sign term."""
    for sd in which:
        accuracy(fmu, stop, ITERATED, [f"simulation.seed={sd}"], f", simulation.seed {sd}")


def smooth(fmu: Path, stop: float) -> None:
    """A diagnostic, not Figure 3-2: the sign term off (beta1 = 1e-12), the loop is smooth
    and what is left is the coupling error."""
    accuracy(fmu, stop, ITERATED, ["blocks.ctrl.params.beta1=1.0e-12"],
             ", sign term off (beta1 = 1e-12)")


def spread(fmu: Path, stop: float) -> None:
    """How well a fixed step defines the reference: ME at 1 and 0.5 ms, one-step and iterated CS
    at 1 ms, each against ME at 0.25 ms (the finest run)."""
    ref = _run(fmu, stop, VARIANTS["ME (reference)"] + ["simulation.step=2.5e-4"])
    print(f"\nmax |q - q_ME(0.25 ms)| (rad), the reference's own spread, {fmu.name}")
    runs = {"ME at 1 ms": VARIANTS["ME (reference)"],
            "ME at 0.5 ms": VARIANTS["ME (reference)"] + ["simulation.step=5e-4"],
            "CS one-step, held, 1 ms": VARIANTS["CS one-step, held"],
            "CS iterative, interp., 1 ms": VARIANTS["CS iterative, interpolated"],
            "CS it., interp., cubic, 1 ms": VARIANTS["CS iterative, interp., cubic"]}
    for name, extra in runs.items():
        r = _run(fmu, stop, extra)
        idx = np.searchsorted(ref.t, r.t - 1e-12)
        e = np.abs(ref.signals["plant.q"][idx] - r.signals["plant.q"]).max(axis=1)
        print(f"{name:28s} {e[r.t <= 3.0 + 1e-9].max():10.3e} {e.max():10.3e}")


def cost(fmu: Path, fmu3: Path, steps: int, rounds: int) -> None:
    """Every variant with the FMI 2 robot, the iterated ones with the FMI 3 robot too."""
    from fmuloop.runner.app.api import compile_diagram, load_diagram

    def timed(path, extra):
        d = load_diagram(DIAGRAM, [f"blocks.plant.path={path}",
                                   f"simulation.stop_time={steps * 1e-3:g}", *extra])
        with compile_diagram(d, plots=False) as c:   # the master's loop alone
            c.start()
            t0 = time.perf_counter()
            c.master.run()
            return (time.perf_counter() - t0) / steps * 1e6

    runs = {k: (fmu, extra) for k, extra in VARIANTS.items()}
    runs.update({f"{k}, FMI 3": (fmu3, VARIANTS[k]) for k in ITERATED})
    best = {k: math.inf for k in runs}
    for _ in range(rounds):
        for k, (path, extra) in runs.items():
            best[k] = min(best[k], timed(path, extra))
    base = best["CS one-step, held"]
    print(f"\ncost of a step (Master.run over {steps} steps, best of {rounds} interleaved "
          f"rounds; python {sys.version.split()[0]}, {os.cpu_count()} cpus, load "
          f"{os.getloadavg()[0]:.1f})")
    for k, us in best.items():
        print(f"{k:36s} {us:9.1f} us/step  {us / base:5.2f}x one-step held")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stop", type=float, default=8.0, help="end time of part 1 (s)")
    ap.add_argument("--steps", type=int, default=2000, help="steps of part 2's runs")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seeds", default="2,3,4", help="other weight seeds (the diagram has 1)")
    ap.add_argument("--fmu", help="the robot FMU (default build/fmus/two_link_robot.fmu)")
    ap.add_argument("--fmu3", help="the FMI 3 robot FMU (default "
                                   "build/fmus/two_link_robot_fmi3.fmu)")
    a = ap.parse_args(argv)
    fmu, fmu3 = _fmu(a.fmu), _fmu(a.fmu3, fmi_version="3")
    accuracy(fmu, a.stop)
    accuracy(fmu3, a.stop, ITERATED)
    seeds(fmu3, a.stop, [int(s) for s in a.seeds.split(",") if s])
    smooth(fmu3, a.stop)
    spread(fmu3, a.stop)
    cost(fmu, fmu3, a.steps, a.rounds)
    return 0


if __name__ == "__main__":
    raise SystemExit(run(main, __file__))
