"""Tables 6-1 and 6-2 (diagrams/ch6_table6_1.yaml, ch6_table6_2.yaml on ch6_delay.yaml, whose
gains were tuned on the 2 sin(t/10) + 10 ms row only, and on ch6_delay_fit_all.yaml, whose
gains were tuned on all four rows at once): the trends the paper shows that this loop
reproduces, the ones it does not (with the runs that show why: the delay margin of
studies/ch6_delay_margin.py), and bands around the numbers measured with the committed gains
(seed 1, RK4 at 1 ms, 20 s)."""
from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

from fmuloop.runner.app.sweep import check_variants, load_sweep, run_sweep

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]
DIAGRAM = str(ROOT / "diagrams" / "ch6_delay.yaml")
FIT = str(ROOT / "diagrams" / "ch6_delay_fit_all.yaml")
CELLS = ("rms_tracking", "rms_estimation")

#: measured (tracking link 1, 2 in deg; estimation link 1, 2 in deg/s)
TABLE_6_1 = {"2 sin(t/10) + 5": [0.164432, 0.313027, 0.048741, 0.159119],
             "2 sin(t/10) + 10": [0.229314, 0.345922, 0.048872, 0.159829],
             "5 sin(t/2) + 10": [0.216395, 0.337632, 0.048847, 0.159788],
             "5 sin(t/2) + 20": [0.345312, 0.403904, 0.049110, 0.161416]}
TABLE_6_2 = {"-30% magnitude": [0.229328, 0.345924, 0.048904, 0.159843],
             "-10% magnitude": [0.229319, 0.345923, 0.048882, 0.159834],
             "0% magnitude": [0.229314, 0.345922, 0.048872, 0.159829],
             "10% magnitude": [0.229310, 0.345922, 0.048861, 0.159825],
             "30% magnitude": [0.229300, 0.345921, 0.048839, 0.159816],
             "10% offset": [0.229292, 0.345927, 0.048805, 0.159762],
             "30% offset": [0.229247, 0.345936, 0.048672, 0.159622],
             "10% magnitude, 10% offset": [0.229287, 0.345926, 0.048794, 0.159758]}
PAPER_ROW = [0.2278, 0.3024, 0.0491, 0.2050]          # Table 6-1, 2 sin(t/10) + 10 (tuned)
PAPER_6_1 = {"2 sin(t/10) + 5": [0.1346, 0.1820, 0.0366, 0.1257],
             "2 sin(t/10) + 10": [0.2278, 0.3024, 0.0491, 0.2050],
             "5 sin(t/2) + 10": [0.2351, 0.3463, 0.0546, 0.2350],
             "5 sin(t/2) + 20": [0.9134, 0.9350, 0.2097, 0.6255]}
#: measured with the gains fitted to all four rows (ch6_delay_fit_all.yaml)
FIT_6_1 = {"2 sin(t/10) + 5": [0.163832, 0.288076, 0.046328, 0.146071],
           "2 sin(t/10) + 10": [0.231185, 0.318473, 0.046455, 0.146794],
           "5 sin(t/2) + 10": [0.217927, 0.310756, 0.046431, 0.146749],
           "5 sin(t/2) + 20": [0.351648, 0.372065, 0.046687, 0.148443]}
FIT_6_2 = {"-30% magnitude": [0.231198, 0.318474, 0.046486, 0.146806],
           "-10% magnitude": [0.231190, 0.318474, 0.046465, 0.146798],
           "0% magnitude": [0.231185, 0.318473, 0.046455, 0.146794],
           "10% magnitude": [0.231181, 0.318473, 0.046445, 0.146790],
           "30% magnitude": [0.231172, 0.318473, 0.046424, 0.146783],
           "10% offset": [0.231164, 0.318478, 0.046392, 0.146722],
           "30% offset": [0.231123, 0.318488, 0.046265, 0.146571],
           "10% magnitude, 10% offset": [0.231160, 0.318478, 0.046381, 0.146718]}


#: the compiled backend (the same numbers to 1e-10, tests/compiled; the delays' numbers are
#: data, so one loop serves every row of one form): 16 runs of 20 s took 87 s interpreted,
#: 44 s compiled from an empty cache
BACKEND = ["simulation.backend=compiled"]


def _sweep(path: Path, out: Path, diagram: str = DIAGRAM) -> dict[str, np.ndarray]:
    sw = load_sweep(path)
    check_variants(sw, diagram, BACKEND)
    rows, _ = run_sweep(sw, diagram, BACKEND, out, workers=2, resume=False)
    assert all(r["status"] == "ok" for r in rows), [r["message"] for r in rows]
    assert {json.loads((out / r["variant"] / "run.json").read_text())["backend"]["backend"]
            for r in rows} == {"compiled"}
    return {r["label"]: np.array(sum((r["metrics"][c] for c in CELLS), [])) for r in rows}


@pytest.fixture(scope="module")
def tables(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ch6")
    extra = tmp / "extra.yaml"
    extra.write_text("""\
variants:
  - {label: "11.416 ms", blocks.plant_delay.params.tau_ms: "11.416", blocks.pred.params.tau_ms: "11.416"}
  - {label: "10.920 ms", blocks.plant_delay.params.tau_ms: "10.920", blocks.pred.params.tau_ms: "10.920"}
  - {label: "plant 20, ctrl 10", blocks.plant_delay.params.tau_ms: "20", blocks.pred.params.tau_ms: "10"}
  - {label: "plant 10, ctrl 10", blocks.plant_delay.params.tau_ms: "10", blocks.pred.params.tau_ms: "10"}
""")
    return (_sweep(ROOT / "diagrams" / "ch6_table6_1.yaml", tmp / "t1"),
            _sweep(ROOT / "diagrams" / "ch6_table6_2.yaml", tmp / "t2"),
            _sweep(extra, tmp / "extra"))


def test_bands_around_the_measured_tables(tables):
    t1, t2, _ = tables
    for measured, ref in ((t1, TABLE_6_1), (t2, TABLE_6_2)):
        assert list(measured) == list(ref)                   # rows in the paper's order
        for label, cells in ref.items():
            np.testing.assert_allclose(measured[label], cells, rtol=2e-3, err_msg=label)


def test_the_tuned_row_is_near_the_paper(tables):
    row = tables[0]["2 sin(t/10) + 10"]
    rel = (row - PAPER_ROW) / PAPER_ROW
    assert np.all(np.abs(rel[[0, 2]]) < 0.02), rel          # link 1: within 2 %
    assert 0.10 < rel[1] < 0.18 and -0.25 < rel[3] < -0.18, rel   # link 2: the tune's rest
    assert np.sqrt(np.mean(rel ** 2)) < 0.14                 # the tune's objective (0.132)


def test_larger_delays_give_larger_errors(tables):
    t1 = tables[0]
    r5, r10 = t1["2 sin(t/10) + 5"], t1["2 sin(t/10) + 10"]
    f10, f20 = t1["5 sin(t/2) + 10"], t1["5 sin(t/2) + 20"]
    # tracking, both links: 5 ms < 10 ms < 20 ms offsets (the paper's trend, weaker here:
    # link 1 grows 1.39x from 5 to 10 ms (paper 1.69x) and 2.10x from 5 to 20 ms (paper 6.8x))
    for a, b in ((r5, r10), (r5, f10), (f10, f20), (r10, f20)):
        assert np.all(a[:2] < b[:2]), (a, b)
    assert 1.3 < r10[0] / r5[0] < 1.5 and 2.0 < f20[0] / r5[0] < 2.2
    # estimation: the same order, but within 1 % (the paper: 5.7x from the first row to the
    # last): the observer sees the input through the controller's delay, exact when the
    # delays agree, so its error is set by its gains and B - G, not by the delay
    for a, b in ((r5, r10), (r5, f10), (f10, f20)):
        assert np.all(a[2:] < b[2:]), (a, b)
    assert np.all(f20[2:] / r5[2:] < 1.02)


def test_off_trend_row_is_set_by_the_mean_delay_not_its_variation(tables):
    """5 sin(t/2) + 10 comes out below 2 sin(t/10) + 10 (the paper has it 3 % above): in this
    loop the errors follow the size of the delay over the run, not how fast it varies
    (|tau'| <= 2.5e-3 << 1/3). Constant delays equal to each row's mean over the 20 s
    (11.416 ms, 10.920 ms) reproduce both rows within 2 % and their order."""
    t1, _, extra = tables
    for row, const in (("2 sin(t/10) + 10", "11.416 ms"), ("5 sin(t/2) + 10", "10.920 ms")):
        np.testing.assert_allclose(t1[row][:2], extra[const][:2], rtol=0.02, err_msg=row)
    assert t1["5 sin(t/2) + 10"][0] < t1["2 sin(t/10) + 10"][0]
    assert extra["10.920 ms"][0] < extra["11.416 ms"][0]


def test_plant_delay_mismatch_barely_matters_the_controllers_delay_sets_tracking(tables):
    """Table 6-2: the paper's errors rise with the mismatch (link 1 tracking +22 % at +30 %
    offset); here every row is within 0.5 % of the matched one. The tracking error follows
    the controller's delay (the predictor term B e_z ~ tau_c u lowers the PD's effective gain):
    the plant at 20 ms with the controller at 10 ms tracks as the matched 10 ms loop."""
    _, t2, extra = tables
    base = t2["0% magnitude"]
    for label, row in t2.items():
        assert np.all(np.abs(row / base - 1) < 5e-3), (label, row / base - 1)
    np.testing.assert_allclose(extra["plant 20, ctrl 10"][:2], extra["plant 10, ctrl 10"][:2],
                               rtol=2e-3)


# ------------------------------------------------------------------ all four rows at once
@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ch6fit")
    return (_sweep(ROOT / "diagrams" / "ch6_table6_1.yaml", tmp / "t1", FIT),
            _sweep(ROOT / "diagrams" / "ch6_table6_2.yaml", tmp / "t2", FIT))


def _fit(table: dict[str, np.ndarray]) -> tuple[float, float]:
    """(the tune's objective: the sum over the rows of each row's RMS relative distance to
    the paper, the mean relative difference of the 16 cells)."""
    rel = {k: (table[k] - np.array(p)) / np.array(p) for k, p in PAPER_6_1.items()}
    return (sum(math.sqrt(np.mean(r ** 2)) for r in rel.values()),
            float(np.mean(np.abs(np.concatenate(list(rel.values()))))))


def test_bands_around_the_fitted_tables(fitted):
    for measured, ref in zip(fitted, (FIT_6_1, FIT_6_2)):
        assert list(measured) == list(ref)
        for label, cells in ref.items():
            np.testing.assert_allclose(measured[label], cells, rtol=2e-3, err_msg=label)


def test_the_all_rows_fit_is_barely_better_and_misses_the_trend_as_the_one_row_fit(tables,
                                                                                   fitted):
    """Tuned on all four rows (ch6_tune_all.yaml, 936 evaluations) the objective falls from
    1.417 (the one-row gains) to 1.401 (rounded gains: 1.4006), the mean relative difference
    of the 16 cells from 32.1 % to 31.8 %, and link 1's growth from the 5 ms to the 20 ms row
    is 2.15x (one-row 2.10x; paper 6.8x); Table 6-2 predicted moves by < 0.5 % (paper: up to
    60 %, link 2 at +30 % offset)."""
    one, fit = _fit(tables[0]), _fit(fitted[0])
    assert fit[0] < one[0] and abs(one[0] - 1.4171) < 2e-3 and abs(fit[0] - 1.4006) < 2e-3
    assert fit[1] < one[1] and 0.31 < fit[1] < 0.33 and 0.31 < one[1] < 0.33
    t1 = fitted[0]
    growth = t1["5 sin(t/2) + 20"][0] / t1["2 sin(t/10) + 5"][0]
    assert 2.1 < growth < 2.2
    base = fitted[1]["0% magnitude"]
    for label, row in fitted[1].items():
        assert np.all(np.abs(row / base - 1) < 5e-3), (label, row / base - 1)


def _margin_study():
    path = ROOT / "studies" / "ch6_delay_margin.py"
    spec = importlib.util.spec_from_file_location("ch6_delay_margin", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_delay_margin_and_the_small_delay_errors_are_set_by_the_same_gain():
    """What limits the trend, by runs (studies/ch6_delay_margin.py, constant delays, 40 s):
    with the fitted gains the loop is stable to 269 ms, 11x the 25 ms the last row reaches,
    so the errors grow with the delay as in a linear loop (2.15x). alpha2 = 64 brings the
    margin down to 28.2 ms, where the last row's link-2 error grows 7.8x from the first row's
    (paper 5.1x), but the first row's link-2 error is then 0.038 deg (paper 0.182): the gain
    that moves the margin to the paper's delays shrinks the small-delay errors too."""
    m = _margin_study()
    lo, hi = m.margin(Path(FIT), 40.0, 1.1, 4.0, log=lambda s: None)
    assert 265 < lo < hi <= lo + 4 < 274, (lo, hi)
    sets = m.gain_sets("alpha2", 64.0)
    lo, hi = m.margin(Path(FIT), 40.0, 1.1, 0.5, log=lambda s: None, sets=sets)
    assert 27.5 < lo < hi <= lo + 0.5 < 29, (lo, hi)
    e5 = m.tracking(Path(FIT), sets, "2*sin(t/10) + 5")
    e20 = m.tracking(Path(FIT), sets, "5*sin(t/2) + 20")
    assert 6 < e20[1] / e5[1] < 9 and e5[1] < 0.05 < 0.182 / 3, (e5, e20)
