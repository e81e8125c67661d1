"""Two co-simulation FMUs at different communication steps (1 ms and 10 ms), each driving the
other, against the same coupling written by hand with fmpy's low-level API: identical values.

The master's order (docs/master.md): at t_n every FMU hitting n gives its outputs (the other
holds its last ones), then each hitting FMU gets its inputs at t_n and steps; the 10 ms FMU
sees the 1 ms one's outputs at its own communication points only."""
from __future__ import annotations

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from fmuloop.runner.app.api import load_diagram, run_diagram

H, M, N = 1e-3, 10, 200                 # fast step, slow step = M * H, grid steps
START = {"a": {"q1_0": 0.3, "dq2_0": -0.5}, "b": {"q2_0": -0.2}}


def diagram(path, coupling: str) -> dict:
    def fmu(name, step):
        return {"type": "fmu", "path": str(path), "kind": "cs", "step": step,
                "inputs": {"u": ["tau1", "tau2"]}, "outputs": {"q": ["q1", "q2"]},
                "start": START[name]}
    return {"simulation": {"stop_time": N * H, "step": H, "coupling": coupling},
            "blocks": {"a": fmu("a", H), "b": fmu("b", M * H)},
            "connections": ["a.q -> b.u", "b.q -> a.u"], "log": ["a.q", "b.q"]}


def by_hand(path, tmp_path) -> tuple[np.ndarray, np.ndarray]:
    """The coupling with fmpy: a steps every H with b's held outputs, b every M H with a's
    outputs at its communication points."""
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    q, tau = [vr["q1"], vr["q2"]], [vr["tau1"], vr["tau2"]]
    slaves = {}
    for name in ("a", "b"):
        s = FMU2Slave(guid=md.guid, unzipDirectory=extract(path, tmp_path / name),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        for k, v in START[name].items():
            s.setReal([vr[k]], [v])
        s.enterInitializationMode()
        s.exitInitializationMode()
        slaves[name] = s
    a, b = slaves["a"], slaves["b"]
    qa, qb = a.getReal(q), b.getReal(q)
    rows_a, rows_b = [qa], [qb]
    try:
        for n in range(N):
            t = n * H
            a.setReal(tau, qb)
            a.doStep(t, H)
            if n % M == 0:
                b.setReal(tau, qa)
                b.doStep(t, M * H)
            qa = a.getReal(q)
            if (n + 1) % M == 0:
                qb = b.getReal(q)
            rows_a.append(qa)
            rows_b.append(qb)
    finally:
        for s in (a, b):
            s.terminate()
            s.freeInstance()
    return np.array(rows_a), np.array(rows_b)


@pytest.mark.parametrize("coupling", ["one_step", "iterative"])
def test_two_rates_equal_the_hand_coupled_fmpy_loop(built_fmus, tmp_path, coupling):
    path = built_fmus["two_link_robot"]
    qa, qb = by_hand(path, tmp_path)
    res = run_diagram(load_diagram(diagram(path, coupling)), supervise=False)
    assert np.array_equal(res.signals["a.q"], qa) and np.array_equal(res.signals["b.q"], qb)
    assert np.ptp(qb[:, 1]) > 1e-3 and np.ptp(qa[:, 0]) > 1e-3      # both move, coupled
    if coupling == "iterative":     # a at the master's step is iterated, b (10 ms) held
        c = res.solve["coupling"]
        assert c["iterated"] == ["a"] and c["held"] == ["b"] and c["iterations_max"] == 1
