"""Plots and diagram drawing write real PNGs; plot validation names the missing log entry."""
from __future__ import annotations

import numpy as np
import pytest

from fmuloop.runner.results.drawing import draw_diagram
from fmuloop.runner.results.placement import back_edges, place_builtin
from fmuloop.runner.results.routing import block_size
from fmuloop.errors import DiagramError
from fmuloop.runner.results.plots import amplitude_spectrum, check_plots, make_plots, signal_lookup

PNG = b"\x89PNG\r\n\x1a\n"
LOGGED = ["plant.q[0]", "plant.q[1]", "ref.q[0]", "ref.q[1]", "obs.xhat2[0]", "obs.xhat2[1]"]


def _data(n=20001, h=1e-3):
    t = np.arange(n) * h
    q = np.column_stack([0.5 * np.sin(2 * t) + 0.3 * np.sin(2 * np.pi * 5 * t), np.cos(t)])
    return t, {"plant.q": q, "ref.q": np.column_stack([0.5 * np.sin(2 * t), np.cos(t)]),
               "obs.xhat2": q * 1.01}


SPEC = [{"file": "tracking.png", "title": "Tracking errors", "panels": [
    {"signals": ["plant.q[0]"], "reference": ["ref.q[0]"], "ylabel": "e1 (rad)",
     "title": "Link 1"},
    {"signals": ["plant.q"], "reference": ["ref.q"], "scale": 57.3, "labels": ["e1", "e2"]},
    {"kind": "spectrum", "signals": ["obs.xhat2[0]"], "ylabel": "|X(f)|", "window": [1, 10],
     "fmax": 20}]}]


def test_make_plots_writes_pngs(tmp_path):
    t, sig = _data()
    paths = make_plots(SPEC + [{"file": "sub/x.png", "panels": [{"signals": "obs.xhat2"}]}],
                       t, sig, tmp_path)
    assert [p.name for p in paths] == ["tracking.png", "x.png"]
    for p in paths:
        data = p.read_bytes()
        assert data[:8] == PNG and len(data) > 10_000
    assert not list(tmp_path.rglob("*.part"))


def test_make_plots_with_lookup_of_partial_port(tmp_path):
    t, _ = _data(200)
    cols = ["plant.x[2]", "plant.x[3]"]
    sig = {"plant.x": np.column_stack([t, 2 * t])}
    look = signal_lookup(cols, sig)
    np.testing.assert_array_equal(look("plant.x[3]")[:, 0], 2 * t)
    np.testing.assert_array_equal(look("plant.x[2:4]"), sig["plant.x"])
    with pytest.raises(KeyError):
        look("plant.x[0]")
    (p,) = make_plots([{"file": "a.png", "panels": [{"signals": ["plant.x[3]"]}]}], t, look,
                      tmp_path)
    assert p.read_bytes()[:8] == PNG


def test_amplitude_spectrum_peak():
    t, sig = _data()
    w = t >= 1.0
    f, amp = amplitude_spectrum(t[w], sig["plant.q"][w, 0] - sig["ref.q"][w, 0])
    k = int(np.argmax(amp[:, 0]))
    assert f[k] == pytest.approx(5.0, abs=0.1)
    assert amp[k, 0] == pytest.approx(0.3, rel=0.05)


def test_check_plots_accepts_logged_signals():
    check_plots(SPEC, LOGGED, stop_time=20.0)


@pytest.mark.parametrize("panel, match", [
    ({"signals": ["obs.xhat[0]"]}, "add it .*to `log:`"),
    ({"signals": ["plant.q[2]"]}, "not logged"),
    ({"signals": ["plant.q"], "reference": ["ctrl.u"]}, "'ctrl.u' is plotted but not logged"),
    ({"signals": ["plant.q[0]", "plant.q[1]"], "reference": ["ref.q[0]"] * 3}, "one per signal"),
    ({"signals": ["plant.q[0]"], "kind": "bode"}, "expected 'time' or 'spectrum'"),
    ({"signals": ["plant.q[0]"], "colour": "red"}, "unknown key"),
    ({"signals": ["plant.q[0]"], "window": [0, 50]}, "outside the run"),
])
def test_check_plots_errors(panel, match):
    with pytest.raises(DiagramError, match=match):
        check_plots([{"file": "a.png", "panels": [panel]}], LOGGED, stop_time=20.0)


def test_check_plots_file_name():
    with pytest.raises(DiagramError, match="PNG"):
        check_plots([{"file": "a.pdf", "panels": [{"signals": ["plant.q"]}]}], LOGGED)


BLOCKS = {"ref": ("trajectory", [], ["q", "dq", "x"]),
          "ctrl": ("pd_controller", ["q_d", "q", "dq"], ["u"]),
          "plant": ("two_link_robot", ["u", "tau_d"], ["x", "q", "dq"]),
          "noise": ("white_noise", [], ["y"]),
          "obs": ("dnn_observer", ["y", "u"], ["xhat", "xhat2"]),
          "filt": ("dynamic_filter", ["xtilde"], ["eta", "xtilde_f"]),
          "delay": ("delay_line", ["u"], ["y"]),
          "scope": ("sink", ["a", "b"], [])}
WIRES = [("ref", "q", "ctrl", "q_d", ""), ("plant", "x", "ctrl", "q", "[0:2]"),
         ("obs", "xhat2", "ctrl", "dq", ""), ("ctrl", "u", "plant", "u", ""),
         ("noise", "y", "plant", "tau_d", ""), ("plant", "q", "obs", "y", ""),
         ("ctrl", "u", "delay", "u", ""), ("delay", "y", "obs", "u", ""),
         ("obs", "xhat", "filt", "xtilde", ""), ("filt", "eta", "scope", "a", ""),
         ("ref", "x", "scope", "b", "")]


def test_layout_layers_and_feedback():
    edges = [(a, b) for a, _, b, _, _ in WIRES]
    back = back_edges(list(BLOCKS), edges)
    assert back == {("plant", "ctrl"), ("obs", "ctrl")}
    sizes = {n: block_size(n, *b) for n, b in BLOCKS.items()}
    layer = place_builtin(list(BLOCKS), edges, sizes).column
    assert layer["ref"] < layer["ctrl"] < layer["plant"] < layer["obs"] < layer["filt"]
    for a, _, b, _, _ in WIRES:
        if (a, b) not in back:
            assert layer[a] < layer[b]


def test_draw_diagram_writes_png(tmp_path):
    p = draw_diagram(BLOCKS, WIRES, tmp_path / "diagram.png", title="robot loop")
    data = p.read_bytes()
    assert data[:8] == PNG and len(data) > 20_000
    (tmp_path / "self.png").unlink(missing_ok=True)
    p2 = draw_diagram({"int": ("integrator", ["u"], ["y"])}, [("int", "y", "int", "u", "")],
                      tmp_path / "self.png")
    assert p2.read_bytes()[:8] == PNG
    assert sorted(q.name for q in tmp_path.iterdir()) == ["diagram.png", "self.png"]
