"""Malformed diagrams: each exits non-zero with a message naming file, line, block and port,
and never a traceback."""
from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

GOOD = """\
simulation: {stop_time: 0.1, step: 1.0e-3, solver: rk4, seed: 1}
blocks:
  ref:   {type: trajectory, params: {q: ["0.5*sin(2*t)", "0.5*cos(2*t)"]}}
  plant: {type: two_link_robot, params: {fs: [8.45, 2.35]}}
  ctrl:  {type: pd_controller, params: {kp: 20, kd: 10}}
connections:
  - ref.q -> ctrl.q_d
  - ref.dq -> ctrl.dq_d
  - plant.q -> ctrl.q
  - plant.dq -> ctrl.dq
  - ctrl.u -> plant.u
log: [plant.q]
"""


def edit(old: str, new: str) -> str:
    assert old in GOOD, old
    return GOOD.replace(old, new)


# (name, diagram text, expected substrings of stderr, expected line or None)
CASES = [
    ("yaml_syntax", GOOD.replace("ctrl:  {type", "ctrl:  {type: [", 1), ["YAML syntax"], None),
    ("unknown_block_type", edit("type: pd_controller", "type: pd_controler"),
     ["unknown block type 'pd_controler'", "did you mean pd_controller", "block 'ctrl'"], 5),
    ("unknown_port", edit("plant.q -> ctrl.q\n", "plant.qq -> ctrl.q\n"),
     ["no output port 'qq'", "plant"], 9),
    ("unknown_block_in_wire", edit("ctrl.u -> plant.u", "ctrl.u -> robot.u"),
     ["unknown block 'robot'"], 11),
    ("shape_mismatch", edit("plant.q -> ctrl.q\n", "plant.x -> ctrl.q\n"),
     ["shape mismatch", "plant.x", "ctrl.q"], 9),
    ("slice_out_of_range", edit("plant.q -> ctrl.q\n", "plant.x[3:5] -> ctrl.q\n"),
     ["out of range", "plant.x"], 9),
    ("unconnected_input", edit("  - ctrl.u -> plant.u\n", ""),
     ["plant.u", "not connected"], 4),
    ("two_wires_one_input", edit("  - ctrl.u -> plant.u\n",
                                 "  - ctrl.u -> plant.u\n  - ref.q -> plant.u\n"),
     ["plant.u is driven twice"], 12),
    ("bad_expression", edit("kp: 20", "kp: '20 +* 3'"), ["ctrl.kp"], 5),
    ("unsafe_expression", edit("kp: 20", "kp: \"__import__('os')\""),
     ["__import__", "not"], 5),
    ("unsafe_time_expression", edit('"0.5*sin(2*t)"', '"().__class__"'), ["ref"], 3),
    ("negative_step", edit("step: 1.0e-3", "step: -1.0e-3"),
     ["simulation.step", "greater than 0"], 1),
    ("unknown_solver", edit("solver: rk4", "solver: rk5"), ["simulation.solver", "rk5"], 1),
    ("unknown_parameter", edit("kp: 20", "kpp: 20"),
     ["unknown parameter 'kpp'", "did you mean 'kp'"], 5),
    ("bad_param_shape", edit("fs: [8.45, 2.35]", "fs: [8.45, 2.35, 1.0]"),
     ["block 'plant'", "'fs'", "shape"], 4),
    ("negative_param", edit("fs: [8.45, 2.35]", "fs: [8.45, 2.35], p1: -3"),
     ["block 'plant'", "'p1'", "positive"], 4),
    ("not_a_connection", edit("ctrl.u -> plant.u", "ctrl.u => plant.u"),
     ["not a connection"], 11),
    ("unknown_top_key", GOOD + "extra: 1\n", ["unknown key 'extra'"], 13),
    ("missing_simulation", GOOD.split("\n", 1)[1], ["simulation"], None),
    ("log_unknown_signal", edit("log: [plant.q]", "log: [plant.z]"), ["plant.z"], 12),
    ("wire_into_output", edit("ctrl.u -> plant.u", "ctrl.u -> plant.q"),
     ["no input port 'q'", "it is an output"], 11),
    ("empty_file", "", ["empty"], 1),
    ("not_whole_step_count", edit("stop_time: 0.1", "stop_time: 0.10005"),
     ["whole number of steps"], None),
    ("table_cell_without_metric",
     GOOD + "tables:\n  - {title: T, rows: {steady: rms}, columns: {link: q}}\n",
     ["tables[0]", "not defined in metrics: rms.q"], 14),      # the line of the table
    ("undefined_parameter", edit("kp: 20", "kp: $kp"),
     ["blocks.ctrl.params.kp: $kp is not defined; parameters: none"], 5),
    ("spliced_parameter", "parameters: {kp: 20}\n" + edit("kp: 20", "kp: '2*$kp'"),
     ["'2*$kp': $kp must be the whole value"], 6),
]


def run_cli(tmp_path, text: str, *args: str):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    return f, subprocess.run([sys.executable, "-m", "fmuloop.runner", *args, str(f)],
                             capture_output=True, text=True, cwd=tmp_path, timeout=120)


@pytest.mark.parametrize("name,text,needles,line", CASES, ids=[c[0] for c in CASES])
def test_bad_diagram(tmp_path, name, text, needles, line):
    f, p = run_cli(tmp_path, text, "run", "--out", str(tmp_path / "out"))
    err = p.stderr
    assert p.returncode == 1, (p.returncode, err, p.stdout)
    assert "Traceback" not in err, err
    assert str(f) in err, err
    for n in needles:
        assert n in err, (n, err)
    if line is not None:
        assert f"{f}:{line}:" in err, err


def test_good_diagram_runs(tmp_path):
    f, p = run_cli(tmp_path, GOOD, "run", "--out", str(tmp_path / "out"))
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "out" / "signals.csv").exists()


def test_validate_reports_order(tmp_path):
    f, p = run_cli(tmp_path, GOOD, "validate")
    assert p.returncode == 0, p.stderr
    assert "evaluation order" in p.stdout


def test_algebraic_loop_cli(tmp_path):
    text = textwrap.dedent("""\
        simulation: {stop_time: 1, step: 0.1}
        blocks:
          g: {type: gain, params: {k: 2}}
          h: {type: gain, params: {k: 3}}
        connections: [g.y -> h.u, h.y -> g.u]
        """)
    f, p = run_cli(tmp_path, text, "validate")
    assert p.returncode == 0 and "Traceback" not in p.stderr
    assert "algebraic loop 1: g.y -> h.u" in p.stdout and "tear: g.y (1 element)" in p.stdout
    f, p = run_cli(tmp_path, text.replace("k: 3", "k: 0.5"), "run", "--out", "o")
    assert p.returncode == 1 and "Traceback" not in p.stderr
    assert p.stderr.count("\n") == 1 and "algebraic loop 1" in p.stderr
    assert "no unique solution at t = 0 s" in p.stderr


def test_missing_file(tmp_path):
    p = subprocess.run([sys.executable, "-m", "fmuloop.runner", "run", "nope.yaml"],
                       capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 1 and "nope.yaml" in p.stderr and "Traceback" not in p.stderr


def test_bad_override(tmp_path):
    f, p = run_cli(tmp_path, GOOD, "run", "--set", "simulation.stop_time", "--out", "o")
    assert p.returncode == 1 and "KEY=VALUE" in p.stderr and "Traceback" not in p.stderr


def test_a_warning_is_one_line_and_the_run_goes_on():
    """A1 != -I for identifier and controller (one `parameters:` value): accepted, with one
    warning line at the identifier's A1 that names the condition of the text's argument."""
    from pathlib import Path
    diagram = Path(__file__).resolve().parents[2] / "diagrams" / "ch3_identifier_rise.yaml"
    p = subprocess.run([sys.executable, "-m", "fmuloop.runner", "validate", str(diagram),
                        "--set", "parameters.A1=-2*eye(2)"], capture_output=True, text=True,
                       timeout=120)
    line = diagram.read_text().splitlines().index("      A1: $A1") + 1      # ident's A1
    assert p.returncode == 0, p.stderr
    assert p.stderr == (f"fmuloop: warning: {diagram}:{line}: block 'ident' parameter 'A1': = "
                        "[[-2, 0], [0, -2]] is not -I: x~^T As x~ is then positive for some x~, "
                        "but the proof of Theorem 3.1 bounds it by lambda_min{As} ||x~||^2 <= 0 "
                        "at (3-38)-(3-39), which for As = [[0, I], [A1, A2]] needs A1 = -I and "
                        "A2 + A2^T <= 0 (Hurwitz is not enough); the run goes on outside that "
                        "argument\n"), p.stderr
    assert "evaluation order" in p.stdout


def test_singular_nominal_inertia_at_run_time_names_block_parameter_and_time(tmp_path):
    """The chapter 5 study with nominal p1 = 0.3 in the observer and the controller (G = M^-1
    then exists only for |cos q2| < 0.59) and the robot started at q2 = 1.2 rad: the
    controller drives q2 towards 0 and the run stops where M(q) becomes singular."""
    diagram = Path(__file__).resolve().parents[2] / "diagrams" / "ch5_ofb.yaml"
    p = subprocess.run([sys.executable, "-m", "fmuloop.runner", "run", str(diagram), "--no-plots",
                        "--out", str(tmp_path / "out"), "--set", "simulation.stop_time=1",
                        "--set", "parameters.p1=0.3",
                        "--set", "blocks.plant.params.q0=[0, 1.2]",
                        "--set", "blocks.dnn.params.xhat0=[0, 1.2, 0, 0]"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 1, p.stderr
    assert "Traceback" not in p.stderr
    msg = p.stderr
    assert "parameter 'p1'" in msg and "singular or indefinite" in msg, msg
    assert "block 'dnn'" in msg or "block 'ctrl'" in msg, msg
    t = float(msg.split(", t = ")[1].split(" s")[0])
    assert 0.0 < t < 1.0, msg
    assert (tmp_path / "out" / "run.json").exists()          # partial results kept


@pytest.mark.parametrize("args", [["schema"], ["blocks"], ["schema", "--kind", "tune"]])
def test_a_reader_that_goes_away_is_no_traceback(args):
    """``fmuloop schema | head -1``: the reader closes the pipe; fmuloop stops quietly."""
    proc = subprocess.Popen([sys.executable, "-m", "fmuloop.runner", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, bufsize=0)
    first = proc.stdout.read(16)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    proc.wait(timeout=60)
    assert first and "Traceback" not in err and "BrokenPipe" not in err, err
    assert proc.returncode in (0, 1)
