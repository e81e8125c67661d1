"""Table 4-1 (RMS velocity estimation error, rad/s) from diagrams/ch4_observer.yaml at 60 and
50 dB with the diagram's seed: the relations of the dissertation, in bands around the numbers
this implementation measured (seed 1, rk4, 1 ms).

Dissertation (one number per cell, 50 dB caption, 60 dB in the text):
    central difference 66.2682 / 8.1608, [1] 0.1780 / 0.0565, [2] 0.1040 / 0.0538,
    proposed 0.1309 / 0.0504 (transient 0-1 s / steady 1-10 s).
Our central difference is far smaller than the paper's (0.25 rad/s at 60 dB): its error is
sqrt(2) sigma / (2 T) with sigma = sqrt(0.125) 10^(-SNR/20); the paper's 8.16 needs ~30 dB.
"""
from pathlib import Path

import numpy as np
import pytest

DIAGRAM = Path(__file__).resolve().parents[2] / "diagrams" / "ch4_observer.yaml"
EST = ("central_difference", "xian", "high_gain", "dnn")

# measured per link [link 1, link 2] (seed 1): (transient, steady)
MEASURED = {
    60: {"central_difference": ([0.2477, 0.2740], [0.2485, 0.2619]),
         "xian": ([0.0252, 0.1294], [0.0334, 0.0385]),
         "high_gain": ([0.0397, 0.1067], [0.0329, 0.0500]),
         "dnn": ([0.0298, 0.1223], [0.0299, 0.0395])},
    50: {"central_difference": ([0.7832, 0.8664], [0.7857, 0.8280]),
         "xian": ([0.0347, 0.1508], [0.0403, 0.0842]),
         "high_gain": ([0.0413, 0.1317], [0.0346, 0.0892]),
         "dnn": ([0.0415, 0.1517], [0.0413, 0.1012])},
}


# Table 4-1 with one number per cell: the RMS of the error norm, (transient, steady), seed 1
MEASURED_NORM = {
    60: {"central_difference": (0.3694, 0.3610), "xian": (0.1318, 0.05098),
         "high_gain": (0.1139, 0.05989), "dnn": (0.1266, 0.04857)},
    50: {"central_difference": (1.168, 1.141), "xian": (0.1547, 0.09332),
         "high_gain": (0.1380, 0.09571), "dnn": (0.1573, 0.1095)},
}


@pytest.fixture(scope="module", params=[60, 50])
def table(request, shared_run):
    snr = request.param          # 60 dB: the run the compiled equivalence test checks too
    m = shared_run(DIAGRAM, [f"blocks.noise.params.snr_db={snr}"]).metrics
    return snr, {e: (np.array(m[f"rms_transient.{e}"]), np.array(m[f"rms_steady.{e}"]))
                 for e in EST}, m


pytestmark = pytest.mark.slow


def test_numbers_within_bands(table):
    snr, t, _ = table
    for e in EST:
        for got, want in zip(t[e], MEASURED[snr][e]):
            assert np.allclose(got, want, rtol=0.15), (snr, e, got, want)


def test_central_difference_is_clearly_worst(table):
    snr, t, _ = table
    cd_tr, cd_st = t["central_difference"]
    for e in ("xian", "high_gain", "dnn"):
        tr, st = t[e]
        assert np.all(cd_st > 5 * st), (snr, e)
        assert np.all(cd_tr > 1.8 * tr), (snr, e)         # link 2 transient: ~2.1x at 60 dB


def test_observers_within_a_small_factor(table):
    snr, t, _ = table
    for k in (0, 1):                                      # transient, steady
        cells = np.array([t[e][k] for e in ("xian", "high_gain", "dnn")])
        assert np.all(cells.max(0) < 2.0 * cells.min(0)), (snr, k, cells)


def test_dnn_steady_state_lowest_or_close(table):
    """60 dB: DNN lowest on link 1 and within 3% on link 2 (paper: lowest). 50 dB: DNN is ~20%
    above the best on both links with this seed (a deviation from the paper, see report)."""
    snr, t, _ = table
    best = np.min([t[e][1] for e in ("xian", "high_gain")], axis=0)
    tol = 1.10 if snr == 60 else 1.30
    assert np.all(t["dnn"][1] <= tol * best), (snr, t["dnn"][1], best)


def test_weight_drift_is_reported(table):
    snr, _, m = table
    parts = [m[f"drift.{k}"] for k in ("W_f", "V_f", "W_g", "V_g")]
    assert m["drift.weights"] == pytest.approx(np.sqrt(np.sum(np.square(parts))), rel=1e-9)
    # measured: 0.070 at 60 dB, 0.73 at 50 dB (mostly W_g: noise in u drives it)
    assert 0.0 < m["drift.weights"] < 3.0


def test_norm_cells_are_the_hypot_of_the_per_link_cells_and_within_bands(table):
    """rms_norm = sqrt(mean ||e||^2) = hypot of the per-link RMS over the same samples."""
    snr, t, m = table
    for e in EST:
        tr, st = m[f"rms_transient_norm.{e}"], m[f"rms_steady_norm.{e}"]
        assert tr == pytest.approx(np.hypot(*t[e][0]), rel=1e-12)
        assert st == pytest.approx(np.hypot(*t[e][1]), rel=1e-12)
        assert np.allclose([tr, st], MEASURED_NORM[snr][e], rtol=0.05), (snr, e, tr, st)
    # 60 dB: the DNN has the lowest steady-state norm, as in the paper (0.0504)
    if snr == 60:
        best = min(m[f"rms_steady_norm.{e}"] for e in EST)
        assert m["rms_steady_norm.dnn"] == best
