"""Every SSP/OSP import case of the tests, run against the references that read it: the table
of the note (issue 21): what each case checks and the largest difference from its reference.

    python studies/ssp_cases.py                # builds the test FMUs with gcc (a few seconds)
    python studies/ssp_cases.py --work /tmp/ssp_cases

References, where they read the case: fmpy's ``simulate_ssp`` (co-simulation at one step;
it ignores the SSD's parameter bindings, so they are handed to it as its ``parameter_set``,
and LinearTransformations and units, so it does not reference those cases), libcosim
through ``libcosimpy`` (``pip install libcosimpy``; not a dependency of fmuloop: without it
the libcosim column says so; it reads flat SSDs with component-level bindings,
LinearTransformation and the OSP annotations, and OspSystemStructure.xml), and otherwise the
exact relation the connection states between the logged signals (each input reads its
source one communication step earlier). Differences are relative to max(1, max |reference|).

fmpy labels the values after the step [t_k, t_k+1] with t_k, fmuloop and libcosim with
t_k+1; fmpy feeds every input 0.0 before its first step, fmuloop and libcosim the outputs at
the start time (the cases compared with fmpy start from zero outputs).
"""
from __future__ import annotations

import argparse
import importlib.util
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _module(name: str):
    spec = importlib.util.spec_from_file_location(f"ssp_case_{name}",
                                                  ROOT / "tests" / "fmus" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def fmus(work: Path) -> dict:
    from fmuloop.fmus.build import build

    k, typed = _module("ssp_systems"), _module("typed_fmus")
    out = k.build_ssp_fmus(work / "fmus", typed.build_test_fmu)
    out["two_link_robot"] = build("two_link_robot", work / "fmus", fmi_version="2")[0]
    return out


def fmuloop_run(source: Path, work: Path, *args) -> dict:
    """Import ``source`` and run it; {column: values} of the logged signals."""
    from fmuloop.runner.app.cli import main

    diagram = work / "diagram" / "d.yaml"
    assert main(["ssp", "import", str(source), "-o", str(diagram), *args]) == 0
    out = work / "run"
    assert main(["run", str(diagram), "--out", str(out), "--no-plots", "--no-progress", "--set",
                 "simulation.format=npz"]) == 0
    with np.load(out / "signals.npz") as z:
        return {c: z[c][:, 0] if z[c].ndim == 2 else z[c] for c in z.files}


def rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


def vs_fmpy(ssp: Path, sig: dict, stop: float, step: float, params: dict, pairs: dict) -> float:
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet

    ref = simulate_ssp(str(ssp), stop_time=stop, step_size=step, parameter_set=ParameterSet(
        parameters=[Parameter(name=n, type="Real", value=v) for n, v in params.items()]))
    n = min(len(ref), len(sig["t"]) - 1)
    return max(rel(sig[b][1:n + 1], ref[a][:n]) for a, b in pairs.items())


def vs_libcosim(path: Path, sig: dict, stop: float, pairs: dict, osp: bool = False,
                step: float | None = None):
    """Largest difference from libcosim over ``{(slave, variable): column}``, or why none;
    in a child process (a libcosim that crashes takes only that with it). ``step``: the
    step libcosim needs for an SSD without an osp:FixedStepAlgorithm (without one it
    crashes)."""
    import multiprocessing
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        try:
            return pool.apply(_libcosim, (path, sig, stop, pairs, osp, step))
        except Exception as err:        # noqa: BLE001 - reported in the table
            return f"libcosim failed: {type(err).__name__}: {err}"


def _libcosim(path: Path, sig: dict, stop: float, pairs: dict, osp: bool, step):
    try:
        from libcosimpy.CosimEnums import CosimVariableType
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimObserver import CosimObserver
    except ImportError:
        return "libcosimpy not installed"
    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_osp_config_file(str(path)) if osp else \
        CosimExecution.from_ssp_file(str(path), None if step is None else int(round(step * 1e9)))
    slaves = {i.name.decode(): i.index for i in ex.slave_infos()}
    obs = CosimObserver.create_time_series()
    ex.add_observer(obs)
    refs = {}
    for (slave, var), _ in pairs.items():
        v = next(v for v in ex.slave_variables(slaves[slave]) if v.name.decode() == var)
        refs[(slave, var)] = v.reference
        obs.start_time_series(slaves[slave], v.reference, CosimVariableType.REAL)
    assert ex.simulate_until(int(round(stop * 1e9)))
    worst = 0.0
    for key, col in pairs.items():
        times, _, values = obs.time_series_real_samples(slaves[key[0]], refs[key], 0,
                                                        len(sig["t"]))
        # a slave stepping every m base steps is sampled at its own steps only
        t = np.array(times) * 1e-9
        rows = np.searchsorted(sig["t"], t - 1e-12)
        keep = rows < len(sig["t"])
        np.testing.assert_allclose(sig["t"][rows[keep]], t[keep], atol=1e-12)
        worst = max(worst, rel(sig[col][rows[keep]], np.array(values)[keep]))
    return worst


def cases(work: Path, fm: dict):
    """(case, what it checks, reference, largest difference) for every case."""
    k = _module("ssp_systems")
    n = iter(range(100))

    def fresh():
        w = work / f"case{next(n)}"
        w.mkdir()
        return w

    w = fresh()
    ssp = k.pack(w / "nested.ssp", k.case_nested(), fm)
    sig = fmuloop_run(ssp, w)
    yield ("nested", "a subsystem flattened through its connectors; the root's .ssv wins "
           "over the component's (k1 = -200)", "fmpy simulate_ssp",
           vs_fmpy(ssp, sig, 1.0, 0.01, {"src.u": 1.0, "src.k": 2.0, "sub.add.k1": -200.0,
                                          "sub.add.k2": 20.0},
                   {"src.x": "src.x", "sub.filt.x": "sub__filt.x", "sub.add.y": "sub__add.y"}))
    yield ("nested (k1)", "the value that reached the FMU", "-200 (OMSimulator's expected)",
           rel(sig["sub__add.k1_out"], -200.0))
    w = fresh()
    ssp = k.pack(w / "demo.ssp", k.case_osp_demo(lt_on=True), fm)
    sig = fmuloop_run(ssp, w)
    pairs = {("src", "x"): "src.x", ("dst", "y"): "dst.y", ("slow", "x"): "slow.x"}
    yield ("osp demo", "osp:FixedStepAlgorithm base step 1e-4 (FMUs' default 1e-3), "
           "StepSizeHint 3.1e-4 -> 3 base steps, a LinearTransformation", "libcosim",
           vs_libcosim(ssp, sig, 2e-3, pairs))
    w = fresh()
    ssp = k.pack(w / "demo.ssp", k.case_osp_demo(), fm)
    sig = fmuloop_run(ssp, w)
    yield ("osp demo", "the components without a step hint at the base step",
           "fmpy simulate_ssp", vs_fmpy(ssp, sig, 2e-3, 1e-4, {"src.u": 1.0, "src.tau": 1e-3},
                                        {"src.x": "src.x", "dst.x": "dst.x"}))
    w = fresh()
    ssp = k.pack(w / "t.ssp", k.case_transforms(), fm)
    sig = fmuloop_run(ssp, w)
    x = sig["src.x"]
    yield ("transforms", "LinearTransformation, unit conversion degC -> K, both composed, "
           "suppressUnitConversion, degC -> degF (a subsystem connector) -> K",
           "y(t_k+1) = factor x(t_k) + offset",
           max(rel(sig[c][1:], f * x[:-1] + o) for c, (f, o) in k.TRANSFORMS.items()))
    w = fresh()
    ssp = k.pack(w / "m.ssp", k.case_mapping(), fm)
    sig = fmuloop_run(ssp, w)
    yield ("mapping", ".ssm with a LinearTransformation (k = 4 v + 5), a parameter in degC "
           "for a K variable, an inline mapping", "k = 13, x0 = 293.15 K, k = 3.5",
           max(rel(sig["a.k_out"], 13.0), rel(sig["a.x"][0], 293.15), rel(sig["c.k_out"], 3.5)))
    w = fresh()
    ssp = k.pack(w / "one.ssp", k.case_one_component(), fm)
    sig = fmuloop_run(ssp, w)
    yield ("one component", "unconnected outputs logged, a bound input", "libcosim",
           vs_libcosim(ssp, sig, 1.0, {("only", "x"): "only.x", ("only", "y"): "only.y"},
                       step=0.05))
    w = fresh()
    ssp = k.pack(w / "top.ssp", k.case_root_inputs(), fm)
    sig = fmuloop_run(ssp, w)
    yield ("root inputs", "a bound root input (-20), an unbound one (0.0), a system parameter "
           "connector reaching an FMU parameter (7.5)", "the bound values",
           max(rel(sig["a.y"], -20.0), rel(sig["b.y"], 0.0), rel(sig["sub__c.k_out"], 7.5)))
    w = fresh()
    ssp = k.pack(w / "robots.ssp", k.case_robots(), fm)
    sig = fmuloop_run(ssp, w, "--step", "1e-3")
    yield ("robots", "the bundled robot FMU twice in a loop, a root .ssv", "fmpy simulate_ssp",
           vs_fmpy(ssp, sig, 2.0, 1e-3, {"robot_a.dq1_0": 2.0},
                   {"robot_a.q1": "robot_a.q1", "robot_b.q1": "robot_b.q1"}))
    w = fresh()
    folder = k.osp_folder(w / "osp", fm)
    sig = fmuloop_run(folder / "OspSystemStructure.xml", w)
    pairs = {(s, v): f"{s}.{v}" for s, v in (("src", "x"), ("a", "x"), ("a", "y"), ("b", "x"),
                                               ("add", "y"), ("c", "y"), ("d", "x"))}
    yield ("OspSystemStructure", "BaseStepSize 1e-4, a simulator at 2e-4, InitialValues, "
           "LinearTransformation, Sum, VectorSum, variable groups", "libcosim",
           vs_libcosim(folder / "OspSystemStructure.xml", sig, 2e-3, pairs, osp=True))
    w = fresh()
    folder = k.osp_multirate(w / "osp", fm)
    sig = fmuloop_run(folder / "OspSystemStructure.xml", w)
    xml = folder / "OspSystemStructure.xml"
    yield ("multi-rate", "src -> b (2 base steps) -> c (3 base steps)", "libcosim, src and b",
           vs_libcosim(xml, sig, 2e-3, {("src", "x"): "src.x", ("b", "x"): "b.x"}, osp=True))
    yield ("multi-rate", "c reads b at its own hits (libcosim: at common multiples, 6 base "
           "steps, only)", "libcosim, c", vs_libcosim(xml, sig, 2e-3, {("c", "x"): "c.x"},
                                                      osp=True))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--work", help="folder for the FMUs, systems and runs (default: a "
                                  "temporary one, removed)")
    a = p.parse_args(argv)
    work = Path(a.work) if a.work else Path(tempfile.mkdtemp(prefix="ssp_cases_"))
    if work.exists() and a.work:
        shutil.rmtree(work)
    work.mkdir(parents=True, exist_ok=True)
    try:
        fm = fmus(work)
        rows = list(cases(work, fm))
    finally:
        if not a.work:
            shutil.rmtree(work, ignore_errors=True)
    print("| case | what it checks | reference | largest difference |")
    print("| --- | --- | --- | --- |")
    for case, what, ref, diff in rows:
        d = f"{diff:.1e}" if isinstance(diff, float) else diff
        print(f"| {case} | {what} | {ref} | {d} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
