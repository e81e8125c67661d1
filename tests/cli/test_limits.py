"""Limits and checks at the edge: every class of bad input of issue 11 gives one clear line
naming where and what, a non-zero exit and no traceback (the examples of the issue and at
least two more of each class). Run in process (fmuloop.runner.app.cli.main)."""
from __future__ import annotations

import pytest

from .corpus import BASE, edit
from .inproc import error_line, fmuloop


def check(tmp_path, text, *args, needles=(), cmd="validate", line=None):
    f = tmp_path / "d.yaml"
    f.write_text(text)
    extra = ("--out", tmp_path / "out", "--no-progress") if cmd == "run" else ()
    rc, _, err = fmuloop(cmd, f, *args, *extra)
    assert rc == 1, err
    msg = error_line(err)
    assert msg.startswith(f"fmuloop: error: {f}" if line is not False else "fmuloop: error: ")
    if line:
        assert msg.startswith(f"fmuloop: error: {f}:{line}: "), msg
    for n in needles:
        assert n in msg, (n, msg)
    return msg


SIM = "simulation: {stop_time: 0.1, step: 1.0e-3, solver: rk4, seed: 1}"


def sim(new: str) -> str:
    return edit(SIM, "simulation: {" + new + "}")


# ------------------------------------------------------------------ simulation times
@pytest.mark.parametrize("new, needles", [
    ("stop_time: .inf", ["simulation.stop_time", "finite number (got inf)"]),         # issue
    ("stop_time: 1, step: 5.0e-324", ["takes inf steps", "max_steps"]),               # issue
    ("stop_time: 10, step: 1.0e-12", ["takes 1e+13 steps", "simulation.max_steps = 10000000"]),
    ("stop_time: 1.0e+300, step: 1", ["takes 1e+300 steps"]),
    ("stop_time: 1, start_time: .nan", ["simulation.start_time", "finite number"]),
    ("stop_time: 1, step: .inf", ["simulation.step", "finite number"]),
    ("stop_time: 1, start_time: 2", ["stop_time 1 must not be before start_time 2"]),
    ("stop_time: 0.1, max_steps: 99", ["takes 100 steps, more than simulation.max_steps = 99"]),
])
def test_simulation_times_and_step_counts(tmp_path, new, needles):
    check(tmp_path, sim(new), needles=needles, line=1)


def test_max_steps_is_the_ceiling_not_a_default(tmp_path):
    f = tmp_path / "d.yaml"
    f.write_text(sim("stop_time: 0.1, max_steps: 100"))
    assert fmuloop("validate", f)[0] == 0


# ------------------------------------------------------------------ numbers in parameters
@pytest.mark.parametrize("old, new, needles", [
    ("kp: 20", "kp: .nan", ["block 'ctrl': parameter 'kp' is NaN"]),                  # issue
    ("kp: 20", "kp: " + "9" * 400, ["a number of 400 characters (at most 100)"]),     # issue
    ("fs: [8.45, 2.35]", "fs: [8.45, .nan]", ["parameter 'fs' is NaN"]),
    ("kd: 10", "kd: .inf", ["parameter 'kd' must be finite, got an infinity"]),
    ("kd: 10", "kd: 1.0e+999", ["parameter 'kd' must be finite"]),
    ("kd: 10", "kd: inf", ["parameter 'kd' must be finite"]),                     # expression
    ("kd: 10", "kd: '10**400'", ["arithmetic error"]),
    ("kd: 10", "kd: '1" + "0" * 400 + "'", ["number too large"]),
])
def test_parameters_are_finite_numbers(tmp_path, old, new, needles):
    check(tmp_path, edit(old, new), needles=needles, line=5 if "fs" not in old else 4)


def test_a_documented_infinity_is_accepted(tmp_path):
    text = edit("log: [plant.q, ref.q, ctrl.u]", "log: [plant.q, ref.q, ctrl.u, sat.y]").replace(
        "  ctrl:  {type", "  sat: {type: saturation, params: {lower: -.inf, upper: inf, n: 2}}\n"
        "  ctrl:  {type", 1) + "\n"
    text = text.replace("  - ctrl.u -> plant.u\n", "  - ctrl.u -> plant.u\n  - ctrl.u -> sat.u\n")
    f = tmp_path / "d.yaml"
    f.write_text(text)
    rc, _, err = fmuloop("validate", f)
    assert rc == 0, err


# ------------------------------------------------------------------ --set
@pytest.mark.parametrize("setting, needles", [
    ("connections.0.x=1", ["'connections.0' is a value ('ref.q -> ctrl.q_d'), not a mapping"]),
    ("log.0.a.b=1", ["'log.0' is a value ('plant.q')"]),
    ("blocks.ref.params.q.0.x=1", ["'blocks.ref.params.q.0' is a value"]),
    ("simulation.stop_time.x=1", ["'simulation.stop_time' is a value (0.1)"]),
    ("connections.\u0661=a.y -> b.u", ["expected an index 0..4, got '\u0661'"]),
    ("connections.9=a.y -> b.u", ["index 9 is past the end of a list of 5"]),
    ("connections.-1=a.y -> b.u", ["expected an index 0..4, got '-1'"]),
])
def test_set_paths(tmp_path, setting, needles):
    check(tmp_path, BASE, "--set", setting, needles=needles, line=False)


@pytest.mark.parametrize("value", ["[1, 2", "{a: 1", "a: b: c", "'unterminated", "[1]]",
                                   "*alias", "!!python/object:os.system x"])
def test_set_values_that_are_not_yaml(tmp_path, value):
    msg = check(tmp_path, BASE, "--set", f"blocks.ctrl.params.kp={value}", line=False,
                needles=[f"--set blocks.ctrl.params.kp: value {value!r} is not valid YAML: "])
    assert "\n" not in msg


# ------------------------------------------------------------------ time expressions
@pytest.mark.parametrize("expr, needles", [
    ("sqrt(-t**2)", ["is complex (I*Abs(t))"]),
    ("sqrt(-exp(t))", ["is complex"]),
    ("sqrt(t - t - 1)", ["is complex (I)"]),
    ("1/(t - t)", ["is undefined (zoo)"]),
    ("atan2(0*t, 0)", ["is undefined (nan)"]),
])
def test_time_expressions_complex_or_undefined(tmp_path, expr, needles):
    check(tmp_path, edit('"0.5*cos(2*t)"', f'"{expr}"'), needles=needles + ["ref.q"], line=3)


# ------------------------------------------------------------------ plots
@pytest.mark.parametrize("title, needles", [
    (r"'$\frac{$'", ["title '$\\\\frac{$' is not valid mathtext", "Expected \\frac{num}{den}"]),
    (r"'$x^$'", ["is not valid mathtext"]),
    (r"'$\notacommand$'", ["Unknown symbol: \\notacommand"]),
])
def test_plot_titles_are_valid_mathtext(tmp_path, title, needles):
    check(tmp_path, edit("title: Tracking", f"title: {title}"), needles=needles, line=20)


def test_invalid_mathtext_in_a_label_and_a_legend(tmp_path):
    check(tmp_path, edit('ylabel: "u (Nm)"', r"ylabel: '$u_{$'"), needles=["ylabel"], line=23)
    check(tmp_path, edit('ylabel: "u (Nm)"', r"labels: [ok, '$\sqrt$']"), needles=["labels"],
          line=23)


@pytest.mark.parametrize("name, needles", [
    ("../x.png", ["leaves the output folder"]),                                       # issue
    ("/tmp/x.png", ["is an absolute path"]),                                          # issue
    ("a/../../x.png", ["leaves the output folder"]),
    ("'C:\\x.png'", ["is an absolute path"]),
    ("x" * 300 + ".png", ["component of more than 255 bytes"]),
    ("'figs/ /x.png'", ["empty or blank component"]),
    ('"x\\0.png"', ["character U+0000 (NUL)"]),                   # refused as YAML text
])
def test_plot_files_stay_in_the_output_folder(tmp_path, name, needles):
    msg = check(tmp_path, edit("file: tracking.png", f"file: {name}"), needles=needles, line=19)
    rc, _, err = fmuloop("run", tmp_path / "d.yaml", "--out", tmp_path / "out", "--no-progress")
    assert rc == 1 and error_line(err) == msg
    assert not list(tmp_path.rglob("*.png")) and not (tmp_path / "out").exists()


def test_plot_file_from_a_sweep_variant(tmp_path):
    d = tmp_path / "d.yaml"
    d.write_text(BASE)
    s = tmp_path / "s.yaml"
    s.write_text("variants:\n  - {simulation.seed: 2}\n  - {plots.0.file: ../../escape.png}\n")
    rc, _, err = fmuloop("sweep", d, s, "--out", tmp_path / "out", "--workers", "1", "--plots")
    assert rc == 1
    assert error_line(err).startswith(f"fmuloop: error: {s}:3: plots.0.file = ../../escape.png:")
    assert "leaves the output folder" in err and not list(tmp_path.rglob("escape.png"))
    # without --plots the sweep draws nothing, so the file name does not matter
    rc, _, err = fmuloop("sweep", d, s, "--out", tmp_path / "out", "--workers", "1")
    assert rc == 0, err
    assert not list(tmp_path.rglob("escape.png")) and not list(tmp_path.rglob("*.png"))


# ------------------------------------------------------------------ tolerances
@pytest.mark.parametrize("new, needles", [
    ("stop_time: 0.1, solver: RK45, rtol: 1.0e-300", ["rtol 1e-300 must be in [1e-13, 1)"]),
    ("stop_time: 0.1, solver: BDF, atol: 1.0e-320", ["atol 9.99989e-321 must be at least 1e-100"]),
    ("stop_time: 0.1, solver: LSODA, atol: 1.0e-200", ["atol 1e-200 must be at least"]),
    ("stop_time: 0.1, solver: Radau, rtol: 1", ["rtol 1 must be in [1e-13, 1)"]),
])
def test_scipy_tolerances(tmp_path, new, needles):
    check(tmp_path, sim(new), needles=needles, line=1)


# ------------------------------------------------------------------ memory budget
ONE = """\
simulation: {stop_time: 0.01, step: 1.0e-3, max_memory_mb: 2048}
blocks:
  c: {type: constant, params: {value: [1, 2]}}
  x: BLOCK
connections: [WIRES]
"""


@pytest.mark.parametrize("block, wires, needles", [
    # the issue's three: a hidden layer of 1e8, a gain of width 1e9, a delay of 1e12 ms
    ("{type: dnn_identifier, params: {L: 100000000}}",
     "c.y -> x.u, p.x -> x.x", ["block 'x': its parameters need more memory than "
                                "simulation.max_memory_mb = 2048 MB allows"]),
    # a scalar gain keeps k as one float (its kernel loops over n): the plan refuses the output
    ("{type: gain, params: {k: 2, n: 1000000000}}", "c.y -> m.in1",
     ["the signals and states need about 8 GB, more than simulation.max_memory_mb = 2048 MB "
      "allows", "block 'x' output 'y' (1000000000 elements)"]),
    ("{type: delay_line, params: {tau_ms: '1e12'}}", "c.y -> x.u",
     ["block 'x' parameter 'tau_ms'", "exceeds max_ms = 1000 ms"]),       # Assumption 6.2
    ("{type: delay_line, params: {tau_ms: '1e12', max_ms: 1.0e+13}}", "c.y -> x.u",
     ["block 'x': starting it needs more memory", "29.1 TiB"]),
    ("{type: mux, params: {widths: [1, 1000000000]}}", "c.y -> m.in1",
     ["the signals and states need about 8 GB", "block 'x' output 'y' (1000000001 elements)"]),
    ("{type: dnn_observer, params: {L_f: 100000000}}", "c.y -> x.u",
     ["block 'x': its parameters need more memory"]),
    ("{type: dnn_identifier, params: {L: 2000000}}", "c.y -> x.u",     # a budget of 50 MB
     ["its parameters need more memory than simulation.max_memory_mb = 50 MB allows"]),
])
def test_sizes_within_the_memory_budget(tmp_path, block, wires, needles):
    text = ONE.replace("BLOCK", block).replace("WIRES", wires)
    if "p.x" in wires:
        text = text.replace("  x:", "  p: {type: two_link_robot}\n  x:").replace(
            "value: [1, 2]", "value: [0, 0]")
    if "2000000}" in block:
        text = text.replace("max_memory_mb: 2048", "max_memory_mb: 50")
    for cmd in ("validate", "run"):
        check(tmp_path, text, needles=needles, cmd=cmd)


# ------------------------------------------------------------------ names and slices
@pytest.mark.parametrize("name", ['"ct\\nrl"', '"ct rl"', '"1ctrl"', '"ctrl\\u00e9"', "ct-rl"])
def test_block_names_are_identifiers(tmp_path, name):
    text = BASE.replace("  ctrl:  {", f"  {name}:  {{", 1)
    msg = check(tmp_path, text, needles=["must be an identifier"], line=5)
    assert "\n" not in msg


@pytest.mark.parametrize("ref", ["plant.q[\u0660]", "plant.q[\uff11]", "plant.q[0:\u0662]"])
def test_slices_take_ascii_digits_only(tmp_path, ref):
    check(tmp_path, edit("log: [plant.q,", f'log: ["{ref}", plant.q,'),
          needles=["is not a signal reference"], line=12)
    check(tmp_path, edit('signals: ["plant.q[0]"]', f'signals: ["{ref}"]'),
          needles=["is plotted but not logged"], line=22)


# ------------------------------------------------------------------ output errors
def test_output_folder_errors_are_output_errors(tmp_path):
    f = tmp_path / "d.yaml"
    f.write_text(BASE)
    (tmp_path / "file").write_text("not a folder")
    rc, _, err = fmuloop("run", f, "--out", tmp_path / "file" / "out", "--no-progress")
    assert rc == 1 and error_line(err) == (f"fmuloop: error: cannot create the output folder "
                                           f"{tmp_path}/file/out: a part of the path is a "
                                           "file, not a folder")
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "figs").write_text("a file where the plot folder goes")
    f.write_text(edit("file: tracking.png", "file: figs/tracking.png"))
    rc, _, err = fmuloop("run", f, "--out", tmp_path / "out", "--no-progress")
    assert rc == 1 and "cannot write" in error_line(err) and "figs" in err
    rc, _, err = fmuloop("graph", f, "-o", tmp_path / "file" / "g.png")
    assert rc == 1 and "cannot write" in error_line(err)
    rc, _, err = fmuloop("schema", "-o", tmp_path / "file" / "s.json")
    assert rc == 1 and "cannot write" in error_line(err)
