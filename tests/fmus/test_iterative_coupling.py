"""Iterative coupling of co-simulation FMUs and inputs interpolated over a communication step,
with the bundled C robot FMU (FMI 2 and 3): its state saved and restored, its inputs moving
linearly through a step, Figure 3-2 against the model-exchange run, a diagram mixing ME and
CS FMUs with native blocks, and the refusals."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fmuloop.errors import DiagramError
from fmuloop.fmus.factory import open_fmu
from fmuloop.runner.app.api import load_diagram, run_diagram

DIAGRAMS = Path(__file__).resolve().parents[2] / "diagrams"
ROBOTS = ["two_link_robot", "two_link_robot_fmi3"]


@pytest.mark.parametrize("fmu", ROBOTS)
def test_fmu_state_saved_and_restored_repeats_a_step_bit_for_bit(built_fmus, fmu):
    with open_fmu(built_fmus[fmu], kind="cs", name="plant") as f:
        md = f.md
        ins = [v for v in md.modelVariables if v.name in ("tau1", "tau2")]
        outs = [v for v in md.modelVariables if v.name in ("q1", "q2", "dq1", "dq2")]
        f.prepare_io(ins, outs)
        f.initialize({"q1_0": 0.3}, t0=0.0)
        f.u[:] = [1.0, -2.0]
        f.set_inputs(0.0)
        f.do_step(0.0, 1e-3)
        f.save_state(1e-3)
        runs = []
        for tau in ([5.0, 1.0], [5.0, 1.0], [-3.0, 0.5]):
            f.restore_state(1e-3)
            f.u[:] = tau
            f.set_inputs(1e-3)
            f.do_step(1e-3, 1e-3)
            f.get_outputs(2e-3)
            runs.append(f.y.copy())
    assert np.array_equal(runs[0], runs[1]) and not np.allclose(runs[0], runs[2])


def ramp_diagram(plant: dict, sim: dict | None = None) -> dict:
    """The robot driven by the torque ramp u = [2 t, -t]; ``plant`` the plant block."""
    return {"simulation": {"stop_time": 0.5, "step": 1e-3, **(sim or {})},
            "blocks": {"u": {"type": "expression", "params": {"expr": ["2*t", "-t"]}},
                       "plant": plant},
            "connections": ["u.y -> plant.u"], "log": ["plant.x"]}


def cs_robot(path, **extra) -> dict:
    return {"type": "fmu", "path": str(path), "kind": "cs", "inputs": {"u": ["tau1", "tau2"]},
            "outputs": {"x": ["q1", "q2", "dq1", "dq2"]}, "start": {"q1_0": 0.2}, **extra}


@pytest.fixture(scope="module")
def ramp_native():
    plant = {"type": "two_link_robot", "params": {"q0": [0.2, 0], "dq0": [0, 0]}}
    return run_diagram(load_diagram(ramp_diagram(plant))).signals["plant.x"]


@pytest.mark.parametrize("fmu", ROBOTS)
def test_interpolated_inputs_move_through_the_step_as_the_native_stages_see_them(
        built_fmus, ramp_native, fmu):
    """The native robot's RK4 reads the ramp at its stage times; the CS FMU (one RK4 substep
    per step) reads u(t_k) + du (t - t_k) there: iterated, du is the slope to u(t_k+1), so the
    two agree to rounding; held inputs lag (first order in the step), and the one-step scheme's
    extrapolated slope is exact for a ramp after its first step."""
    path = built_fmus[fmu]
    held = run_diagram(load_diagram(ramp_diagram(cs_robot(path))), supervise=False)
    inter = run_diagram(load_diagram(ramp_diagram(cs_robot(path, interpolate_inputs=True),
                                                  {"coupling": "iterative"})), supervise=False)
    extra = run_diagram(load_diagram(ramp_diagram(cs_robot(path, interpolate_inputs=True))),
                        supervise=False)
    err = {k: np.max(np.abs(r.signals["plant.x"] - ramp_native))
           for k, r in (("held", held), ("iterated", inter), ("extrapolated", extra))}
    assert err["iterated"] < 1e-13, err
    assert err["held"] > 1e-5 and err["extrapolated"] < 1e-2 * err["held"], err
    c = inter.solve["coupling"]
    assert c["iterated"] == ["plant"] and c["interpolated"] == ["plant"]
    assert c["iterations_max"] <= 2 and c["unconverged_steps"] == 0


def fig32(path, kind: str, stop: float, extra=()):
    d = load_diagram(DIAGRAMS / "ch3_identifier_rise_fmu.yaml",
                     [f"simulation.stop_time={stop}", f"blocks.plant.path={path}",
                      f"blocks.plant.kind={kind}", *extra])
    return run_diagram(d, plots=False, supervise=False)


@pytest.fixture(scope="module")
def fig32_me(built_fmus):
    return fig32(built_fmus["two_link_robot"], "me", 3)


def test_figure_3_2_iterated_and_interpolated_equals_the_me_run(built_fmus, fig32_me):
    """Over 3 s (the horizon of test_swap's one-step bound, 3.36e-3 rad): iterated with held
    inputs 1.90e-3, iterated and interpolated 5.2e-5 rad (measured)."""
    me = fig32_me.signals["plant.q"]
    path = built_fmus["two_link_robot"]
    held = fig32(path, "cs", 3, ["simulation.coupling=iterative"])
    inter = fig32(path, "cs", 3, ["simulation.coupling=iterative",
                                  "blocks.plant.interpolate_inputs=true"])
    e_held = np.max(np.abs(held.signals["plant.q"] - me))
    e_inter = np.max(np.abs(inter.signals["plant.q"] - me))
    assert e_inter < 1e-4 < e_held < 2.5e-3, (e_inter, e_held)
    c = inter.solve["coupling"]
    assert 2 <= c["iterations_mean"] <= 5 and c["steps"] == 3000
    assert c["unconverged_steps"] <= 3       # where the RISE sign term has no fixed point
    assert held.solve["coupling"]["iterations_max"] == 1   # held inputs: one pass is exact


def test_figure_3_2_cubic_coupling_over_its_first_zero_crossings(built_fmus, fig32_me):
    """coupling_order 3 with the FMI 3 robot (inputs on the cubic too) over 1 s, through the
    sign changes of e2 at 0.59 and 0.73 s that part the linear run by 5.19e-5 rad: 2.41e-7
    (measured; bench_coupling.py has the 8 s figure)."""
    r = fig32(built_fmus["two_link_robot_fmi3"], "cs", 1, [
        "simulation.coupling=iterative", "blocks.plant.interpolate_inputs=true",
        "simulation.coupling_order=3"])
    me = fig32_me.signals["plant.q"][:r.t.size]
    assert np.max(np.abs(r.signals["plant.q"] - me)) < 1e-6
    assert r.solve["coupling"]["input_orders"] == {"plant": 3}


def test_figure_3_2_fmi3_intermediate_update_equals_fmi2_input_derivatives(built_fmus):
    runs = [fig32(built_fmus[f], "cs", 0.5, ["simulation.coupling=iterative",
                                             "blocks.plant.interpolate_inputs=true"])
            for f in ROBOTS]
    assert np.max(np.abs(runs[0].signals["plant.q"] - runs[1].signals["plant.q"])) < 1e-13


def mixed(plant_me: dict, plant_cs: dict, coupling: str) -> dict:
    """A PD-controlled robot (model exchange) whose joint angles are the reference of a second
    PD-controlled robot (co-simulation), with a gain in between: ME, CS, native blocks."""
    return {"simulation": {"stop_time": 1.0, "step": 1e-3, "coupling": coupling},
            "blocks": {"ref": {"type": "trajectory",
                               "params": {"q": ["0.5*sin(2*t)", "0.5*cos(2*t)"]}},
                       "lead": plant_me, "follow": plant_cs,
                       "c1": {"type": "pd_controller", "params": {"kp": 20, "kd": 10}},
                       "c2": {"type": "pd_controller", "params": {"kp": 30, "kd": 12}},
                       "g": {"type": "gain", "params": {"k": 0.8, "n": 2}},
                       "z": {"type": "constant", "params": {"value": [0, 0]}}},
            "connections": ["ref.q -> c1.q_d", "ref.dq -> c1.dq_d", "c1.u -> lead.u",
                            "lead.x[0:2] -> c1.q", "lead.x[2:4] -> c1.dq",
                            "lead.x[0:2] -> g.u", "g.y -> c2.q_d", "z.y -> c2.dq_d",
                            "c2.u -> follow.u", "follow.x[0:2] -> c2.q",
                            "follow.x[2:4] -> c2.dq"],
            "log": ["follow.x", "lead.x"]}


def robot(path, kind, **extra):
    return {"type": "fmu", "path": str(path), "kind": kind, "inputs": {"u": ["tau1", "tau2"]},
            "outputs": {"x": ["q1", "q2", "dq1", "dq2"]}, **extra}


def test_diagram_mixing_me_and_cs_fmus_with_native_blocks(built_fmus):
    path = built_fmus["two_link_robot"]
    native = run_diagram(load_diagram(mixed({"type": "two_link_robot"},
                                            {"type": "two_link_robot"}, "one_step")))
    one = run_diagram(load_diagram(mixed(robot(path, "me"), robot(path, "cs"), "one_step")),
                      supervise=False)
    it = run_diagram(load_diagram(mixed(robot(path, "me"),
                                        robot(path, "cs", interpolate_inputs=True),
                                        "iterative")), supervise=False)
    for r in (one, it):          # the ME robot's states join the ODE: as the native one
        assert np.max(np.abs(r.signals["lead.x"] - native.signals["lead.x"])) < 1e-10
    e_one = np.max(np.abs(one.signals["follow.x"][:, :2] - native.signals["follow.x"][:, :2]))
    e_it = np.max(np.abs(it.signals["follow.x"][:, :2] - native.signals["follow.x"][:, :2]))
    assert e_it < 1e-6 and e_it < 1e-3 * e_one, (e_it, e_one)
    assert it.solve["coupling"]["iterated"] == ["follow"]


def test_run_json_reports_the_iterations(built_fmus, tmp_path):
    f = tmp_path / "d.json"
    f.write_text(json.dumps(ramp_diagram(cs_robot(built_fmus["two_link_robot"],
                                                  interpolate_inputs=True),
                                         {"coupling": "iterative", "stop_time": 0.05})))
    out = tmp_path / "out"
    p = subprocess.run([sys.executable, "-m", "fmuloop.runner", "run", str(f), "--out",
                        str(out), "--no-plots"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    c = json.loads((out / "run.json").read_text())["coupling"]
    assert c["scheme"] == "iterative" and c["steps"] == 50 and c["iterations_total"] >= 50
    assert c["final_residual_max"] <= c["tolerance"] == 1e-8


def test_fmu_without_get_set_state_is_refused_for_iterative_coupling(test_fmus):
    d = {"simulation": {"stop_time": 0.1, "step": 0.01, "coupling": "iterative"},
         "blocks": {"c": {"type": "fmu", "path": str(test_fmus["counter"]), "kind": "cs"}},
         "log": ["c.x"]}
    with pytest.raises(DiagramError, match=r"block 'c': simulation.coupling: iterative repeats "
                                           r"each communication step from a saved FMU state, "
                                           r"but counter.fmu does not declare "
                                           r"canGetAndSetFMUstate"):
        run_diagram(load_diagram(d), supervise=False)


def test_interpolation_is_refused_where_the_fmu_cannot_or_the_kind_is_me(test_fmus, built_fmus):
    base = {"type": "fmu", "path": str(test_fmus["resource_gain"]), "kind": "cs",
            "inputs": {"u": "u"}, "interpolate_inputs": True}
    d = {"simulation": {"stop_time": 0.1, "step": 0.01},
         "blocks": {"src": {"type": "sine"}, "f": base}, "connections": ["src.y -> f.u"]}
    with pytest.raises(DiagramError, match=r"block 'f' parameter 'interpolate_inputs': "
                                           r"resource_gain.fmu does not declare "
                                           r"canInterpolateInputs"):
        run_diagram(load_diagram(d), supervise=False)
    d["blocks"]["f"] = robot(built_fmus["two_link_robot"], "me", interpolate_inputs=True)
    d["connections"] = []
    d["blocks"].pop("src")
    d["blocks"]["z"] = {"type": "constant", "params": {"value": [0, 0]}}
    d["connections"] = ["z.y -> f.u"]
    with pytest.raises(DiagramError, match=r"'interpolate_inputs': applies to kind cs"):
        run_diagram(load_diagram(d), supervise=False)
