"""Streaming metrics against numpy on known signals; windows; tables."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fmuloop.errors import DiagramError
from fmuloop.runner.results.metrics import (MetricSpec, Metrics, check_tables, check_window,
                                    format_metrics_table, format_tables)

H = 1e-3


def _run(specs, buf, fill, n):
    m = Metrics(specs)
    for k in range(n):
        t = k * H
        fill(t)
        m.record(t)
    return m


def _signals():
    buf = np.zeros(6)
    q, r, s = buf[0:2], buf[2:4], buf[4:5]

    def fill(t):
        q[0] = math.sin(2 * math.pi * t)
        q[1] = 2 * math.cos(2 * math.pi * t) + 0.1 * t
        r[0] = 0.25
        r[1] = -1.0
        s[0] = t
    return buf, q, r, s, fill


def test_rms_of_sine_over_full_periods_is_one_over_sqrt2():
    buf, q, r, s, fill = _signals()
    # [0, 2.999]: exactly three periods of 1000 samples each (the edge at 3.0 is excluded)
    m = _run([MetricSpec("rms", "rms", q[0:1], window=(0.0, 2.999))], buf, fill, 5001)
    assert m.results()["rms"] == pytest.approx(1 / math.sqrt(2), abs=1e-12)
    assert m.samples()["rms"] == 3000


def test_all_kinds_against_numpy():
    buf, q, r, s, fill = _signals()
    n = 10001
    t = np.arange(n) * H
    Q = np.column_stack([np.sin(2 * np.pi * t), 2 * np.cos(2 * np.pi * t) + 0.1 * t])
    E = Q - np.array([0.25, -1.0])
    w = (t >= 1.0 - 1e-9) & (t <= 7.5 + 1e-9)
    specs = [
        MetricSpec("rms_e", "rms", q, r, window=(1.0, 7.5)),
        MetricSpec("rms_all", "rms", q, scale=2.0),
        MetricSpec("max_e", "max_abs", q, r, window=(1.0, 7.5)),
        MetricSpec("mean_q", "mean", q, window=(1.0, 7.5), scale=-3.0),
        MetricSpec("final_e", "final", q, r, window=(1.0, 7.5)),
        MetricSpec("final_abs_s", "final_abs", s, scale=-2.0),
        MetricSpec("drift", "drift_norm", q, window=(1.0, 7.5)),
        MetricSpec("late", "rms", s, window=(20.0, 30.0)),
        MetricSpec("norm_e", "rms_norm", q, r, window=(1.0, 7.5), scale=-2.0),
    ]
    res = _run(specs, buf, fill, n).results()
    np.testing.assert_allclose(res["rms_e"], np.sqrt((E[w] ** 2).mean(axis=0)), rtol=1e-12)
    np.testing.assert_allclose(res["rms_all"], 2 * np.sqrt((Q ** 2).mean(axis=0)), rtol=1e-12)
    np.testing.assert_allclose(res["max_e"], np.abs(E[w]).max(axis=0), rtol=1e-12)
    np.testing.assert_allclose(res["mean_q"], -3 * Q[w].mean(axis=0), rtol=1e-10)
    np.testing.assert_allclose(res["final_e"], E[w][-1], rtol=1e-12)
    assert res["final_abs_s"] == pytest.approx(2 * 10.0)
    assert res["drift"] == pytest.approx(np.linalg.norm(Q[w][-1] - Q[w][0]), rel=1e-12)
    assert res["late"] is None                        # no sample in its window
    # RMS of the Euclidean norm: one number, sqrt(mean ||e||^2) = hypot of the per-link RMS
    want = 2 * np.sqrt((np.sum(E[w] ** 2, axis=1)).mean())
    assert res["norm_e"] == pytest.approx(want, rel=1e-12)
    assert res["norm_e"] == pytest.approx(2 * math.hypot(*res["rms_e"]), rel=1e-12)
    assert isinstance(res["rms_e"], list) and isinstance(res["final_abs_s"], float)


def test_window_edges_on_grid_are_inclusive():
    buf, q, r, s, fill = _signals()
    m = _run([MetricSpec("a", "mean", s, window=(0.1, 0.2))], buf, fill, 1001)
    assert m.samples()["a"] == 101
    assert m.results()["a"] == pytest.approx(0.15, rel=1e-12)


def test_point_window_and_many_metrics_share_one_pass():
    buf, q, r, s, fill = _signals()
    specs = [MetricSpec(f"m{k}", "final", s, window=(k * 0.1, k * 0.1)) for k in range(10)]
    res = _run(specs, buf, fill, 1001).results()
    np.testing.assert_allclose([res[f"m{k}"] for k in range(10)], np.arange(10) * 0.1,
                               atol=1e-12)


def test_nan_signal_is_reported_not_hidden():
    buf = np.zeros(1)
    m = Metrics([MetricSpec("x", "max_abs", buf), MetricSpec("y", "rms", buf)])
    for k, v in enumerate([1.0, math.nan, 2.0]):
        buf[0] = v
        m.record(k * 1.0)
    res = m.results()
    assert math.isnan(res["x"]) and math.isnan(res["y"])


def test_spec_validation():
    v = np.zeros(2)
    with pytest.raises(DiagramError, match="unknown kind"):
        MetricSpec("a", "median", v)
    with pytest.raises(DiagramError, match="equal widths"):
        MetricSpec("a", "rms", v, reference=np.zeros(3))
    with pytest.raises(DiagramError, match="t0 <= t1"):
        MetricSpec("a", "rms", v, window=(2.0, 1.0))


def test_check_window():
    assert check_window(None, 10) is None
    assert check_window([1, 10], 10) == (1.0, 10.0)
    with pytest.raises(DiagramError, match="outside the run"):
        check_window([1, 12], 10, where="metrics.rms")
    with pytest.raises(DiagramError, match="outside the run"):
        check_window([-1, 2], 10)
    with pytest.raises(DiagramError, match="two numbers"):
        check_window([1], 10)
    with pytest.raises(DiagramError, match="t0 <= t1"):
        check_window([5, 2], 10)


def test_metrics_table_layout():
    text = format_metrics_table({"rms_q": [0.0123456, 0.5], "final": 2.0, "late": None})
    lines = text.splitlines()
    assert lines[0].split("|")[0].strip() == "metric" and "[1]" in lines[0]
    assert "0.0123456" in text and "n/a" in text and "no sample" in text
    assert len({line.index("|") for line in lines[:5] if "|" in line}) == 1   # aligned


def test_tables_cells_and_per_link_values():
    spec = [{"title": "Table 4-1: RMS (rad/s)",
             "rows": {"transient": "rms_tr", "steady-state": "rms_ss"},
             "columns": {"central difference": "cd", "proposed": "dnn"}}]
    metrics = {"rms_tr.cd": [0.1234, 0.5], "rms_tr.dnn": [0.01, 0.02],
               "rms_ss.cd": 0.3, "rms_ss.dnn": None}
    text = format_tables(spec, metrics)
    assert text.splitlines()[0] == "Table 4-1: RMS (rad/s)"
    assert "0.1234 / 0.5" in text and "0.01 / 0.02" in text and "n/a" in text
    check_tables(spec, list(metrics))
    with pytest.raises(DiagramError, match="rms_ss.dnn"):
        check_tables(spec, ["rms_tr.cd", "rms_tr.dnn", "rms_ss.cd"])


def test_record_is_cheap_without_active_window():
    buf, q, r, s, fill = _signals()
    m = Metrics([MetricSpec("late", "rms", q, r, window=(5.0, 6.0))])
    for k in range(100):
        m.record(k * H)
    assert not m._any_active and m.samples()["late"] == 0


def test_tables_print_reference_rows_and_check_them():
    spec = [{"title": "T", "rows": {"transient": "tr", "steady": "ss"},
             "columns": {"[1]": "xian", "proposed": "dnn"},
             "reference": {"steady": [0.0565, 0.0504]}, "reference_label": "paper"}]
    metrics = {"tr.xian": 0.13, "tr.dnn": 0.12, "ss.xian": 0.051, "ss.dnn": 0.0486}
    lines = format_tables(spec, metrics).splitlines()
    assert [ln.split("|")[0].rstrip() for ln in lines[3:]] == ["transient", "steady", "  paper"]
    assert "0.0565" in lines[-1] and "0.0504" in lines[-1]
    check_tables(spec, list(metrics))
    bad = [dict(spec[0], reference={"steady": [0.1]})]
    with pytest.raises(DiagramError, match="one number per column"):
        check_tables(bad, list(metrics))
    bad = [dict(spec[0], reference={"stedy": [0.1, 0.2]})]
    with pytest.raises(DiagramError, match="must name a row"):
        check_tables(bad, list(metrics))


@pytest.mark.parametrize("chunk", [1, 7, 2000])
def test_record_rows_in_chunks_equals_record_per_step(chunk):
    """The compiled loop's path (``record_rows`` on chunks of sample rows) gives what
    ``record`` gives step by step, with metrics with and without a reference interleaved in
    every group (the references of some columns are live, of the others zero)."""
    buf, q, r, s, fill = _signals()

    def specs():
        return [MetricSpec("rms_e", "rms", q, r, window=(0.5, 7.5)),
                MetricSpec("rms_s", "rms", s),
                MetricSpec("rms_q1", "rms", q[1:2], r[0:1], window=(1.0, 9.0)),
                MetricSpec("norm_q", "rms_norm", q, window=(0.2, 3.0)),
                MetricSpec("max_e", "max_abs", q, r),
                MetricSpec("max_s", "max_abs", s, window=(2.0, 4.0)),
                MetricSpec("mean_e", "mean", q[0:1], r[1:2], window=(1.0, 7.5)),
                MetricSpec("mean_s", "mean", s),
                MetricSpec("final_e", "final", q, r, window=(1.0, 7.5)),
                MetricSpec("final_s", "final", s),
                MetricSpec("drift", "drift_norm", q, window=(1.0, 7.5)),
                MetricSpec("drift_s", "drift_norm", s)]
    n = 10001
    want = _run(specs(), buf, fill, n)
    m = Metrics(specs())
    views = m.sample_views()
    assert sum(v.size for v in views) == 5        # each live value once: q, r and s
    rows, ts = [], []
    for k in range(n):
        t = k * H
        fill(t)
        rows.append(np.concatenate(views))
        ts.append(t)
    G, T = np.array(rows), np.array(ts)
    for i in range(0, n, chunk):
        m.record_rows(T[i:i + chunk], G[i:i + chunk])
    got, exp = m.results(), want.results()
    assert got.keys() == exp.keys() and m.samples() == want.samples()
    for k, v in exp.items():
        np.testing.assert_allclose(got[k], v, rtol=1e-12, atol=1e-15, err_msg=k)


@pytest.mark.parametrize("cut", [1, 999, 1000, 4321, 7500, 10000])
def test_a_state_continued_elsewhere_gives_the_same_metrics(cut):
    """What a supervised run's parent does after its child died: the state of the metrics at
    the child's last flush, restored into new Metrics of the same specs, continued over the
    rows the child left; the same results as one pass over all rows (windows opening and
    closing on either side of the cut)."""
    buf, q, r, s, fill = _signals()
    specs = [MetricSpec("rms_e", "rms", q, r, window=(1.0, 7.5)),
             MetricSpec("max_e", "max_abs", q, r, window=(1.0, 7.5)),
             MetricSpec("mean_q", "mean", q, window=(2.0, 9.0)),
             MetricSpec("final_s", "final", s), MetricSpec("drift", "drift_norm", q),
             MetricSpec("norm", "rms_norm", q, window=(4.3, 4.4))]
    n = 10001
    t = np.arange(n) * H
    views, rows = Metrics(specs).sample_views(), []
    for tk in t:
        fill(tk)
        rows.append(np.concatenate(views))
    G = np.array(rows)
    whole = Metrics(specs)
    whole.record_rows(t, G)
    first = Metrics(specs)
    first.record_rows(t[:cut], G[:cut])
    second = Metrics(specs)
    second.restore(first.state())
    second.record_rows(t[cut:], G[cut:])
    a, b = whole.results(), second.results()
    assert a.keys() == b.keys() and second.samples() == whole.samples()
    for k in a:
        np.testing.assert_allclose(b[k], a[k], rtol=1e-12, atol=1e-15)
