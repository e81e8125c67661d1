"""The compiled backend computes what the interpreted one does: every logged signal and every
metric agree to 1e-10 (absolute, relative where values exceed 1) over the full run, for the
bundled pd_robot diagram and for a diagram holding every block type that has kernels (noise
with the same seed, sampled blocks at three periods, a growing delay line, RISE with
trajectory expressions, all static blocks)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fmuloop.blocks.registry import all_block_types
from fmuloop.runner.app.api import load_diagram, load_text, run_diagram

from .diagrams import ALL_BLOCKS

ROOT = Path(__file__).resolve().parents[2]
PHASE1 = ("plants", "sources", "mathops", "linear", "sinks", "estimators", "noise",
          "controllers", "delays")


def run_both(load, interpreted=None):
    """Run a diagram with both backends; return (interpreted, compiled) results.
    ``interpreted``: the interpreted run of the same diagram, already made (``shared_run``)."""
    out = []
    for backend in ("interpreted", "compiled"):
        res = interpreted if backend == "interpreted" and interpreted is not None else \
            run_diagram(load([f"simulation.backend={backend}"]), out_dir=None, plots=False)
        assert res.backend["backend"] == backend, res.backend
        out.append(res)
    return out


def assert_same(a, c, tol=1e-10):
    assert np.array_equal(a.t, c.t)
    assert a.signals.keys() == c.signals.keys()
    for k in a.signals:
        x, y = a.signals[k], c.signals[k]
        err = np.max(np.abs(x - y) / np.maximum(1.0, np.abs(x)))
        assert err <= tol, f"{k}: {err:.3g}"
    for k, v in a.metrics.items():
        if v is None:                     # a window past the end of a shortened run
            assert c.metrics[k] is None, k
            continue
        np.testing.assert_allclose(c.metrics[k], v, rtol=tol, atol=tol, err_msg=k)


@pytest.fixture(scope="module")
def all_blocks():
    return run_both(lambda ov: load_text(ALL_BLOCKS, "all_blocks.yaml", ov))


def test_pd_robot_full_run_agrees():
    a, c = run_both(lambda ov: load_diagram(ROOT / "diagrams" / "pd_robot.yaml", ov))
    assert len(a.t) == 10001 and a.t[-1] == pytest.approx(10.0)
    assert_same(a, c)
    # bit for bit: both add the RK4 stages up in the same order (no BLAS dot in either)
    for k in a.signals:
        assert np.array_equal(a.signals[k], c.signals[k]), k
    # the run is not trivial: the metrics are the known ones of the diagram
    assert a.metrics["q_final"] == pytest.approx([0.149396, 0.228748], abs=1e-6)


def test_integer_powers_of_time_expressions_agree_bit_for_bit():
    """``t**3`` is libm's pow in CPython but repeated multiplication in numba unless written
    as math.pow (the Chapter 5 reference differed by an ulp at 1 in 4 steps); squares as
    b*b, which LLVM makes of pow(b, 2) too."""
    text = """\
simulation: {stop_time: 2, step: 1.0e-3, solver: rk4}
blocks:
  ref: {type: trajectory, params: {q: ["sin(1.5*t)*(1 - exp(-0.01*t**3))", "(t + 1)**(-2) + t**2 - t**5"]}}
log: [ref.q, ref.dq, ref.ddq]
"""
    a, c = run_both(lambda ov: load_text(text, "powers.yaml", ov))
    for k in a.signals:
        assert np.array_equal(a.signals[k], c.signals[k]), k


def test_every_phase1_block_type_agrees(all_blocks):
    a, c = all_blocks
    types = {b["type"] for b in load_text(ALL_BLOCKS, "x.yaml").data["blocks"].values()}
    wanted = {name for name, cls in all_block_types().items()
              if cls.__module__.rsplit(".", 1)[-1] in PHASE1}
    assert types == wanted
    assert_same(a, c)


def test_noise_draws_the_same_numbers(all_blocks):
    """The noise added at each 2 ms hit, y - x, is the same sequence in both backends (and
    has the standard deviation the SNR asks for: sqrt(0.125) 10^(-40/20) = 3.5e-3 rad)."""
    a, c = all_blocks
    hits = np.flatnonzero(np.isclose(np.mod(a.t + 1e-9, 0.002), 1e-9, atol=1e-7))
    na = a.signals["noise.y"][hits] - a.signals["plant.x"][hits, :2]
    nc = c.signals["noise.y"][hits] - c.signals["plant.x"][hits, :2]
    assert len(hits) == 751
    np.testing.assert_allclose(nc, na, rtol=0, atol=1e-12)
    assert np.std(na) == pytest.approx(np.sqrt(0.125) * 1e-2, rel=0.1)


def test_delay_line_grew_and_delays(all_blocks):
    """tau = 5 + 20 t ms outgrows the first history (16 + 2*5 slots) before t = 1.5 s, so the
    compiled loop handed accept to Python and resumed; the output is the input tau ago."""
    a, c = all_blocks
    t, u, ud = c.t, c.signals["ctrl.u"], c.signals["delay.u_tau"]
    k = len(t) - 1
    tau = 1e-3 * (5 + 20 * t[k])
    assert int(np.ceil(tau / 1e-3)) + 4 >= 26
    np.testing.assert_allclose(ud[k], [np.interp(t[k] - tau, t, u[:, j]) for j in range(2)],
                               rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("blocks, what", [
    # the state overflows to +inf (no NaN anywhere: x' = 1000 x from 1e300)
    ("sys: {type: state_space, params: {A: [[1000.0]], B: [[0.0]], x0: [1.0e+300]}}",
     "state x[0]"),
    # an output overflows to -inf while every state stays finite
    ("sys: {type: gain, params: {k: [-1.0e+308]}}", "output y[0]")])
def test_a_first_inf_is_caught_as_nan_is(blocks, what):
    """The finiteness check sees an infinity that no NaN accompanies, in a state or only in an
    output, at the same step and naming the same place in both backends."""
    from fmuloop.errors import NonFiniteError

    text = ("simulation: {stop_time: 0.1, step: 1.0e-3, solver: rk4}\n"       # c: 0, then 10
            "blocks:\n  c: {type: step, params: {time: 0.005, before: 0, after: [10.0], n: 1}}\n"
            f"  {blocks}\n"
            "connections:\n  - c.y -> sys.u\nlog: [sys.y]\n")
    early = run_diagram(load_text(text, overrides=["simulation.backend=compiled",
                                                   "simulation.stop_time=0.002"]),
                        out_dir=None, plots=False)
    assert early.backend["backend"] == "compiled", early.backend     # before it diverges
    errs = []
    for backend in ("interpreted", "compiled"):
        with pytest.raises(NonFiniteError) as ei:
            run_diagram(load_text(text, overrides=[f"simulation.backend={backend}"]),
                        out_dir=None, plots=False)
        errs.append(ei.value)
    a, c = errs
    assert (a.block, a.what, a.t) == (c.block, c.what, c.t) and a.what == what
    assert a.t == pytest.approx(0.013 if what.startswith("state") else 0.005)


def test_chunks_skip_the_dispatcher_with_the_same_results(monkeypatch):
    """The loop calls its machine code's entry point for the argument types (no typing of the
    arguments per chunk; a Python accept, where the delay line grows, runs inside a chunk): the
    same rows and metrics bit for bit as every chunk through the dispatcher."""
    from fmuloop.runner.engine.compiled import loop

    def run():
        return run_diagram(load_text(ALL_BLOCKS, "all_blocks.yaml",
                                     ["simulation.backend=compiled"]), out_dir=None,
                           plots=False)
    monkeypatch.setattr(loop, "CHUNK", 128)           # many chunks, some after an accept
    calls = []
    real_call = loop.CompiledMaster._call

    def call(self, fn, *args):
        if self._chunk is not None:                    # not the cache's warm-up call
            calls.append(fn is self._chunk)
        return real_call(self, fn, *args)
    monkeypatch.setattr(loop.CompiledMaster, "_call", call)
    direct = run()
    assert len(calls) > 5 and not any(calls)
    monkeypatch.setattr(loop.CompiledMaster, "_entry", lambda self: self._chunk)
    calls.clear()
    typed = run()
    assert len(calls) > 5 and all(calls)
    assert np.array_equal(direct.t, typed.t)
    for k in typed.signals:
        assert np.array_equal(direct.signals[k], typed.signals[k], equal_nan=True), k
    assert direct.metrics == typed.metrics
