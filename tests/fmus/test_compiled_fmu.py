"""FMU plants inside the compiled loop (issue 23): the fmu block's kernels make the FMI calls
from machine code, and every FMU diagram runs compiled with the numbers, events, error
messages, results and run.json of the interpreted backend.

* the bundled studies with the robot FMU (Chapters 3 to 6, model exchange and co-simulation)
  agree to 1e-10 over shortened runs (the full runs are in the issue's report);
* FMI 2 and FMI 3 FMUs of the same ports share one compiled loop (the instance and the
  function addresses are data);
* events: the bouncing ball's state events, the stair's and the counter's time events (and
  its termination request) at the same times;
* statuses: an FMU answering the derivatives, the outputs or doStep with warning, discard,
  error or fatal from some time on: the same exit, message, rows, metrics and run.json;
* typed ports (Integer, Boolean, Enumeration, FMI 3 integers and floats) convert and check
  their values as the interpreted backend does, refusals with the same message;
* a crashing FMU inside compiled code is supervised as in the interpreted loop.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from fmuloop.runner.app.api import load_diagram, load_text

from ..cli.inproc import fmuloop
from ..compiled.test_equivalence import assert_same
from ..compiled.test_equivalence import run_both as both
from .conftest import typed_fmus_module
from .diagrams import robot_fmu_diagram

ROOT = Path(__file__).resolve().parents[2]
TOL = 1e-10


# ---------------------------------------------------------------- the bundled studies
#: 0.3 s of each study; FMULOOP_FULL_RUNS=1 runs them to their own stop times (8 to 20 s, some
#: minutes: the figures in the issue's report)
SHORT = None if os.environ.get("FMULOOP_FULL_RUNS") else "0.3"
STUDIES = [(name, SHORT) for name in ("ch3_identifier_rise", "ch4_observer", "ch5_ofb",
                                      "ch6_delay")]


@pytest.mark.parametrize("kind", ["me", "cs"])
@pytest.mark.parametrize("name,stop", STUDIES, ids=[s[0] for s in STUDIES])
def test_every_bundled_fmu_study_runs_compiled_as_interpreted(built_fmus, name, stop, kind):
    sets = [f"blocks.plant.path={built_fmus['two_link_robot']}", f"blocks.plant.kind={kind}",
            "plots=[]"] + ([f"simulation.stop_time={stop}"] if stop else [])
    a, c = both(lambda ov: load_diagram(ROOT / "diagrams" / f"{name}_fmu.yaml", sets + ov))
    if stop:
        assert len(a.t) == round(float(stop) / 1e-3) + 1
    assert "python" not in c.backend                # the FMU runs in machine code
    assert_same(a, c)


def test_fmi2_and_fmi3_fmus_share_one_compiled_loop(built_fmus):
    """The robot as an FMI 2.0 and as an FMI 3.0 FMU: one structure, one compiled loop."""
    keys = {}
    for stem in ("two_link_robot", "two_link_robot_fmi3"):
        a, c = both(lambda ov: load_text(robot_fmu_diagram(
            built_fmus[stem], "me", stop=0.2, metrics="  x: {kind: final, signal: plant.x}"),
            "robot.yaml", ov))
        assert_same(a, c)
        keys[stem] = c.backend["key"]
    assert keys["two_link_robot"] == keys["two_link_robot_fmi3"]


def test_a_model_exchange_fmu_steps_with_h_in_both_backends_bit_for_bit(built_fmus):
    """The interpreted master's event-aware step takes a step without an event with the grid's
    h, as the compiled loop does: (t + h) - t is an ulp off h at many t (first at 8 ms), which
    moved every state an ulp and a study's sgn terms grew to 3.6e-10 over 20 s."""
    a, c = both(lambda ov: load_text(robot_fmu_diagram(
        built_fmus["two_link_robot"], "me", stop=0.3,
        metrics="  x: {kind: final, signal: plant.x}"), "robot.yaml", ov))
    for k in a.signals:
        assert np.array_equal(a.signals[k], c.signals[k]), k


# ---------------------------------------------------------------- events
def alone(path, outputs: str, stop: float, kind: str = "me") -> str:
    ports = [p.split(":")[0].strip() for p in outputs.strip("{}").split(",")]
    return f"""\
simulation: {{stop_time: {stop}, step: 1.0e-3, solver: rk4}}
blocks:
  f: {{type: fmu, path: {path}, kind: {kind}, outputs: {outputs}}}
log: [{', '.join('f.' + p for p in ports)}]
"""


@pytest.mark.parametrize("stem", ["bouncing_ball", "bouncing_ball_fmi3"])
def test_the_bouncing_balls_bounces_are_at_the_same_times(built_fmus, stem):
    a, c = both(lambda ov: load_text(alone(built_fmus[stem], "{h: h, v: v}", 3), "b.yaml", ov))
    assert len(a.events) == 11 and all(k == "state" for _, k in a.events)
    assert c.events == a.events                   # bisected in Python: the very same times
    assert a.events[0][0] == pytest.approx(np.sqrt(2 / 9.81), abs=1e-9)
    assert_same(a, c)


@pytest.mark.parametrize("stem", ["stair", "stair_fmi3"])
def test_the_stairs_time_events_are_at_the_same_times(exporter_fmus, stem):
    a, c = both(lambda ov: load_text(alone(exporter_fmus[stem], "{n: counter}", 1), "s.yaml",
                                     ov))
    assert [t for t, _ in c.events] == pytest.approx([0.1 * k for k in range(1, 11)])
    assert c.events == a.events
    assert_same(a, c, tol=0.0)


@pytest.mark.parametrize("kind", ["me", "cs"])
@pytest.mark.parametrize("stem", ["counter", "counter_fmi3"])
def test_a_counter_asking_to_terminate_ends_both_runs_alike(test_fmus, stem, kind):
    """Time events every 0.1 s (ME) or doStep (CS) up to n_stop = 5, then the FMU asks to
    end the simulation: the same last row, termination record and events."""
    a, c = both(lambda ov: load_text(alone(test_fmus[stem], "{count: count, x: x}", 1, kind),
                                     "c.yaml", ov))
    assert a.terminated is not None and c.terminated == a.terminated
    assert a.t[-1] == pytest.approx(0.5, abs=2e-3) and c.events == a.events
    assert_same(a, c, tol=0.0 if kind == "cs" else TOL)


# ---------------------------------------------------------------- statuses
def _io(name, t, causality, variability, **kw):
    return {"name": name, "type": t, "causality": causality, "variability": variability, **kw}


#: x' = u - x; y = x (a state), z = 2 x (not one: read from the FMU); status.c answers the
#: calls at ``where`` with ``status`` from ``status_time`` on
STATUS = {"name": "status", "source": "status.c", "defines": ["STATUS_HOOK"], "variables": [
    _io("status", "Int32", "parameter", "fixed", start=0),
    _io("where", "Int32", "parameter", "fixed", start=0),
    _io("status_time", "Float64", "parameter", "fixed", start=0.05),
    _io("u", "Float64", "input", "continuous", start=0.0),
    _io("y", "Float64", "output", "continuous", state=True, depends=["y"]),
    _io("der(y)", "Float64", "local", "continuous", derivative="y"),
    _io("z", "Float64", "output", "continuous", depends=["y"]),
]}


@pytest.fixture(scope="module")
def status_fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("status_fmus")
    typed = typed_fmus_module()
    return {v: typed.build_test_fmu(STATUS, v, out) for v in ("2.0", "3.0")}


def status_diagram(path, kind: str, status: int, where: int) -> str:
    return f"""\
simulation: {{stop_time: 0.2, step: 1.0e-3, solver: rk4}}
blocks:
  src: {{type: sine, params: {{amplitude: 1, frequency: 3}}}}
  f:
    type: fmu
    path: {path}
    kind: {kind}
    inputs: {{u: u}}
    outputs: {{y: y, z: z}}
    start: {{status: {status}, where: {where}, status_time: 0.05}}
connections: [src.y -> f.u]
log: [f.y, f.z]
metrics:
  z_end: {{kind: final, signal: f.z}}
"""


def cli_both(tmp_path, text: str) -> dict:
    """{backend: (exit code, stderr, run.json, signals, metrics)} of ``fmuloop run``."""
    f = tmp_path / "d.yaml"
    f.write_text(text)
    got = {}
    for backend in ("interpreted", "compiled"):
        out = tmp_path / backend
        rc, _, err = fmuloop("run", f, "--out", out, "--no-plots", "--backend", backend)
        run = json.loads((out / "run.json").read_text())
        lines = (out / "signals.csv").read_text().splitlines()
        rows = np.array([ln.split(",") for ln in lines[1:]], dtype=float).reshape(
            len(lines) - 1, -1)
        metrics = json.loads((out / "metrics.json").read_text())
        got[backend] = (rc, err.replace(str(out), "OUT"), run, rows, metrics)
    return got


CALLS = [("me", 0), ("me", 1), ("cs", 1), ("cs", 2)]       # derivatives, outputs, doStep


#: every status from an FMI 2.0 FMU; a warning and an error from an FMI 3.0 one (the same
#: kernels: only the status codes' C type differs), to keep the suite's time down
VERSION_STATUS = [("2.0", s) for s in (1, 2, 3, 4)] + [("3.0", 1), ("3.0", 3)]
LABEL = {1: "warning", 2: "discard", 3: "error", 4: "fatal"}


@pytest.mark.parametrize("version,status", VERSION_STATUS,
                         ids=[f"fmi{v[0]}-{LABEL[s]}" for v, s in VERSION_STATUS])
@pytest.mark.parametrize("kind,where", CALLS, ids=[f"{k}-{w}" for k, w in CALLS])
def test_a_status_leaves_the_compiled_loop_as_the_interpreted_one(status_fmus, tmp_path,
                                                                  version, kind, where, status):
    got = cli_both(tmp_path, status_diagram(status_fmus[version], kind, status, where))
    (rc_a, err_a, run_a, rows_a, met_a), (rc_c, err_c, run_c, rows_c, met_c) = \
        got["interpreted"], got["compiled"]
    assert (rc_c, err_c) == (rc_a, err_a)
    if status == 1:                                    # a warning: the run goes on
        assert rc_a == 0 and run_a["status"] == "ok" and len(rows_a) == 201
    else:
        assert rc_a == 1 and "on purpose at t = 0.05" in err_a, err_a
        label = ("discard", "error", "fatal")[status - 2]
        assert f"returned {label}" in err_a or "discarded" in err_a, err_a
    for k in ("status", "t_end", "steps", "events", "metrics_partial", "metrics_up_to_t"):
        assert str(run_c.get(k)).replace(str(tmp_path / "compiled"), "OUT") == \
            str(run_a.get(k)).replace(str(tmp_path / "interpreted"), "OUT"), k
    assert run_c["backend"]["backend"] == "compiled"
    assert rows_c.shape == rows_a.shape
    np.testing.assert_allclose(rows_c, rows_a, rtol=TOL, atol=TOL)
    assert met_c.keys() == met_a.keys()
    np.testing.assert_allclose(met_c["z_end"], met_a["z_end"], rtol=TOL, atol=TOL)


# ---------------------------------------------------------------- typed ports
def test_ports_of_every_type_convert_as_in_the_interpreted_loop(test_fmus, tmp_path):
    """The feedthrough FMUs of test_typed_fmus (every FMI 2 and FMI 3 type, discrete inputs
    switching at 0.25 s: input events in model exchange) give the same values compiled."""
    from .test_typed_fmus import FT2, FT3, feedthrough_diagram
    for stem, io in (("feedthrough", FT2), ("feedthrough_fmi3", FT3)):
        extra = ["label_len"] + (["blob_len", "blob_sum", "big_out"] if io is FT3 else [])
        for kind in ("me", "cs"):
            text = feedthrough_diagram(test_fmus[stem], kind, io, extra)
            a, c = both(lambda ov: load_text(text, "ft.yaml", ov))
            assert c.events == a.events
            assert_same(a, c, tol=0.0)


def test_a_bad_value_into_a_typed_input_is_refused_alike(test_fmus, tmp_path):
    from .test_typed_fmus import BAD, bad_diagram
    for stem, var, port, value, msg in BAD:
        for kind in ("me", "cs"):
            path = tmp_path / f"{stem}-{var}-{kind}"
            path.mkdir()
            got = cli_both(path, bad_diagram(test_fmus[stem], kind, var, port, value))
            (rc_a, err_a, run_a, rows_a, _), (rc_c, err_c, run_c, rows_c, _) = \
                got["interpreted"], got["compiled"]
            assert rc_a == rc_c == 1 and msg in err_a and err_c == err_a
            assert (run_c["t_end"], run_c["steps"]) == (run_a["t_end"], run_a["steps"])
            np.testing.assert_array_equal(rows_c, rows_a)


# ---------------------------------------------------------------- crashes
@pytest.mark.parametrize("kind,mode,how", [("cs", 1, "SIGSEGV"), ("me", 1, "SIGSEGV"),
                                           ("cs", 2, 3)])
def test_a_crash_inside_compiled_code_is_supervised_as_ever(built_fmus, tmp_path, kind, mode,
                                                            how):
    from .test_supervised import CRASH_T, LOST, diagram, read_rows
    fmu = built_fmus["crashing_robot"]
    f = tmp_path / "d.yaml"
    f.write_text(diagram(fmu, kind, mode))
    runs = {}
    for backend in ("interpreted", "compiled"):
        out = tmp_path / backend
        rc, stdout, stderr = fmuloop("run", f, "--out", out, "--no-plots", "--backend", backend)
        assert rc == 1 and stdout == "" and "Traceback" not in stderr
        runs[backend] = (json.loads((out / "run.json").read_text()), read_rows(out /
                                                                              "signals.csv"))
    (ra, (ha, da)), (rb, (hc, dc)) = runs["interpreted"], runs["compiled"]
    for k in ("status", "signal", "exit_code", "fmu_blocks", "metrics_partial"):
        assert rb[k] == ra[k], k
    assert hc == ha
    # every completed step, as from the interpreted loop (the compiled one writes its rows in
    # place into the shared chunk: none is lost inside a chunk)
    t = dc[:, 0]
    assert CRASH_T - LOST <= t[-1] <= CRASH_T + 1e-12, (t[-1], LOST)
    assert len(dc) == len(da) and t[-1] == da[-1, 0], (t[-1], da[-1, 0])
    assert rb["t_end"] == ra["t_end"] == pytest.approx(t[-1], abs=1e-12)
    n = min(len(da), len(dc))
    np.testing.assert_allclose(dc[:n], da[:n], rtol=TOL, atol=TOL)
    if how == "SIGSEGV":      # the innermost Python frame: the compiled loop's, not a block's
        frames = [ln for ln in rb["fault_traceback"] if ln.strip().startswith("File ")]
        assert "compiled/loop.py" in frames[0], frames
        assert not any("block_" in ln for ln in frames), frames
