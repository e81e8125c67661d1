"""FMUs beyond Real ports, built from C in the session (``typed_fmus.py``), each run through
``fmuloop run`` (kinds me and cs, FMI 2.0 and 3.0) and compared with fmpy's own
``simulate_fmu`` on the same FMU: an integer counter driven by time events that asks to stop,
a feedthrough of every type, an FMU reading its resources/ folder, FMI 3 arrays of non-Float64
types; typed inputs refusing bad values; FMI 3 features refused at load."""
from __future__ import annotations

import json
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from fmuloop.errors import FMUError, ParameterError
from fmuloop.fmus.factory import open_fmu
from fmuloop.fmus.block import FMUBlock
from fmuloop.runner.app.cli import main

STEP = 1e-3


def run_cli(tmp_path, text: str, name: str = "d", capsys=None):
    """``fmuloop run`` (in process) on ``text``; returns (exit code, stdout, stderr, out dir)."""
    f = tmp_path / f"{name}.yaml"
    f.write_text(text)
    out = tmp_path / f"out_{name}"
    code = main(["run", str(f), "--out", str(out), "--no-plots", "--no-progress"])
    cap = capsys.readouterr() if capsys is not None else None
    return code, cap.out if cap else "", cap.err if cap else "", out


def signals(out):
    with np.load(out / "signals.npz") as z:
        return {k: z[k] for k in z.files}


def fmpy_run(path, kind, stop, output, inputs=None, start=None, **kw):
    from fmpy import read_model_description, simulate_fmu
    if kind == "me" and not read_model_description(str(path)).numberOfContinuousStates:
        kw.pop("step_size", None)     # fmpy's Euler calls getContinuousStates with nx = 0,
        kw["solver"] = "CVode"        # which these FMUs refuse; its CVode does not
    return simulate_fmu(str(path), fmi_type="ModelExchange" if kind == "me" else "CoSimulation",
                        stop_time=stop, output_interval=STEP, record_events=False,
                        input=inputs, output=output, start_values=start or {}, **kw)


def step_table(columns: dict, t_switch: float, stop: float, dtypes: dict, continuous=None):
    """fmpy input: the columns (before, after) switch at ``t_switch`` (an event: two rows at
    t_switch); ``continuous`` {name: f(t)} sampled on the output grid."""
    t = np.round(np.arange(0, stop + STEP / 2, STEP), 12)
    rows_t = np.concatenate([t[t <= t_switch], [t_switch], t[t > t_switch]])
    after = np.arange(rows_t.size) > np.searchsorted(t, t_switch)
    dtype = [("time", np.float64)] + [(k, dtypes[k]) for k in [*columns, *(continuous or {})]]
    sig = np.zeros(rows_t.size, dtype=dtype)
    sig["time"] = rows_t
    for k, (b, a) in columns.items():
        sig[k] = np.where(after.reshape(-1, *[1] * np.ndim(a)), a, b)
    for k, f in (continuous or {}).items():
        sig[k] = f(rows_t)
    return sig


# ---------------------------------------------------------------- counter + termination
COUNTER = """\
simulation: {{stop_time: 1, step: 1.0e-3, solver: rk4, format: npz}}
blocks:
  cnt: {{type: fmu, path: {path}, kind: {kind}, outputs: {{count: count, x: x}}}}
log: [cnt.count, cnt.x]
"""


# fmpy's CVode callback fires once more after the FMU asked to stop (fmpy's own noise)
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
@pytest.mark.parametrize("kind", ["me", "cs"])
@pytest.mark.parametrize("stem", ["counter", "counter_fmi3"])
def test_counter_stops_the_run_where_it_asks_and_equals_fmpy(test_fmus, tmp_path, capsys,
                                                             stem, kind):
    path = test_fmus[stem]
    code, out, err, folder = run_cli(tmp_path, COUNTER.format(path=path, kind=kind),
                                     capsys=capsys)
    assert code == 0, err
    lines = [ln for ln in out.splitlines() if "terminated" in ln]
    assert lines == [f"fmuloop: terminated at t = 0.5 s at the request of block 'cnt': "
                     f"{'fmi2' if stem == 'counter' and kind == 'cs' else ''}"
                     f"{'fmi3' if stem != 'counter' and kind == 'cs' else ''}"
                     f"{'DoStep' if kind == 'cs' else ''}"
                     f"{'newDiscreteStates' if kind == 'me' and stem == 'counter' else ''}"
                     f"{'updateDiscreteStates' if kind == 'me' and stem != 'counter' else ''}"
                     " asked to terminate (count reached n_stop = 5)"], out
    run = json.loads((folder / "run.json").read_text())
    assert run["status"] == "terminated" and run["t_end"] == 0.5
    assert run["terminated"]["t"] == 0.5 and run["terminated"]["block"] == "cnt"
    s = signals(folder)
    t, count, x = s["t"], s["cnt.count"][:, 0], s["cnt.x"][:, 0]
    # complete up to the requested time: every grid point 0 .. 0.5, the last with count 5
    np.testing.assert_array_equal(t, np.arange(501) * STEP)
    assert count[-1] == 5 and x[-1] == pytest.approx(1.0, abs=1e-12)
    k = np.floor(np.round(t / 0.1, 9))          # the stair: count = k on [0.1 k, 0.1 (k+1))
    np.testing.assert_array_equal(count, k)
    ref = fmpy_run(path, kind, 1.0, ["count", "x"], relative_tolerance=1e-10)
    n = min(len(ref), len(t))   # fmpy ME stops before recording the terminating event
    assert len(ref) == (500 if kind == "me" else 501)
    np.testing.assert_array_equal(ref["time"][:n], t[:n])
    np.testing.assert_array_equal(ref["count"][:n], count[:n])       # discrete: exact
    dx = np.max(np.abs(ref["x"][:n] - x[:n]))
    # ME: fmpy's CVode (rtol 1e-10) vs RK4 (exact on the stair); CS: the same doStep, with
    # step sizes t_k+1 - t_k that differ from 1e-3 in the last bit
    assert dx <= (1e-9 if kind == "me" else 1e-14), dx
    print(f"counter {stem} {kind}: max |x - x_fmpy| = {dx:.2e}")


def test_counter_fmus_carry_other_platforms_binaries_and_extract_only_this_one(test_fmus):
    from fmpy import platform, platform_tuple
    from fmuloop.fmus.description import binary_platforms

    for stem, plat in (("counter", platform), ("counter_fmi3", platform_tuple)):
        assert len(binary_platforms(test_fmus[stem], "counter")) == 3
        with open_fmu(test_fmus[stem], kind="cs", name="c") as fmu:
            import os
            assert os.listdir(os.path.join(fmu.unzip_dir, "binaries")) == [plat]


# ---------------------------------------------------------------- feedthrough of every type
FT2 = {"c": ["r_in"], "d": ["i_in", "b_in", "e_in"]}
FT3 = {"c": ["f64_in", "f32_in"],
       "d": ["i8_in", "u8_in", "i16_in", "u16_in", "i32_in", "u32_in", "i64_in", "u64_in",
             "b_in", "e_in"]}
BEFORE = {"i_in": -7, "i8_in": -128, "u8_in": 0, "i16_in": -32768, "u16_in": 0,
          "i32_in": -2 ** 31, "u32_in": 0, "i64_in": -2 ** 53, "u64_in": 0, "b_in": 0, "e_in": 1}
AFTER = {"i_in": 2 ** 31 - 1, "i8_in": 127, "u8_in": 255, "i16_in": 32767, "u16_in": 65535,
         "i32_in": 2 ** 31 - 1, "u32_in": 2 ** 32 - 1, "i64_in": 2 ** 53, "u64_in": 2 ** 60,
         "b_in": 1, "e_in": 3}
CONT = {"r_in": lambda t: np.sin(3 * t), "f64_in": lambda t: np.sin(3 * t),
        "f32_in": lambda t: 0.1 * np.cos(t)}
DTYPES = {"r_in": np.float64, "f64_in": np.float64, "f32_in": np.float32, "i_in": np.int32,
          "i8_in": np.int8, "u8_in": np.uint8, "i16_in": np.int16, "u16_in": np.uint16,
          "i32_in": np.int32, "u32_in": np.uint32, "i64_in": np.int64, "u64_in": np.uint64,
          "b_in": np.bool_, "e_in": np.int32}


def feedthrough_diagram(path, kind, io, extra_out):
    d, c = io["d"], io["c"]
    expr = ", ".join(f'"{e}"' for e in ["sin(3*t)", "0.1*cos(t)"][:len(c)])
    outs = {"c": [v.replace("_in", "_out") for v in c], "d": [v.replace("_in", "_out") for v in d],
            "p": extra_out}
    # CS: outputs read after doStep as fmpy does (without direct feedthrough in the pass)
    ft = "\n    params: {direct_feedthrough: false}" if kind == "cs" else ""
    return f"""\
simulation: {{stop_time: 0.5, step: 1.0e-3, solver: rk4, format: npz}}
blocks:
  src: {{type: expression, params: {{expr: [{expr}]}}}}
  st:
    type: step
    params: {{time: 0.25, n: {len(d)}, before: {[BEFORE[v] for v in d]},
             after: {[AFTER[v] for v in d]}}}
  ft:
    type: fmu
    path: {path}
    kind: {kind}{ft}
    inputs: {json.dumps({"c": c, "d": d})}
    outputs: {json.dumps(outs)}
    start: {{label: hello{', blob: "01ff", big: 9007199254740993' if 'f32_in' in c else ''}}}
connections: [src.y -> ft.c, st.y -> ft.d]
log: [ft.c, ft.d, ft.p]
"""


@pytest.mark.parametrize("kind", ["me", "cs"])
@pytest.mark.parametrize("stem", ["feedthrough", "feedthrough_fmi3"])
def test_feedthrough_of_every_type_equals_fmpy(test_fmus, tmp_path, capsys, stem, kind):
    io = FT2 if stem == "feedthrough" else FT3
    extra = ["label_len"] + (["blob_len", "blob_sum", "big_out"] if io is FT3 else [])
    code, out, err, folder = run_cli(
        tmp_path, feedthrough_diagram(test_fmus[stem], kind, io, extra), capsys=capsys)
    assert code == 0, err
    s = signals(folder)
    ins = io["c"] + io["d"]
    sig = step_table({v: (BEFORE[v], AFTER[v]) for v in io["d"]}, 0.25, 0.5, DTYPES,
                     {v: CONT[v] for v in io["c"]})
    start = {"label": "hello", **({"blob": "01ff", "big": 2 ** 53 + 1}
                                  if io is FT3 else {})}
    outs = [v.replace("_in", "_out") for v in ins]
    ref = fmpy_run(test_fmus[stem], kind, 0.5, outs + extra, inputs=sig, start=start,
                   **({"solver": "Euler", "step_size": STEP} if kind == "me" else {}))
    assert len(ref) == len(s["t"]) == 501
    got = np.hstack([s["ft.c"], s["ft.d"]])
    nc = len(io["c"])
    for j, name in enumerate(outs):
        want = ref[name].astype(np.float64)
        if j < nc:   # continuous: fmpy interpolates its input table at t (last-bit rounding)
            err = np.max(np.abs(got[:, j] - want))
            print(f"feedthrough {stem} {kind} {name}: max |fmuloop - fmpy| = {err:.2e}")
            assert err <= (1e-15 if "f32" not in name else 1e-8), (name, err)
        else:        # discrete: exact, 64-bit values included
            np.testing.assert_array_equal(got[:, j], want, err_msg=name)
    # the values switch at the grid point 0.25 itself (ME: an input event there; CS: the
    # output after the doStep that started at 0.25 shows it, as in fmpy)
    k = 250 if kind == "me" else 251
    assert list(got[k - 1, len(io["c"]):]) == [float(BEFORE[v]) for v in io["d"]]
    assert list(got[k, len(io["c"]):]) == [float(AFTER[v]) for v in io["d"]]
    p = s["ft.p"][-1]
    assert p[0] == 5                                          # the String start value
    if io is FT3:
        assert list(p[1:3]) == [2, 256]                       # Binary "01ff": 2 bytes, 1 + 255
        # Int64 2^53 + 1 (exact in the FMU and in fmpy) reads as the nearest float64, 2^53
        assert int(ref["big_out"][-1]) == 2 ** 53 + 1 and p[3] == 2.0 ** 53


BAD = [("feedthrough", "i_in", "d", 1.5, "(Integer) cannot take the value 1.5: not a whole "
        "number"),
       ("feedthrough_fmi3", "u8_in", "u8", 300, "(UInt8) cannot take the value 300.0: outside "
        "the range [0, 255] of UInt8"),
       ("feedthrough", "e_in", "e", 7, "(Enumeration) cannot take the value 7.0: not an item of "
        "the enumeration (items: slow=1, medium=2, fast=3)"),
       ("feedthrough_fmi3", "e_in", "e", 7, "(Enumeration) cannot take the value 7.0: not an "
        "item of the enumeration (items: slow=1, medium=2, fast=3)")]


def bad_diagram(path, kind, var, port, value):
    before = 1 if var == "e_in" else 0
    return f"""\
simulation: {{stop_time: 1, step: 1.0e-3, solver: rk4}}
blocks:
  st: {{type: step, params: {{time: 0.3, before: {before}, after: {value}}}}}
  plant: {{type: fmu, path: {path}, kind: {kind}, inputs: {{{port}: {var}}},
          outputs: {{y: {var.replace('_in', '_out')}}}}}
connections: [st.y -> plant.{port}]
log: [plant.y]
"""


@pytest.mark.parametrize("kind", ["me", "cs"])
@pytest.mark.parametrize("stem,var,port,value,msg", BAD, ids=[b[1] + "-" + b[0] for b in BAD])
def test_a_bad_value_into_a_typed_input_stops_the_run_naming_it(test_fmus, tmp_path, capsys,
                                                               stem, var, port, value, msg, kind):
    code, _, err, out = run_cli(tmp_path, bad_diagram(test_fmus[stem], kind, var, port, value),
                                capsys=capsys)
    assert code == 1
    assert err.splitlines() == [f"fmuloop: error: FMU 'plant', at t = 0.3 s: input '{var}' {msg} "
                                f"[partial results in {out}]"]
    rows = (out / "signals.csv").read_text().splitlines()
    assert rows[-1].startswith("0.299,") and len(rows) == 301    # kept up to the step before
    assert json.loads((out / "run.json").read_text())["status"].startswith("failed")


def test_a_bad_typed_input_through_the_real_command_has_no_traceback(test_fmus, tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text(bad_diagram(test_fmus["feedthrough_fmi3"], "me", "u8_in", "u8", 300))
    p = subprocess.run([sys.executable, "-m", "fmuloop.runner", "run", str(f), "--out",
                        str(tmp_path / "out"), "--no-plots"], capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 1 and "Traceback" not in p.stderr and p.stderr.count("\n") == 1
    assert "input 'u8_in' (UInt8) cannot take the value 300.0" in p.stderr


# ---------------------------------------------------------------- resources, arrays
@pytest.mark.parametrize("kind", ["me", "cs"])
@pytest.mark.parametrize("stem", ["resource_gain", "resource_gain_fmi3"])
def test_an_fmu_reading_its_resources_folder(test_fmus, tmp_path, capsys, stem, kind):
    text = f"""\
simulation: {{stop_time: 0.2, step: 1.0e-3, solver: rk4, format: npz}}
blocks:
  u: {{type: expression, params: {{expr: ["1 + t"]}}}}
  g: {{type: fmu, path: {test_fmus[stem]}, kind: {kind}, inputs: {{u: u}},
      outputs: {{y: y, gain: gain_read}}}}
connections: [u.y -> g.u]
log: [g.y, g.gain]
"""
    code, _, err, folder = run_cli(tmp_path, text, capsys=capsys)
    assert code == 0, err
    s = signals(folder)
    assert np.all(s["g.gain"] == 2.5)                       # read from resources/gain.txt
    np.testing.assert_allclose(s["g.y"][:, 0], 2.5 * (1 + s["t"]), rtol=0, atol=1e-15)
    sig = np.zeros(201, dtype=[("time", np.float64), ("u", np.float64)])
    sig["time"] = np.arange(201) * STEP
    sig["u"] = 1 + sig["time"]
    ref = fmpy_run(test_fmus[stem], kind, 0.2, ["y", "gain_read"], inputs=sig,
                   **({"solver": "Euler", "step_size": STEP} if kind == "me" else {}))
    if kind == "cs":    # fmpy reads after doStep: y(t_k+1) = 2.5 u(t_k); fmuloop reads at t_k
        np.testing.assert_array_equal(ref["y"][1:], s["g.y"][:-1, 0])
    else:
        np.testing.assert_array_equal(ref["y"], s["g.y"][:, 0])


@pytest.mark.parametrize("kind", ["me", "cs"])
def test_fmi3_arrays_of_uint8_int16_float32(test_fmus, tmp_path, capsys, kind):
    path = test_fmus["arrays_fmi3"]
    blk = FMUBlock(path=str(path), kind=kind, inputs={"u": "u"}, outputs={"v": "v", "s": "s"})
    assert blk.in_shapes() == {"u": (4,)} and blk.out_shapes() == {"v": (2, 2), "s": (3,)}
    assert blk.feedthrough == {"v": ("u",), "s": ("u",)}
    u0, u1 = [1, 2, 3, 4], [250, 7, 100, 0]
    text = f"""\
simulation: {{stop_time: 0.1, step: 1.0e-3, solver: rk4, format: npz}}
blocks:
  st: {{type: step, params: {{time: 0.05, n: 4, before: {u0}, after: {u1}}}}}
  a: {{type: fmu, path: {path}, kind: {kind}, inputs: {{u: u}}, outputs: {{v: v, s: s}},
      start: {{offset: -20}}}}
connections: [st.y -> a.u]
log: [a.v, a.s]
"""
    code, _, err, folder = run_cli(tmp_path, text, capsys=capsys)
    assert code == 0, err
    s = signals(folder)
    for row, u in ((0, u0), (-1, u1)):
        np.testing.assert_array_equal(s["a.v"][row], 3 * np.array(u) + 20)
        np.testing.assert_array_equal(s["a.s"][row],
                                      (np.array(u[:3], np.float32) / np.float32(7)))
    # fmpy's input tables cannot switch an array input (Input.findEvents fails on 2-D
    # columns): compare each half with fmpy run at that constant input (its start value)
    lag = 1 if kind == "cs" else 0       # fmpy reads CS outputs after doStep
    got_v = s["a.v"].reshape(len(s["t"]), 4)
    for u, rows in ((u0, slice(lag, 50)), (u1, slice(50 + lag, None))):
        ref = fmpy_run(path, kind, 0.1, ["v", "s"], start={"offset": -20, "u": u},
                       **({"solver": "Euler", "step_size": STEP} if kind == "me" else {}))
        np.testing.assert_array_equal(ref["v"].reshape(len(ref), 4)[rows], got_v[rows])
        np.testing.assert_array_equal(ref["s"][rows], s["a.s"][rows])


# ---------------------------------------------------------------- refused at construction
def test_typed_start_values_are_checked(test_fmus):
    p2, p3 = str(test_fmus["feedthrough"]), str(test_fmus["feedthrough_fmi3"])
    for path, start, msg in (
            (p3, {"u8_in": 300}, r"'u8_in' \(UInt8\) cannot take 300: 300 is outside the range "
                                 r"\[0, 255\] of UInt8"),
            (p2, {"i_in": 1.5}, r"'i_in' \(Integer\) cannot take 1.5: an Integer takes a whole "
                                r"number, got 1.5"),
            (p2, {"e_in": "faster"}, r"'faster' is not an item of the enumeration \(items: slow, "
                                     r"medium, fast\)"),
            (p2, {"e_in": 7}, r"7 is not an item of the enumeration"),
            (p3, {"blob": "xyz"}, r"a Binary takes a hex string"),
            (p2, {"label": 3}, r"a String takes text, got 3")):
        with pytest.raises(ParameterError, match=msg):
            FMUBlock(path=path, start=start)
    with pytest.raises(ParameterError, match=r"'label' is of type String; a port carries numbers "
                                             r"\(Real, Integer, Boolean, Enumeration\)"):
        FMUBlock(path=p2, outputs={"s": "label"})
    with pytest.raises(ParameterError, match=r"port 'u' mixes continuous and discrete variables"):
        FMUBlock(path=p2, kind="me", inputs={"u": ["r_in", "i_in"]})
    FMUBlock(path=p2, kind="cs", inputs={"u": ["r_in", "i_in"]})      # CS: fine
    blk = FMUBlock(path=p3, start={"e_in": "medium", "b_in": "true", "big": 2 ** 63 - 1})
    assert blk.start_values == {"e_in": 2, "b_in": True, "big": 2 ** 63 - 1}   # exact


CLOCK_XML = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="clocked" instantiationToken="{1}">
  <ModelExchange modelIdentifier="clocked"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Clock name="tick" valueReference="1" causality="input" variability="discrete"
           intervalVariability="triggered"/>
    <Float64 name="y" valueReference="2" causality="output" variability="discrete" clocks="1"/>
  </ModelVariables>
  <ModelStructure><Output valueReference="2"/><InitialUnknown valueReference="2"/></ModelStructure>
</fmiModelDescription>
"""
SCHEDULED_XML = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="sched" instantiationToken="{1}">
  <ScheduledExecution modelIdentifier="sched"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
  </ModelVariables>
  <ModelStructure/>
</fmiModelDescription>
"""


@pytest.mark.parametrize("xml,msg", [
    (CLOCK_XML, r"clocked.fmu: uses FMI 3 clocks \(Clock variable 'tick', line 7\), which fmuloop "
                r"does not support"),
    (SCHEDULED_XML, r"sched.fmu: offers only FMI 3 scheduled execution, which fmuloop does not "
                    r"support")])
def test_unsupported_fmi3_features_are_refused_at_load(tmp_path, xml, msg):
    name = "clocked" if "clocked" in xml else "sched"
    f = tmp_path / f"{name}.fmu"
    with zipfile.ZipFile(f, "w") as zf:
        zf.writestr("modelDescription.xml", xml)
    with pytest.raises(FMUError, match=msg):
        FMUBlock(path=str(f), name="p")
    from fmuloop.fmus.info import describe      # fmu info: the reason, no traceback, no block
    text = describe(f)
    assert "fmuloop cannot run this FMU: " in text and "YAML block" not in text


# ---------------------------------------------------------------- fmu info / fmu build -o
@pytest.mark.parametrize("stem", ["feedthrough", "feedthrough_fmi3", "arrays_fmi3"])
def test_fmu_info_types_and_a_yaml_block_that_runs_as_is(test_fmus, tmp_path, capsys, stem):
    assert main(["fmu", "info", str(test_fmus[stem])]) == 0
    text = capsys.readouterr().out
    assert text.endswith("\n") and not text.endswith("\n\n\n")
    if stem == "feedthrough":
        assert ("    e_in : Enumeration (Mode: slow=1, medium=2, fast=3) = 1  [vr 4, discrete]"
                in text)
        assert "    #   d: [i_in, b_in, e_in]\n" in text
        assert "    # y: 1 Real, 2 Integer, 1 Boolean, 1 Enumeration\n" in text
        assert "      label: abc\n" in text
    if stem == "feedthrough_fmi3":
        assert "    u8_in : UInt8 = 0  [vr 4, discrete]" in text
        assert "      big: 9007199254740993" in text and "      blob: '0a0b0c'" in text
    if stem == "arrays_fmi3":
        assert "    u[4] : UInt8 = [0, 0, 0, 0]  [vr 2, discrete]" in text
        assert "    # y: 4 Int16, 3 Float32\n    outputs:\n      y: [v, s]\n" in text
    block = text.split("to drive the FMU):\n", 1)[1]
    diagram = "simulation: {stop_time: 0.01, step: 1.0e-3}\nblocks:\n" + block
    code, _, err, _ = run_cli(tmp_path, diagram, capsys=capsys)
    assert code == 0, err


def test_fmu_build_o_writes_the_named_file(tmp_path, capsys):
    target = tmp_path / "robot.fmu"
    assert main(["fmu", "build", "two_link_robot", "-o", str(target), "--fmi", "3"]) == 0
    assert capsys.readouterr().out == f"built {target}\n"
    assert target.is_file() and zipfile.is_zipfile(target) and list(tmp_path.iterdir()) == [target]
    with zipfile.ZipFile(target) as zf:
        assert 'fmiVersion="3.0"' in zf.read("modelDescription.xml").decode()
    assert main(["fmu", "build", "two_link_robot", "-o", str(tmp_path / "both.fmu")]) == 1
    assert capsys.readouterr().err == (
        f"fmuloop: error: FMU 'two_link_robot': -o {tmp_path / 'both.fmu'} names one file, but "
        "two_link_robot builds FMI 2.0 and 3.0; add --fmi 2 or --fmi 3, or give -o a folder\n")


def test_fmu_build_of_a_named_pythonfmu_model_builds_that_model(tmp_path, capsys):
    """`fmu build crashing_robot_pythonfmu` (as the FMU page says) builds the crashing robot,
    not the plain one; an unknown *_pythonfmu name is one error listing the known ones."""
    pytest.importorskip("pythonfmu")
    target = tmp_path / "crash.fmu"
    assert main(["fmu", "build", "crashing_robot_pythonfmu", "-o", str(target)]) == 0
    assert capsys.readouterr().out == f"built {target}\n"
    with zipfile.ZipFile(target) as zf:
        md = zf.read("modelDescription.xml").decode()
    assert 'name="crash_time"' in md and 'name="crash_mode"' in md
    assert main(["fmu", "build", "robot_pythonfmu", "-o", str(tmp_path)]) == 1
    assert capsys.readouterr().err == (
        "fmuloop: error: FMU 'robot_pythonfmu': unknown PythonFMU model; known: "
        "two_link_robot_pythonfmu, crashing_robot_pythonfmu\n")


@pytest.mark.parametrize("kind", ["me", "cs"])
def test_validate_runs_the_initialization_and_refuses_a_bad_input_at_t0(test_fmus, tmp_path,
                                                                       capsys, kind):
    """The inputs at t0 are sent in initialization mode (before exitInitializationMode), so
    ``fmuloop validate`` runs that far: what the FMU refuses while it initializes, validate
    refuses, as run would, before any step."""
    from fmuloop.runner.app.cli import main
    f = tmp_path / "bad_t0.yaml"
    f.write_text(bad_diagram(test_fmus["feedthrough"], kind, "i_in", "d", 1.5)
                 .replace("time: 0.3", "time: 0.0"))
    assert main(["validate", str(f)]) == 1
    err = capsys.readouterr().err
    assert err.splitlines() == ["fmuloop: error: FMU 'plant', at t = 0 s: input 'i_in' (Integer) "
                                "cannot take the value 1.5: not a whole number"]
    good = tmp_path / "good.yaml"
    good.write_text(bad_diagram(test_fmus["feedthrough"], kind, "i_in", "d", 2))
    assert main(["validate", str(good)]) == 0
