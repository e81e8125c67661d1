"""Tables 6-1 and 6-2 (diagrams/ch6_table6_1.yaml, ch6_table6_2.yaml on ch6_delay.yaml, whose
gains were tuned on the 2 sin(t/10) + 10 ms row only): the trends the paper shows that this
loop reproduces, the ones it does not (with the runs that show why), and bands around the
numbers measured with the committed gains (seed 1, RK4 at 1 ms, 20 s)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fmuloop.runner.app.sweep import check_variants, load_sweep, run_sweep

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]
DIAGRAM = str(ROOT / "diagrams" / "ch6_delay.yaml")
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


#: the compiled backend (the same numbers to 1e-10, tests/compiled; the delays' numbers are
#: data, so one loop serves every row of one form): 16 runs of 20 s took 87 s interpreted,
#: 44 s compiled from an empty cache
BACKEND = ["simulation.backend=compiled"]


def _sweep(path: Path, out: Path) -> dict[str, np.ndarray]:
    sw = load_sweep(path)
    check_variants(sw, DIAGRAM, BACKEND)
    rows, _ = run_sweep(sw, DIAGRAM, BACKEND, out, workers=2, resume=False)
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
