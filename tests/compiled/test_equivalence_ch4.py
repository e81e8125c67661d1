"""The network blocks of Chapters 3 and 4 compute the same in both backends (every logged
signal and metric to 1e-10): the bundled studies over their full runs (Figure 3-2, 8 s; the
Chapter 4 study, 10 s), and a diagram of the variants they do not use (tanh, order 3 with its
chain filter, frozen weights, projections active in the metrics of unequal diagonal and of full
gains, the other velocity outputs of [1] and [2], the output-feedback filter, and Chapter 6's
delay observer and predictor-PD law)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fmuloop.runner.app.api import load_diagram, load_text

from .diagrams import NN_BLOCKS
from .test_equivalence import assert_same, run_both

ROOT = Path(__file__).resolve().parents[2]


def test_ch4_study_full_run_agrees(shared_run):
    path = ROOT / "diagrams" / "ch4_observer.yaml"       # the interpreted run of Table 4-1
    a, c = run_both(lambda ov: load_diagram(path, ov),
                    shared_run(path, ["simulation.backend=interpreted"]))
    assert len(a.t) == 10001
    assert_same(a, c)
    # the run is the study: the DNN observer's steady-state error of the diagram's comments
    assert a.metrics["rms_steady_norm.dnn"] == pytest.approx(0.0486, abs=5e-4)


def test_figure_3_2_full_run_agrees(shared_run):
    path = ROOT / "diagrams" / "ch3_identifier_rise.yaml"   # test_ch3.py's run at 1 ms
    a, c = run_both(lambda ov: load_diagram(path, ov),
                    shared_run(path, ["simulation.backend=interpreted"]))
    assert len(a.t) == 8001
    assert_same(a, c)
    assert a.metrics["rms_identification"][0] == pytest.approx(0.0336, abs=5e-4)


@pytest.fixture(scope="module")
def nn_blocks():
    return run_both(lambda ov: load_text(NN_BLOCKS, "nn_blocks.yaml", ov))


def test_network_block_variants_agree(nn_blocks):
    a, c = nn_blocks
    assert_same(a, c)


def columns(res, prefix: str) -> np.ndarray:
    return np.column_stack([v for k, v in res.signals.items() if k.startswith(prefix)])


def test_the_projections_were_active(nn_blocks):
    """W_g1 of the observer (entries 32-41 of dnn.weights) passes its bound 0.9, the
    identifier's W_hat and V_hat their bounds 0.25 and 0.24, each staying within the boundary
    layer (+10 %); the frozen order-3 observer's weights never move."""
    a, c = nn_blocks
    for w, bound in ((c.signals["dnn.weights"][:, 32:42], 0.9),
                     (columns(c, "ident.W_hat"), 0.25), (columns(c, "ident.V_hat"), 0.24)):
        norms = np.linalg.norm(w, axis=1)
        assert norms[0] < bound < norms.max() < 1.1 * bound
    w3 = c.signals["dnn3.weights"]
    assert np.array_equal(w3, np.broadcast_to(w3[0], w3.shape))
