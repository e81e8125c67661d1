"""The Chapter 5 blocks in both backends: the output-feedback loop (encoder, ofb filter, DNN
OFB observer, OFB controller, held torque) and the PID comparison agree to 1e-10 (the bundled
diagrams over 0.5 s in test_bundled_diagrams.py; here 2 s of the OFB loop, bit for bit, with
the native plant and with the robot FMU in model exchange), and a nominal model whose M(q) is
singular stops both with the same error (the compiled kernel reports the status, the block's
Python method words the error).

Bit for bit, since the loop's sgn terms grow an ulp to 3.6e-10 over the full 20 s: the sums
(``dot_into``, ``inner``) and the sigmoid round alike in both forms of kernelops.py, and the
interpreted master steps a model-exchange FMU with h, as the compiled loop does."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from fmuloop.blocks.kernelops import dot_into, inner, sigmoid_into
from fmuloop.errors import FmuloopError
from fmuloop.runner.app.api import load_diagram, run_diagram

from .test_equivalence import assert_same, run_both

DIAGRAMS = Path(__file__).resolve().parents[2] / "diagrams"
OFB = DIAGRAMS / "ch5_ofb.yaml"


def assert_bit_for_bit(a, c):
    assert_same(a, c)
    for k in a.signals:
        assert np.array_equal(a.signals[k], c.signals[k]), k


def test_ofb_loop_agrees_over_2_s_bit_for_bit():
    a, c = run_both(lambda ov: load_diagram(OFB, ["simulation.stop_time=2", *ov]))
    assert len(a.t) == 2001
    assert_bit_for_bit(a, c)


def test_ofb_loop_with_the_me_robot_fmu_agrees_bit_for_bit(tmp_path_factory):
    """Model exchange: the master's event-aware step. (t + h) - t first differs from h at
    t = 8 ms, so 0.3 s shows a step of another length at once."""
    if shutil.which("gcc") is None:
        pytest.skip("no C compiler (gcc) on PATH: cannot build the robot FMU")
    from fmuloop.fmus.build import build
    fmu = build("two_link_robot", tmp_path_factory.mktemp("fmu"))[0]
    sets = [f"blocks.plant.path={fmu}", "blocks.plant.kind=me", "plots=[]",
            "simulation.stop_time=0.3"]
    a, c = run_both(lambda ov: load_diagram(DIAGRAMS / "ch5_ofb_fmu.yaml", sets + ov))
    assert len(a.t) == 301
    assert_bit_for_bit(a, c)


def test_sums_and_sigmoid_are_the_same_numbers_in_both_forms():
    """dot_into (matrix-vector, vector-matrix, matrix-matrix), inner (1-D, 2-D) and the
    sigmoid, CPython against numba on the same arrays: equal bit for bit (sign of zero
    included), on products of magnitudes 1e-8 to 1e8 whose sums depend on their order."""
    pytest.importorskip("numba")
    from numba import njit

    import fmuloop.runner.engine.compiled.jit  # noqa: F401  (registers the numba forms)

    @njit
    def dots(A, x, B, o1, o2, o3):
        dot_into(A, x, o1)
        dot_into(x, B, o2)
        dot_into(A, B, o3)
        return inner(A, A), inner(x, x)

    @njit
    def sig(x, out):
        sigmoid_into(x, out)

    rng = np.random.default_rng(3)
    for _ in range(300):
        r, n, c = rng.integers(1, 12, 3)
        A = rng.standard_normal((r, n)) * 10.0 ** rng.integers(-8, 9, (r, n))
        x = rng.standard_normal(n) * 10.0 ** rng.integers(-8, 9, n)
        B = rng.standard_normal((n, c))
        outs = [[np.empty(r), np.empty(c), np.empty((r, c))] for _ in range(2)]
        got = dots(A, x, B, *outs[0])
        dot_into(A, x, outs[1][0])
        dot_into(x, B, outs[1][1])
        dot_into(A, B, outs[1][2])
        assert got == (inner(A, A), inner(x, x))
        for g, w in zip(*outs):
            np.testing.assert_array_equal(g, w)
    z, zo = -np.zeros((1, 3)), [np.ones(1), np.ones(1)]
    dots(z, np.ones(3), np.ones((3, 1)), zo[0], np.empty(1), np.empty((1, 1)))
    dot_into(z, np.ones(3), zo[1])
    assert np.signbit(zo[0][0]) and np.signbit(zo[1][0])          # -0.0 in both
    x = np.concatenate([rng.normal(0.0, 20.0, 5000),
                        [-800.0, -745.0, -40.0, -0.0, 0.0, 40.0, 800.0, -np.inf, np.inf]])
    got, want = np.empty_like(x), np.empty_like(x)
    sig(x, got)
    with np.errstate(over="ignore"):
        sigmoid_into(x, want)
    np.testing.assert_array_equal(got, want)


def test_a_singular_nominal_model_stops_both_backends_alike():
    """p1 = 0.4 (with p2 = 0.196, p3 = 0.242): det M = p1 p2 - p2^2 - p3^2 cos^2 q2 < 0 for
    |q2| < 0.595 rad, so at q2(0) = 0."""
    msgs = []
    for backend in ("interpreted", "compiled"):
        d = load_diagram(OFB, ["simulation.stop_time=0.01", "parameters.p1=0.4",
                               "blocks.plant.params.p1=3.473", f"simulation.backend={backend}"])
        with pytest.raises(FmuloopError) as ei:
            run_diagram(d, out_dir=None, plots=False)
        msgs.append(str(ei.value))
    assert msgs[0] == msgs[1]
    assert "parameter 'p1'" in msgs[0] and "makes the nominal M(q) singular" in msgs[0] \
        and "q2 = 0 rad, t = 0 s" in msgs[0], msgs[0]
