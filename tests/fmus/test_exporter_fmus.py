"""FMUs as other tools export them (``exporter_fmus.py``, built from C in the session), each run
by ``fmuloop run`` in the kinds it offers and compared with fmpy's ``simulate_fmu`` at the same
step and start values: ME with Euler on both sides (fmpy's ``solver="Euler"``), CS with the
same communication step. Agreement 1e-12, discrete values exact.

The note's table (``-s`` prints one ``CASE`` line per case with the largest difference)."""
from __future__ import annotations

import math
import sys

import numpy as np
import pytest
import yaml

from fmuloop.runner.app.cli import main

STEP = 1e-3


def run_cli(tmp_path, text: str, capsys, name: str = "d", out=None, cmd: str = "run"):
    """``fmuloop run`` (or ``validate``) in process; returns (exit code, stdout, stderr, out)."""
    f = tmp_path / f"{name}.yaml"
    f.write_text(text, encoding="utf-8")
    out = out or tmp_path / f"out_{name}"
    args = [cmd, str(f)] + (["--out", str(out), "--no-plots", "--no-progress"] if cmd == "run"
                            else [])
    code = main(args)
    cap = capsys.readouterr()
    return code, cap.out, cap.err, out


def signals(out) -> dict:
    with np.load(out / "signals.npz") as z:
        return {k: z[k] for k in z.files}


def fmpy_run(path, kind, stop, output, start=None, **kw):
    """fmpy's simulate_fmu on the output grid of STEP; ME with Euler at STEP, or CVode for an
    FMU without states (fmpy's Euler calls getContinuousStates with nx = 0, its CVode not)."""
    from fmpy import read_model_description, simulate_fmu
    if kind == "me":
        nx = read_model_description(str(path), validate=False).numberOfContinuousStates
        kw.setdefault("solver", "Euler" if nx else "CVode")
        kw.setdefault("step_size", STEP)
    return simulate_fmu(str(path), fmi_type="ModelExchange" if kind == "me" else "CoSimulation",
                        stop_time=stop, output_interval=STEP, record_events=False,
                        output=output, start_values=start or {}, **kw)


def diagram(path, kind, *, outputs, start=None, extra="", stop=1.0, solver="euler",
            inputs="", block_extra="", step=STEP) -> str:
    start_line = f"    start: {start}\n" if start else ""
    return f"""\
simulation: {{stop_time: {stop}, step: {step}, solver: {solver}, format: npz}}
blocks:
  f:
    type: fmu
    path: '{path}'
    kind: {kind}
    outputs: {outputs}
{start_line}{inputs}{block_extra}{extra}log: [f.y]
"""


def case(name: str, diff: float) -> None:
    """One line of the note's table (on the real stdout: the tests capture theirs)."""
    sys.__stdout__.write(f"CASE {name}: max |fmuloop - fmpy| = {diff:.3g}\n")


def compare(ref, names, got, what: str, tol: float = 1e-12) -> float:
    """Largest difference of fmuloop's columns ``got`` (N, k) from fmpy's ``names``."""
    n = min(len(ref), got.shape[0])
    assert n >= 10, (len(ref), got.shape)
    diff = max(float(np.max(np.abs(ref[c][:n] - got[:n, i]))) for i, c in enumerate(names))
    assert diff <= tol, (what, diff)
    case(what, diff)
    return diff


# ---------------------------------------------------------------- 20-sim: reset in setup
@pytest.mark.parametrize("kind", ["me", "cs"])
def test_start_value_set_after_setup_experiment_reaches_a_20sim_like_fmu(exporter_fmus,
                                                                       tmp_path, capsys, kind):
    """The FMU resets its parameters in fmi2SetupExperiment: `start: {mt0_init: 69}` reaches
    its output only when start values come after setupExperiment (as in fmpy)."""
    path = exporter_fmus["crane_20sim"]
    code, _, err, out = run_cli(tmp_path, diagram(path, kind, outputs="{y: [mt0, x]}",
                                                  start="{mt0_init: 69}"), capsys)
    assert code == 0, err
    y = signals(out)["f.y"]
    assert np.all(y[:, 0] == 69.0)                        # not the model's 1.0
    ref = fmpy_run(path, kind, 1.0, ["mt0", "x"], {"mt0_init": 69.0})
    assert np.all(ref["mt0"] == 69.0)
    compare(ref, ["mt0", "x"], y, f"crane_20sim {kind} (start after setupExperiment)")
    assert y[-1, 1] == pytest.approx(69 * (1 - math.exp(-2.0)), rel=2e-3)   # Euler at 1 ms


# ---------------------------------------------------------------- thousands of parameters
def test_the_info_block_of_an_fmu_with_thousands_of_parameters_loads_and_runs(fmu_kits, tmp_path,
                                                                            capsys):
    """A Modelica-sized FMU (6000 parameters): the block lists the first start values and says
    how many more there are (all are in the listing), so it stays within what a diagram file
    may hold; pasted as it is it validates and runs, equal to fmpy."""
    from fmuloop.fmus.info import MAX_LISTED_STARTS, describe
    spec = fmu_kits.exporter.dymola_sized(fmu_kits.typed.COUNTER)
    path = fmu_kits.typed.build_test_fmu(spec, "2.0", tmp_path)
    text = describe(path)
    assert "body599.p[10] : Real = 2999.5" in text                     # the listing has all
    block = text.split("drive the FMU):\n", 1)[1]
    body = yaml.safe_load(block)["counter_big"]
    assert len(body["start"]) == MAX_LISTED_STARTS
    assert f"# ({6003 - MAX_LISTED_STARTS} more parameters, listed above, keep" in block
    code, _, err, out = run_cli(tmp_path, "simulation: {stop_time: 0.35, step: 1.0e-3, solver: "
                                "euler, format: npz}\nblocks:\n" + block + "log: [counter_big.y]\n",
                                capsys)
    assert code == 0, err
    ref = fmpy_run(path, "me", 0.35, ["count", "x"])
    compare(ref, ["count", "x"], signals(out)["counter_big.y"], "counter_big me (6000 parameters)")


# ---------------------------------------------------------------- names YAML must quote
@pytest.mark.parametrize("kind", ["me", "cs"])
@pytest.mark.parametrize("stem", ["names", "names_fmi3"])
def test_names_with_brackets_dots_quotes_spaces_run_from_the_info_block(exporter_fmus, tmp_path,
                                                                        capsys, stem, kind):
    """The block `fmu info` prints, pasted as it is (inputs uncommented and wired), runs and
    equals fmpy: names p_Crane.e[1], a.b'c, u[1], x y, der(x y), yes, 1e3, #n, ü."""
    from fmuloop.fmus.info import describe
    path = exporter_fmus[stem]
    block = describe(path).split("drive the FMU):\n", 1)[1]
    block = block.replace("    # inputs:\n    #   u:", "    inputs:\n      u:")
    block = block.replace("    kind: me\n", f"    kind: {kind}\n")
    text = (f"simulation: {{stop_time: 1, step: {STEP}, solver: euler, format: npz}}\n"
            "blocks:\n  src: {type: constant, params: {value: 1.5}}\n" + block
            + f"connections:\n  - src.y -> {stem}.u\nlog: [{stem}.y]\n")
    code, _, err, out = run_cli(tmp_path, text, capsys)
    assert code == 0, err
    y = signals(out)[f"{stem}.y"]
    cols = ["x y", "yes", "1e3", "#n", "ü"]
    ref = fmpy_run(path, kind, 1.0, cols, {"u[1]": 1.5})
    assert np.all(y[:, 2] == 2.0) and np.all(y[:, 3] == 1.5) and np.all(y[:, 4] == 0.5)
    compare(ref, cols, y, f"{stem} {kind} (names)")


# ---------------------------------------------------------------- ME without states
@pytest.mark.parametrize("kind", ["me", "cs"])
@pytest.mark.parametrize("stem", ["stair", "stair_fmi3"])
def test_model_exchange_without_states_never_calls_the_state_functions(exporter_fmus, tmp_path,
                                                                      capsys, stem, kind):
    """nx = 0: the FMU refuses get/setContinuousStates, the derivatives and the nominals; the
    run works, never asks for event indicators either, and the stair equals fmpy's exactly."""
    path = exporter_fmus[stem]
    code, _, err, out = run_cli(tmp_path, diagram(path, kind, outputs="{y: [counter, "
                                                  "indicator_calls]}"), capsys)
    assert code == 0, err
    y = signals(out)["f.y"]
    t = np.arange(len(y)) * STEP
    np.testing.assert_array_equal(y[:, 0], 1 + np.floor(np.round(t / 0.1, 9)))
    assert np.all(y[:, 1] == 0)                    # fmuloop: no getEventIndicators(nz = 0)
    ref = fmpy_run(path, kind, 1.0, ["counter", "indicator_calls"])
    compare(ref, ["counter"], y[:, :1], f"{stem} {kind} (nx = 0)", tol=0.0)


def test_the_strict_stair_refuses_state_calls(exporter_fmus):
    """The test FMU really refuses: a state call with nx = 0 is an error it logs."""
    from fmuloop.errors import FMUError
    from fmuloop.fmus.factory import open_fmu
    with open_fmu(exporter_fmus["stair_fmi3"], kind="me", name="s") as fmu:
        fmu.initialize()
        with pytest.raises(FMUError, match=r"fmi3GetContinuousStates returned error.*nx = 0"):
            fmu._check("fmi3GetContinuousStates", fmu._f_getx(fmu.c, fmu._cx, fmu._cnx))


# ---------------------------------------------------------------- validation rules broken
FMIKIT = """\
simulation: {{stop_time: 1, step: 1.0e-3, solver: euler, format: npz}}
blocks:
  m: {{type: constant, params: {{value: 2}}}}
  u: {{type: constant, params: {{value: 1.5}}}}
  f:
    type: fmu
    path: '{path}'
    kind: {kind}
{validate}    inputs: {{mode: mode, u: u}}
    outputs: {{y: [q, y]}}
connections: [m.y -> f.mode, u.y -> f.u]
log: [f.y]
"""


@pytest.mark.parametrize("kind", ["me", "cs"])
def test_a_model_description_that_breaks_fmpys_rules_runs_with_validate_false(exporter_fmus,
                                                                             tmp_path, capsys,
                                                                             kind):
    """Simulink FMI Kit's continuous Enumeration input and Hopsan's undefined unit: refused
    with the problems and the override; `validate: false` runs it with one warning."""
    path = exporter_fmus["fmikit_enum"]
    code, _, err, _ = run_cli(tmp_path, FMIKIT.format(path=path, kind=kind, validate=""), capsys,
                              name="strict")
    assert code == 1 and "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "strict.yaml:" in lines[0] and "breaks 2 rule(s) that fmpy checks" in lines[0]
    assert '"mode"' in lines[0] and 'unit "m3/s"' in lines[0]
    assert "set `validate: false` on the fmu block" in lines[0]
    code, _, err, out = run_cli(tmp_path, FMIKIT.format(path=path, kind=kind,
                                                        validate="    validate: false\n"),
                                capsys, name="lenient")
    assert code == 0, err
    warn = [ln for ln in err.splitlines() if "warning" in ln]
    assert len(warn) == 1 and "lenient.yaml:" in warn[0] and "used anyway" in warn[0]
    assert '"mode"' in warn[0] and 'unit "m3/s"' in warn[0]
    y = signals(out)["f.y"]
    assert np.all(y[:, 0] == 3.0) and np.all(y[:, 1] == 4.5)     # q = mode u, y = gain u
    ref = fmpy_run(path, kind, 1.0, ["q", "y"], {"mode": 2, "u": 1.5}, validate=False)
    compare(ref, ["q", "y"], y, f"fmikit_enum {kind} (validate: false)")


def test_fmu_info_no_validate_lists_the_problems(exporter_fmus, capsys):
    path = str(exporter_fmus["fmikit_enum"])
    assert main(["fmu", "info", path]) == 1
    err = capsys.readouterr().err
    assert "breaks 2 rule(s)" in err and "--no-validate" in err and "Traceback" not in err
    assert main(["fmu", "info", path, "--no-validate"]) == 0
    text = capsys.readouterr().out
    assert "validation  : fmikit_enum.fmu breaks 2 rule(s)" in text
    assert "    validate: false\n" in text


# ---------------------------------------------------------------- fixed communication step
FIXED = """\
simulation: {{stop_time: {stop}, step: 1.0e-3, solver: rk4, format: npz}}
blocks:
  u: {{type: constant, params: {{value: 2}}}}
  f:
    type: fmu
    path: '{path}'
    kind: cs
    step: {step}
    inputs: {{u: u}}
    outputs: {{y: x}}
connections: [u.y -> f.u]
log: [f.y]
"""


@pytest.mark.parametrize("stem", ["fixed_step", "fixed_step_fmi3"])
def test_a_fixed_step_slave_gets_one_step_size_and_a_run_that_would_vary_it_is_refused(
        exporter_fmus, tmp_path, capsys, stem):
    """canHandleVariableCommunicationStepSize="false" (the FMU errors on any other step):
    every doStep has the block's step; a run that does not end on a communication point
    (it would need a last short step) is refused at the line of the block."""
    path = exporter_fmus[stem]
    code, _, err, out = run_cli(tmp_path, FIXED.format(path=path, stop=1.0, step=2e-3), capsys)
    assert code == 0, err
    y = signals(out)["f.y"][:, 0]
    ref = simulate_cs(path, 1.0, 2e-3, {"u": 2.0})
    got = y[::2]                                   # the block's communication points
    n = min(len(ref), len(got))
    assert n == 501
    diff = float(np.max(np.abs(ref["x"][:n] - got[:n])))
    assert diff <= 1e-12
    case(f"{stem} cs (fixed step 2 ms)", diff)
    code, _, err, _ = run_cli(tmp_path, FIXED.format(path=path, stop=0.999, step=2e-3), capsys,
                              name="short")
    assert code == 1 and "Traceback" not in err
    assert "short.yaml:" in err and "canHandleVariableCommunicationStepSize" in err
    assert "last step of 0.001 s" in err and "stop_time 0.998 or 1" in err


def simulate_cs(path, stop, step, start):
    from fmpy import simulate_fmu
    return simulate_fmu(str(path), fmi_type="CoSimulation", stop_time=stop, output_interval=step,
                        output=["x"], start_values=start)


def test_a_variable_step_slave_is_never_stepped_past_the_stop_time(exporter_fmus, tmp_path,
                                                                  capsys):
    """The stop time handed to the FMU is the run's, and no doStep ends past it: a run of
    0.999 s with a 2 ms step holds the outputs of the last communication point (0.998 s)."""
    path = exporter_fmus["tolerance"]
    text = diagram(path, "cs", outputs="{y: [tol_seen, stop_seen]}", stop=0.999,
                   block_extra="    step: 2.0e-3\n")
    code, _, err, out = run_cli(tmp_path, text, capsys)
    assert code == 0, err
    assert np.all(signals(out)["f.y"][:, 1] == 0.999)


# ---------------------------------------------------------------- default experiment tolerance
@pytest.mark.parametrize("kind", ["me", "cs"])
@pytest.mark.parametrize("stem", ["tolerance", "tolerance_fmi3"])
def test_the_default_experiment_tolerance_and_the_stop_time_reach_the_fmu(exporter_fmus,
                                                                         tmp_path, capsys, stem,
                                                                         kind):
    path = exporter_fmus[stem]
    code, _, err, out = run_cli(tmp_path, diagram(path, kind, outputs="{y: [tol_seen, stop_seen]}",
                                                  stop=0.5), capsys)
    assert code == 0, err
    y = signals(out)["f.y"]
    assert np.all(y[:, 0] == 1e-7) and np.all(y[:, 1] == 0.5)
    ref = fmpy_run(path, kind, 0.5, ["tol_seen", "stop_seen"])
    if kind == "cs":        # fmpy hands the tolerance to co-simulation only
        compare(ref, ["tol_seen", "stop_seen"], y, f"{stem} {kind} (tolerance, stop time)", 0)
    else:
        assert np.all(ref["tol_seen"] == -1.0) and np.all(ref["stop_seen"] == 0.5)
        case(f"{stem} me (tolerance: fmpy passes none to ME, -1; fmuloop 1e-7)",
             float(np.max(np.abs(ref["stop_seen"] - y[:len(ref), 1]))))
    code, _, err, out = run_cli(tmp_path, diagram(path, kind, outputs="{y: [tol_seen, stop_seen]}",
                                                  stop=0.5, block_extra="    tolerance: 1.0e-9\n"),
                                capsys, name="own")
    assert code == 0, err
    assert np.all(signals(out)["f.y"][:, 0] == 1e-9)


def test_tolerance_key_is_checked(exporter_fmus, tmp_path, capsys):
    text = diagram(exporter_fmus["tolerance"], "cs", outputs="{y: tol_seen}",
                   block_extra="    tolerance: 2\n")
    code, _, err, _ = run_cli(tmp_path, text, capsys)
    assert code == 1 and "d.yaml:8: block 'f' parameter 'tolerance': must be a relative" in err


@pytest.mark.parametrize("written", ["0", "-1", "NaN"])
def test_a_default_experiment_tolerance_that_is_no_tolerance_is_not_handed_on(
        fmu_kits, tmp_path, capsys, written):
    """Exporters write tolerance="0" or "-1" for "none" (and NaN reaches CVODE as NaN): the
    FMU gets toleranceDefined = false, with one warning naming the value and the override
    (fmpy hands such a value to a co-simulation FMU as it is)."""
    spec = {**fmu_kits.exporter.TOLERANCE, "name": "tolerance_none",
            "experiment": {"tolerance": written}}
    path = fmu_kits.typed.build_test_fmu(spec, "2.0", tmp_path)
    code, _, err, out = run_cli(tmp_path, diagram(path, "cs", outputs="{y: [tol_seen]}",
                                                  stop=0.1), capsys)
    assert code == 0, err
    assert np.all(signals(out)["f.y"][:, 0] == -1.0)            # toleranceDefined false
    warn = [ln for ln in err.splitlines() if "warning" in ln]
    assert len(warn) == 1 and f"DefaultExperiment tolerance {written} is not a relative " \
        "tolerance in (0, 1): none is handed to the FMU" in warn[0], err
