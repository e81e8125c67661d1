"""``fmuloop ssp import`` of SSP systems written as OMSimulator and libcosim write them (zips of
an .ssd and FMUs built from C in the session, ``ssp_systems.py``): nested systems, parameter
bindings at both levels (the higher one wins), .ssm mappings, LinearTransformation and unit
conversion, OSP step annotations, unconnected outputs, a one-component system. Each imports
and runs as it is; where fmpy's ``simulate_ssp`` reads the system the run equals it, where it
does not (it ignores transformations, units and bindings) the logged signals obey the exact
relation the connection states.

fmpy labels the values after the step [t_k, t_k+1] with t_k, fmuloop with t_k+1, and fmpy
feeds every input 0.0 before its first step where fmuloop (like libcosim and OMSimulator)
feeds the outputs at the start time: the systems compared with fmpy start from zero outputs.
"""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from fmuloop.runner.app.cli import main


def do_import(ssp, diagram, *args, capsys=None) -> tuple[int, str]:
    rc = main(["ssp", "import", str(ssp), "-o", str(diagram), *args])
    err = capsys.readouterr().err if capsys is not None else ""
    return rc, err


def run(diagram, out) -> dict:
    assert main(["run", str(diagram), "--out", str(out), "--no-plots", "--set",
                 "simulation.format=npz"]) == 0
    with np.load(out / "signals.npz") as z:
        return {k: z[k][:, 0] if z[k].ndim == 2 else z[k] for k in z.files}


def fmpy_run(ssp, stop, step, params: dict):
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet
    ps = ParameterSet(parameters=[Parameter(name=n, type="Real", value=v)
                                  for n, v in params.items()])
    return simulate_ssp(str(ssp), stop_time=stop, step_size=step, parameter_set=ps)


def assert_equals_fmpy(ref, sig, pairs: dict, tol=1e-12) -> float:
    """Largest relative difference over ``{fmpy name: fmuloop column}``, checked <= tol."""
    n = min(len(ref), len(sig["t"]) - 1)
    np.testing.assert_allclose(ref["time"][:n], sig["t"][:n], rtol=0, atol=1e-12)
    worst = 0.0
    for a, b in pairs.items():
        scale = max(1.0, float(np.max(np.abs(ref[a][:n]))))
        d = float(np.max(np.abs(ref[a][:n] - sig[b][1:n + 1]))) / scale
        assert d <= tol, (a, d)
        worst = max(worst, d)
    return worst


def test_nested_system_with_parameters_at_both_levels_equals_fmpy(ssp_fmus, ssp_kit, tmp_path,
                                                                   capsys):
    """Flattened with the path in the block names; the root's .ssv (addP.k1 = -200, as in
    OMSimulator's toplevelparameter test) wins over the component's own inline 10."""
    ssp = ssp_kit.pack(tmp_path / "nested.ssp", ssp_kit.case_nested(), ssp_fmus)
    diagram = tmp_path / "imp" / "nested.yaml"
    assert do_import(ssp, diagram, capsys=capsys) == (0, "")
    d = yaml.safe_load(diagram.read_text())
    assert set(d["blocks"]) == {"src", "sub__filt", "sub__add"}
    assert d["blocks"]["sub__add"]["start"] == {"k1": -200.0, "k2": 20.0}
    assert d["blocks"]["src"]["start"] == {"u": 1.0, "k": 2.0}
    assert d["connections"] == ["src.x -> sub__filt.u", "sub__filt.x -> sub__add.u1",
                                "src.x -> sub__add.u2"]
    assert d["simulation"]["step"] == 0.01 and d["simulation"]["stop_time"] == 1.0
    sig = run(diagram, tmp_path / "run")
    assert np.all(sig["sub__add.k1_out"] == -200.0)
    ref = fmpy_run(ssp, 1.0, 0.01, {"src.u": 1.0, "src.k": 2.0, "sub.add.k1": -200.0,
                                    "sub.add.k2": 20.0})
    assert_equals_fmpy(ref, sig, {"src.x": "src.x", "sub.filt.x": "sub__filt.x",
                                  "sub.add.y": "sub__add.y", "sub.yout": "sub__add.y"})
    assert abs(sig["sub__add.y"][-1]) > 100            # the loop moves


def test_one_level_precedence_later_binding_wins_and_prefix(ssp_fmus, ssp_kit, tmp_path):
    ssp = ssp_kit.pack(tmp_path / "p.ssp", ssp_kit.case_precedence(), ssp_fmus)
    diagram = tmp_path / "p.yaml"
    assert main(["ssp", "import", str(ssp), "-o", str(diagram)]) == 0
    d = yaml.safe_load(diagram.read_text())
    assert d["blocks"]["sub__add"]["start"] == {"k1": 3.0, "k2": 5.0}
    assert "1 parameter(s) of the binding at p.ssp: SystemStructure.ssd line 2 name no " \
           "variable or connector of the root system and are ignored, as SSP allows: " \
           "'nothing.here'" in diagram.read_text()


def test_linear_transformations_and_unit_conversions_are_gain_and_offset(ssp_fmus, ssp_kit,
                                                                        tmp_path):
    """The maps of ``case_transforms``: each y = u (k = 1, bias = 0) read one step later
    equals the map of src.x exactly."""
    ssp = ssp_kit.pack(tmp_path / "lt.ssp", ssp_kit.case_transforms(), ssp_fmus)
    diagram = tmp_path / "lt.yaml"
    assert main(["ssp", "import", str(ssp), "-o", str(diagram)]) == 0
    d = yaml.safe_load(diagram.read_text())
    b = d["blocks"]
    assert b["d1__u__offset"]["params"]["value"] == pytest.approx(273.15, rel=1e-15)
    assert "d1__u__gain" not in b and "d3__u__gain" not in b and "d3__u__offset" not in b
    assert (b["d2__u__gain"]["params"]["k"], b["d2__u__offset"]["params"]["value"]) == (2, 1)
    assert b["d4__u__gain"]["params"]["k"] == 2
    assert b["d4__u__offset"]["params"]["value"] == pytest.approx(2 * 273.15 + 1, rel=1e-15)
    assert b["sub__d5__u__offset"]["params"]["value"] == pytest.approx(273.15, rel=1e-13)
    assert "src.x -> d3.u" in d["connections"]
    sig = run(diagram, tmp_path / "run")
    x = sig["src.x"]
    assert x[-1] > 40
    for col, (f, o) in ssp_kit.TRANSFORMS.items():
        np.testing.assert_allclose(sig[col][1:], f * x[:-1] + o, rtol=1e-13, atol=0,
                                   err_msg=col)
        np.testing.assert_allclose(sig[col][0], f * x[0] + o, rtol=1e-13)


def test_parameter_mapping_with_transformations_and_parameter_units(ssp_fmus, ssp_kit,
                                                                     tmp_path):
    ssp = ssp_kit.pack(tmp_path / "m.ssp", ssp_kit.case_mapping(), ssp_fmus)
    diagram = tmp_path / "m.yaml"
    assert main(["ssp", "import", str(ssp), "-o", str(diagram)]) == 0
    b = yaml.safe_load(diagram.read_text())["blocks"]
    assert b["a"]["start"] == {"k": 13.0, "x0": pytest.approx(293.15, rel=1e-15)}
    assert b["b"]["start"] == {"x0": 20.0}
    assert b["c"]["start"] == {"k": 3.5}
    sig = run(diagram, tmp_path / "run")
    assert sig["a.k_out"][0] == 13.0 and sig["c.k_out"][0] == 3.5
    assert sig["a.x"][0] == pytest.approx(293.15, rel=1e-15) and sig["b.x"][0] == 20.0


def test_osp_annotations_base_step_and_step_hints(ssp_fmus, ssp_kit, tmp_path, capsys):
    """libcosim's demo layout: no component type, osp:FixedStepAlgorithm baseStepSize 1e-4
    (the FMUs' default step is 1e-3) and a stop time of 2e-4 (not a whole number of 1e-3
    steps); osp:StepSizeHint 3.1e-4 becomes a step of 3 base steps, with a note. Equal to
    fmpy at the base step (its components all step at it) for the components without a
    hint."""
    ssp = ssp_kit.pack(tmp_path / "demo.ssp", ssp_kit.case_osp_demo(), ssp_fmus)
    diagram = tmp_path / "demo.yaml"
    rc, err = do_import(ssp, diagram, capsys=capsys)
    assert rc == 0
    assert err == ("fmuloop: note: component 'slow': its step 0.00031 s is not a whole number "
                   "of communication steps of 0.0001 s; it steps every 3 of them (0.0003 s), "
                   "as libcosim does\n")
    d = yaml.safe_load(diagram.read_text())
    assert d["simulation"]["step"] == 1e-4 and d["simulation"]["stop_time"] == 2e-3
    assert d["blocks"]["slow"]["step"] == pytest.approx(3e-4, rel=1e-15)
    assert "step" not in d["blocks"]["dst"]
    text = diagram.read_text()
    assert "# - the communication step: the file's osp:FixedStepAlgorithm baseStepSize " \
           "(demo.ssp: SystemStructure.ssd line 2) (0.0001 s)" in text
    assert "# - the stop time: the file's DefaultExperiment stopTime" in text
    sig = run(diagram, tmp_path / "run")
    assert len(sig["t"]) == 21
    # slow steps every 3 base steps: x changes only at t = 0.6, 0.9, ... ms (its first step,
    # from 0 to 0.3 ms, has the input src.x(0) = 0)
    steps = np.flatnonzero(np.diff(sig["slow.x"])) + 1
    assert list(steps) == [6, 9, 12, 15, 18]
    ref = fmpy_run(ssp, 2e-3, 1e-4, {"src.u": 1.0, "src.tau": 1e-3})
    assert_equals_fmpy(ref, sig, {"src.x": "src.x", "dst.x": "dst.x"})


def test_one_component_system_logs_its_unconnected_outputs(ssp_fmus, ssp_kit, tmp_path):
    ssp = ssp_kit.pack(tmp_path / "one.ssp", ssp_kit.case_one_component(), ssp_fmus)
    diagram = tmp_path / "one.yaml"
    assert main(["ssp", "import", str(ssp), "-o", str(diagram)]) == 0
    d = yaml.safe_load(diagram.read_text())
    assert d["log"] == ["only.x", "only.y"] and d["connections"] == []
    sig = run(diagram, tmp_path / "run")
    assert sig["only.x"][-1] == pytest.approx(2 * (1 - np.exp(-2)), rel=1e-6)   # rk4, 0.05 s
    # fmpy sets every declared input connector from its (unconnected: 0.0) value at each
    # step, so it reads this system differently (u = 0, not the bound 2): the run is
    # compared with the closed form instead


def test_bundled_robot_loop_equals_fmpy_and_needs_suppressed_units(built_fmus, ssp_kit, tmp_path,
                                                                    capsys):
    """Two robots, each one's angle q1 (rad) driving the other's torque tau1 (N.m): the units
    measure different quantities, so the import refuses the connections unless they say
    suppressUnitConversion (as fmpy and libcosim pass them, ignoring units)."""
    def make(suppress):
        return ssp_kit.pack(tmp_path / "robots.ssp", ssp_kit.case_robots(suppress), built_fmus)
    diagram = tmp_path / "imported" / "robots.yaml"
    rc, err = do_import(make(False), diagram, "--step", "1e-3", capsys=capsys)
    assert rc == 1 and not (tmp_path / "imported").exists()
    assert err == ("fmuloop: error: robots.ssp: SystemStructure.ssd line 2 <Connection>: the "
                   "units 'rad' (rad^1) and 'N.m' (kg^1 m^2 s^-2) measure different quantities; "
                   "no conversion is linear between them; suppressUnitConversion=\"true\" on "
                   "the connection passes the value unchanged (as fmpy and libcosim, which "
                   "ignore units, do)\n")
    ssp = make(True)
    assert do_import(ssp, diagram, "--step", "1e-3", capsys=capsys) == (0, "")
    d = yaml.safe_load(diagram.read_text())
    assert d["blocks"]["robot_a"] == {"type": "fmu", "path": "two_link_robot.fmu", "kind": "cs",
                                      "inputs": {"tau1": "tau1"}, "outputs": {"q1": "q1"},
                                      "start": {"dq1_0": 2.0},
                                      "params": {"direct_feedthrough": False}}
    sig = run(diagram, tmp_path / "run")
    assert sig["robot_a.q1"][-1] > 0.5 and abs(sig["robot_b.q1"][-1]) > 1e-3
    ref = fmpy_run(ssp, 2.0, 1e-3, {"robot_a.dq1_0": 2.0})
    assert_equals_fmpy(ref, sig, {"robot_a.q1": "robot_a.q1", "robot_b.q1": "robot_b.q1"})


def test_root_inputs_are_constants_and_system_parameters_reach_fmu_parameters(
        ssp_fmus, ssp_kit, tmp_path, capsys):
    """OMSimulator's toplevelparameter and import_hierarchical_ssv_sources layouts: a root
    input bound to -20 by the root's .ssv drives a.u (a constant block); an unbound one
    drives b.u at 0.0 (with a note); a system parameter connector bound in the subsystem's
    own binding reaches an FMU parameter through a connection (its start value)."""
    ssp = ssp_kit.pack(tmp_path / "top.ssp", ssp_kit.case_root_inputs(), ssp_fmus)
    diagram = tmp_path / "top.yaml"
    rc, err = do_import(ssp, diagram, capsys=capsys)
    assert rc == 0
    assert err == ("fmuloop: note: system input 'u_free' (top.ssp: SystemStructure.ssd line 2) "
                   "is driven by nothing and no parameter binding gives it a value: held at "
                   "0.0, as fmpy and OMSimulator hold it\n")
    d = yaml.safe_load(diagram.read_text())
    assert d["blocks"]["u_bound"] == {"type": "constant", "params": {"value": -20.0}}
    assert d["blocks"]["u_free"] == {"type": "constant", "params": {"value": 0.0}}
    assert d["blocks"]["sub__c"]["start"] == {"k": 7.5}
    assert {"u_bound.y -> a.u", "u_free.y -> b.u", "u_bound.y -> e.u"} <= set(d["connections"])
    assert [n for n, b in d["blocks"].items() if b["type"] == "constant"] == ["u_bound",
                                                                             "u_free"]
    sig = run(diagram, tmp_path / "run")
    assert np.all(sig["a.y"] == -20.0) and np.all(sig["b.y"] == 0.0)
    assert np.all(sig["e.y"] == -20.0)
    assert np.all(sig["sub__c.k_out"] == 7.5)


@pytest.mark.parametrize("experiment,args,step,stop,why_step,why_stop", [
    ('<ssd:DefaultExperiment startTime="0.5"/>', [], 1e-3, 1.5,
     "the default step of the components' FMUs (0.001 s)",
     "start + 1 s, as the file's DefaultExperiment gives no stopTime (--stop-time changes "
     "it)"),
    ("", ["--stop-time", "0.2"], 1e-3, 0.2, "the default step of the components' FMUs "
     "(0.001 s)", "--stop-time"),
    ("", ["--step", "0.05"], 0.05, 1.0, "--step (0.05 s)",
     "start + 1 s, as the file has no DefaultExperiment (--stop-time changes it)"),
])
def test_default_experiment_variants_and_a_header_that_tells_the_truth(
        ssp_fmus, ssp_kit, tmp_path, experiment, args, step, stop, why_step, why_stop):
    k = ssp_kit
    ssd = k.ssd(k.system("root", k.component("a", "lag", k.connectors(("x", "output")))),
                experiment)
    ssp = k.zip_ssp(tmp_path / "e.ssp", ssd, {"lag": ssp_fmus["lag"]})
    diagram = tmp_path / "e.yaml"
    assert main(["ssp", "import", str(ssp), "-o", str(diagram), *args]) == 0
    text = diagram.read_text()
    sim = yaml.safe_load(text)["simulation"]
    assert (sim["step"], sim["stop_time"]) == (step, stop)
    assert f"# - the communication step: {why_step}\n" in text
    assert f"# - the stop time: {why_stop}\n" in text
    assert "do not agree" not in text


def test_no_step_anywhere_or_steps_that_disagree_ask_for_step(ssp_fmus, ssp_kit, tmp_path,
                                                              capsys):
    import zipfile
    k = ssp_kit
    lag = ssp_fmus["lag"]

    def with_step(name, step):
        """A copy of lag.fmu whose DefaultExperiment has another stepSize (or none)."""
        path = tmp_path / f"{name}.fmu"
        with zipfile.ZipFile(lag) as src, zipfile.ZipFile(path, "w") as dst:
            for info in src.infolist():
                data = src.read(info)
                if info.filename == "modelDescription.xml":
                    data = data.replace(b'stepSize="0.001"', f'stepSize="{step}"'.encode()
                                        if step else b"")
                dst.writestr(info, data)
        return path
    c = k.connectors(("x", "output"))
    ssd = k.ssd(k.system("root", k.component("a", "lag", c) + k.component("b", "lag2", c)))
    ssp = k.zip_ssp(tmp_path / "s.ssp", ssd, {"lag": with_step("l1", 0.01),
                                               "lag2": with_step("l2", 0.02)})
    assert main(["ssp", "import", str(ssp), "-o", str(tmp_path / "o" / "d.yaml")]) == 1
    assert capsys.readouterr().err == (
        "fmuloop: error: s.ssp: SystemStructure.ssd: give --step: SSP does not fix the "
        "communication step and the components' FMUs have different default steps (a: 0.01 "
        "s, b: 0.02 s)\n")
    ssp = k.zip_ssp(tmp_path / "t.ssp", ssd, {"lag": with_step("l3", None),
                                               "lag2": with_step("l4", None)})
    assert main(["ssp", "import", str(ssp), "-o", str(tmp_path / "o" / "d.yaml")]) == 1
    assert capsys.readouterr().err == (
        "fmuloop: error: t.ssp: SystemStructure.ssd: give --step: SSP does not fix the "
        "communication step, the file has no step annotation (osp:FixedStepAlgorithm, "
        "oms:FixedStepMaster) and no component's FMU has a default step\n")
    assert not (tmp_path / "o").exists()


def test_model_exchange_implementation_is_an_me_block(ssp_fmus, ssp_kit, tmp_path):
    k = ssp_kit
    ssd = k.ssd(k.system("root", k.component(
        "a", "lag", k.connectors(("x", "output")) + k.inline(("u", 1.0)),
        extra=' implementation="ModelExchange"'), annotations=k.oms_step(0.01)))
    ssp = k.zip_ssp(tmp_path / "me.ssp", ssd, {"lag": ssp_fmus["lag"]})
    diagram = tmp_path / "me.yaml"
    assert main(["ssp", "import", str(ssp), "-o", str(diagram)]) == 0
    b = yaml.safe_load(diagram.read_text())["blocks"]["a"]
    assert b["kind"] == "me" and "params" not in b
    sig = run(diagram, tmp_path / "run")
    # x' = (u - x) / 0.5 integrated by the diagram's RK4 at 0.01 s: the closed form to 1e-9
    np.testing.assert_allclose(sig["a.x"], 1 - np.exp(-sig["t"] / 0.5), atol=1e-9)


def test_an_unpacked_ssp_imports_from_its_ssd_or_its_folder(ssp_fmus, ssp_kit, tmp_path):
    import zipfile
    ssp = ssp_kit.pack(tmp_path / "nested.ssp", ssp_kit.case_nested(), ssp_fmus)
    folder = tmp_path / "unpacked"
    with zipfile.ZipFile(ssp) as zf:
        zf.extractall(folder)
    bodies = []
    for i, source in enumerate((ssp, folder / "SystemStructure.ssd", folder)):
        diagram = tmp_path / f"o{i}" / "d.yaml"
        assert main(["ssp", "import", str(source), "-o", str(diagram)]) == 0
        d = yaml.safe_load(diagram.read_text())
        del d["description"]
        bodies.append(d)
    assert bodies[0] == bodies[1] == bodies[2]
    assert sorted(p.name for p in (tmp_path / "o2").iterdir()) == ["add2.fmu", "d.yaml",
                                                                   "lag.fmu"]


def test_no_validate_imports_an_fmu_that_breaks_fmpys_rules(exporter_fmus, ssp_kit, tmp_path,
                                                            capsys):
    """Simulink FMI Kit's continuous Enumeration input and Hopsan's undefined unit (the FMU
    branch's ``fmikit_enum``): refused with the override named, then imported with
    ``--no-validate``, its block ``validate: false``, and run."""
    k = ssp_kit
    ssd = k.ssd(k.system("root", k.component(
        "kit", "fmikit_enum", k.connectors(("y", "output")) + k.inline(("u", 2.0))),
        annotations=k.oms_step(0.1)))
    ssp = k.zip_ssp(tmp_path / "kit.ssp", ssd, {"fmikit_enum": exporter_fmus["fmikit_enum"]})
    diagram = tmp_path / "kit.yaml"
    rc, err = do_import(ssp, diagram, capsys=capsys)
    assert rc == 1 and err.count("\n") == 1 and not diagram.exists()
    assert err.startswith("fmuloop: error: kit.ssp: SystemStructure.ssd line 2: component "
                          "'kit' (source 'resources/fmikit_enum.fmu'): FMU 'kit': "
                          "fmikit_enum.fmu: modelDescription.xml breaks ")
    assert err.endswith("`fmuloop ssp import --no-validate`) to use it anyway\n")
    rc, err = do_import(ssp, diagram, "--no-validate", capsys=capsys)
    assert rc == 0
    assert err.startswith("fmuloop: note: fmikit_enum.fmu: modelDescription.xml breaks ") \
        and "its blocks get validate: false (--no-validate): " in err
    b = yaml.safe_load(diagram.read_text())["blocks"]["kit"]
    assert b["validate"] is False
    sig = run(diagram, tmp_path / "run")
    capsys.readouterr()
    assert np.all(sig["kit.y"] == 6.0)                  # y = gain u = 3 * 2 (fmikit_enum.c)


def test_a_system_with_thousands_of_parameter_values_imports_and_runs(fmu_kits, ssp_kit, tmp_path,
                                                                       capsys):
    """A parameter set of 6000 values (a Modelica FMU's parameters, as a parameter database
    exports them) becomes 6000 start values that the diagram loader takes (it refused more than
    10000 YAML values); the run equals fmpy's simulate_fmu given the same start values."""
    from fmpy import simulate_fmu
    K = ssp_kit
    fmu = fmu_kits.typed.build_test_fmu(fmu_kits.exporter.dymola_sized(fmu_kits.typed.COUNTER),
                                        "2.0", tmp_path)
    params = [(f"c.body{i // 10}.p[{i % 10 + 1}]", 1.0 + i) for i in range(6000)]
    root = K.system("root", K.component("c", "counter_big", K.connectors(("x", "output"))),
                    body=K.binding("resources/all.ssv"))
    ssp = K.zip_ssp(tmp_path / "big.ssp", K.ssd(root), {"counter_big": fmu},
                    {"resources/all.ssv": K.ssv_file(*params, ("c.x0", 0.25))})
    diagram = tmp_path / "imp" / "big.yaml"
    assert do_import(ssp, diagram, "--step", "0.001", capsys=capsys) == (0, "")
    start = yaml.safe_load(diagram.read_text())["blocks"]["c"]["start"]
    assert len(start) == 6001 and start["body599.p[10]"] == 6000.0 and start["x0"] == 0.25
    sig = run(diagram, tmp_path / "run")
    ref = simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=0.5, output_interval=0.001,
                       start_values={n.removeprefix("c."): v for n, v in params} | {"x0": 0.25},
                       output=["x"])
    n = min(len(ref), len(sig["t"]))
    assert n >= 400 and np.max(np.abs(ref["x"][:n] - sig["c.x"][:n])) <= 1e-12
