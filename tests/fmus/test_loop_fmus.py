"""Algebraic loops through FMU ports: two direct-feedthrough FMUs built from C (csrc/affine.c,
y = a u + b + c t), one co-simulation and one model exchange, wired output to input in a loop,
against the loop's closed form; and a loop of an FMU with native blocks."""
from __future__ import annotations

import numpy as np
import pytest

from fmuloop.runner.app.api import load_diagram, run_diagram

from .conftest import typed_fmus_module


def _affine(name: str) -> dict:
    m = typed_fmus_module()
    return {"name": name, "source": "affine.c", "variables": [
        m._io("a", "Float64", "parameter", "fixed", start=1.0),
        m._io("b", "Float64", "parameter", "fixed", start=0.0),
        m._io("c", "Float64", "parameter", "fixed", start=0.0),
        m._io("u", "Float64", "input", "continuous", start=0.0),
        m._io("y", "Float64", "output", "continuous", depends=["u"])]}


@pytest.fixture(scope="module")
def affine(tmp_path_factory) -> dict:
    """The affine FMU for FMI 2.0 and 3.0: {"2.0": path, "3.0": path}."""
    out = tmp_path_factory.mktemp("affine")
    build = typed_fmus_module().build_test_fmu
    return {v: build(_affine("affine"), v, out) for v in ("2.0", "3.0")}


def fmu(path, kind: str, a: float, b: float, c: float) -> dict:
    return {"type": "fmu", "path": str(path), "kind": kind, "inputs": {"u": "u"},
            "outputs": {"y": "y"}, "start": {"a": a, "b": b, "c": c}}


P1, P2 = (0.5, 1.0, 2.0), (-3.0, 0.25, -1.0)       # (a, b, c): loop gain a1 a2 = -1.5


def closed_form(t):
    (a1, b1, c1), (a2, b2, c2) = P1, P2
    y1 = (a1 * (b2 + c2 * t) + b1 + c1 * t) / (1.0 - a1 * a2)
    return y1, a2 * y1 + b2 + c2 * t


@pytest.mark.parametrize("version,kinds", [("2.0", ("cs", "me")), ("2.0", ("me", "cs")),
                                           ("3.0", ("me", "me"))])
def test_loop_of_two_feedthrough_fmus_is_its_closed_form(affine, version, kinds):
    d = {"simulation": {"stop_time": 0.2, "step": 0.01},
         "blocks": {"f1": fmu(affine[version], kinds[0], *P1),
                    "f2": fmu(affine[version], kinds[1], *P2)},
         "connections": ["f1.y -> f2.u", "f2.y -> f1.u"], "log": ["f1.y", "f2.y"]}
    res = run_diagram(load_diagram(d), supervise=False)
    y1, y2 = closed_form(res.t)
    assert np.max(np.abs(res.signals["f1.y"][:, 0] - y1)) < 1e-12
    assert np.max(np.abs(res.signals["f2.y"][:, 0] - y2)) < 1e-12
    (info,) = res.solve["algebraic_loops"]
    assert info["jacobian"] == "finite differences" and info["unknowns"] == 1
    assert info["max_iterations_per_solve"] <= 3


def test_loop_of_an_fmu_and_native_blocks_runs_supervised_and_validates(affine, tmp_path):
    """y = a u + b + c t with u = sin(t) - 2 y (a sum and a gain): y = (a sin t + b + c t) /
    (1 + 2 a); the run is supervised (an FMU block) and writes the loop into run.json."""
    a, b, c = 0.75, 0.5, 1.0
    d = {"simulation": {"stop_time": 0.5, "step": 0.01},
         "blocks": {"src": {"type": "sine"},
                    "s": {"type": "sum", "params": {"signs": "+-"}},
                    "g": {"type": "gain", "params": {"k": 2.0}},
                    "f": fmu(affine["2.0"], "cs", a, b, c)},
         "connections": ["src.y -> s.in1", "s.y -> f.u", "f.y -> g.u", "g.y -> s.in2"],
         "log": ["f.y"]}
    res = run_diagram(load_diagram(d), tmp_path / "out", plots=False)
    want = (a * np.sin(res.t) + b + c * res.t) / (1.0 + 2.0 * a)
    assert np.max(np.abs(res.signals["f.y"][:, 0] - want)) < 1e-8     # the CSV's digits
    import json
    info = json.loads((tmp_path / "out" / "run.json").read_text())["algebraic_loops"]
    assert info[0]["tear"] == ["s.y"] and info[0]["solves"] >= len(res.t)   # + the t0 passes
