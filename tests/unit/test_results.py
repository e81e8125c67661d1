"""Recorder: decimation, streaming with flat memory, atomic publish, interrupted runs, exports."""
from __future__ import annotations

import json
import math
import time
import tracemalloc

import numpy as np
import pytest

from fmuloop.runner.results.recorder import (Recorder, format_rows, group_columns, read_signals_csv,
                                    write_json_atomic, write_text_atomic)

COLS = ["plant.x[0]", "plant.x[1]", "plant.x[2]", "plant.x[3]", "ctrl.u[0]", "ctrl.u[1]"]


def _setup():
    buf = np.zeros(12)
    return buf, [buf[0:4], buf[8:10]]


def _fill(buf, k):
    buf[0:4] = (k, -k, 0.5 * k, 1e-7 * k)
    buf[8:10] = (math.sin(k), 1e6 * math.cos(k))


def test_group_columns_keeps_order():
    assert group_columns(COLS + ["obs.W[0]", "obs.W[1]"]) == {
        "plant.x": [0, 1, 2, 3], "ctrl.u": [4, 5], "obs.W": [6, 7]}


@pytest.mark.parametrize("vals", [
    [0.0, 1.0, -2.5, 0.1, 1e-5, 1.2345678912345e-7, 123456789.0, 1234567890123.0, -1e300,
     5e-324, 1e22, 0.30000000000000004, 2.0 / 3.0, -0.0],
    list(np.random.default_rng(0).standard_normal(50) * 10.0 ** np.arange(-25, 25)),
    [math.nan, math.inf, -math.inf, 1.5],
])
def test_format_rows_matches_printf(vals):
    a = np.array(vals, dtype=float).reshape(-1, 1)
    a = np.hstack([a, 3 * a])
    digits = np.array([12, 10])
    text = format_rows(a, digits).decode()
    lines = text.splitlines()
    assert len(lines) == a.shape[0] and text.endswith("\n")
    for row, line in zip(a, lines):
        for v, cell, d in zip(row, line.split(","), digits):
            if math.isfinite(v):
                # exact text of C's %.{d}g, up to one unit in the last digit where the
                # vectorised rounding meets a decimal tie
                assert cell == f"%.{d}g" % v or float(cell) == pytest.approx(v, rel=2 * 10.0**-d)
            else:
                assert math.isnan(float(cell)) if math.isnan(v) else float(cell) == v


def test_decimation_and_layout(tmp_path):
    buf, views = _setup()
    rec = Recorder(tmp_path, COLS, views, log_interval=3, flush_every=2)
    for k in range(10):
        _fill(buf, k)
        rec.record(k, k * 0.1)
    rec.close()
    text = (tmp_path / "signals.csv").read_text()
    assert text.splitlines()[0] == "t," + ",".join(COLS)
    t, sig = read_signals_csv(tmp_path / "signals.csv")
    np.testing.assert_allclose(t, [0.0, 0.3, 0.6, 0.9], rtol=1e-12)
    assert sig["plant.x"].shape == (4, 4) and sig["ctrl.u"].shape == (4, 2)
    np.testing.assert_allclose(sig["plant.x"][:, 0], [0, 3, 6, 9])
    np.testing.assert_allclose(sig["ctrl.u"][:, 1], 1e6 * np.cos([0, 3, 6, 9]), rtol=1e-9)
    assert rec.rows_written == 4


def test_in_memory_arrays_exact():
    buf, views = _setup()
    rec = Recorder(None, COLS, views)
    for k in range(5001):
        _fill(buf, k)
        rec.record(k, k * 1e-3)
    t_mid, _ = rec.arrays()                       # readable before close, too
    rec.close()
    t, sig = rec.arrays()
    assert len(t_mid) == len(t) == 5001
    np.testing.assert_array_equal(sig["ctrl.u"][:, 0], np.sin(np.arange(5001.0)))


@pytest.mark.parametrize("nviews", [1, 3, 10])
def test_record_paths_agree(tmp_path, nviews):
    buf = np.arange(20.0)
    views = [buf[0:10]] if nviews == 1 else (
        [buf[0:4], buf[5:7], buf[10:14]] if nviews == 3 else [buf[i:i + 1] for i in range(10)])
    cols = [f"b.p[{i}]" for i in range(sum(v.size for v in views))]
    rec = Recorder(None, cols, views)
    for k in range(7):
        buf += 1.0
        rec.record(k, float(k))
    rec.close()
    t, sig = rec.arrays()
    np.testing.assert_array_equal(sig["b.p"][-1], np.concatenate(views))


def test_atomic_publish_no_part_left(tmp_path):
    buf, views = _setup()
    rec = Recorder(tmp_path, COLS, views, flush_every=10)
    for k in range(25):
        _fill(buf, k)
        rec.record(k, k * 1.0)
    assert not (tmp_path / "signals.csv").exists()          # nothing published mid-run
    assert (tmp_path / "signals.csv.part").exists()
    rec.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["signals.csv"]
    rec.close()                                               # idempotent


def test_interrupted_run_publishes_complete_rows(tmp_path):
    buf, views = _setup()
    with pytest.raises(KeyboardInterrupt):
        with Recorder(tmp_path, COLS, views, flush_every=64) as rec:
            for k in range(1000):
                _fill(buf, k)
                rec.record(k, k * 1e-3)
                if k == 700:
                    raise KeyboardInterrupt
    assert rec.ok is False
    t, sig = read_signals_csv(tmp_path / "signals.csv")
    assert len(t) == 701 and t[-1] == pytest.approx(0.7)
    lines = (tmp_path / "signals.csv").read_text().splitlines()
    assert all(line.count(",") == len(COLS) for line in lines)  # no half rows
    np.testing.assert_allclose(sig["plant.x"][-1], [700, -700, 350, 7e-5])
    assert not list(tmp_path.glob("*.part"))


class _FlakyFile:
    """Writes half of the first chunk, then fails like a full disk."""

    def __init__(self, f):
        self.f, self.failed = f, False

    def write(self, data):
        if not self.failed:
            self.failed = True
            self.f.write(data[: len(data) // 2])
            raise OSError(28, "No space left on device")
        return self.f.write(data)

    def __getattr__(self, name):
        return getattr(self.f, name)


def test_failed_chunk_write_is_truncated_to_complete_rows(tmp_path):
    buf, views = _setup()
    rec = Recorder(tmp_path, COLS, views, flush_every=8)
    rec._f = _FlakyFile(rec._f)
    with pytest.raises(OSError):
        for k in range(20):
            _fill(buf, k)
            rec.record(k, float(k))
    rec.close(ok=False)
    t, sig = read_signals_csv(tmp_path / "signals.csv")
    np.testing.assert_array_equal(t, np.arange(8.0))         # the chunk, once, complete
    np.testing.assert_array_equal(sig["plant.x"][:, 0], np.arange(8.0))


def test_memory_flat_on_long_run(tmp_path):
    buf, views = _setup()
    n = 200_000                     # 200k rows x 7 columns = 11 MB if kept in memory
    tracemalloc.start()
    rec = Recorder(tmp_path, COLS, views, flush_every=2000)
    for k in range(n):
        buf[0] = k
        rec.record(k, k * 1e-4)
    rec.close()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 3e6, peak
    assert rec._buf.shape == (2000, len(COLS) + 1)
    with open(tmp_path / "signals.csv") as f:
        assert sum(1 for _ in f) == n + 1


def test_record_cost_is_reported(tmp_path):
    """Prints the amortised cost of record() for 10 columns (no timed assertion)."""
    buf = np.zeros(16)
    rec = Recorder(tmp_path, [f"b.p[{i}]" for i in range(10)], [buf[0:4], buf[4:6], buf[8:12]])
    n = 100_000
    t0 = time.perf_counter()
    for k in range(n):
        rec.record(k, k * 1e-3)
    rec.close()
    print(f"record(): {(time.perf_counter() - t0) / n * 1e6:.2f} us per call (10 columns)")
    assert rec.rows_written == n


def test_npz_and_mat_exports_are_exact(tmp_path):
    scipy_io = pytest.importorskip("scipy.io")
    buf, views = _setup()
    rec = Recorder(tmp_path, COLS, views, fmt=["npz", "mat"], flush_every=7)
    for k in range(30):
        _fill(buf, k)
        rec.record(k, k / 3)
    rec.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["signals.csv", "signals.mat",
                                                          "signals.npz"]
    with np.load(tmp_path / "signals.npz") as z:
        np.testing.assert_array_equal(z["t"], np.arange(30) / 3)
        np.testing.assert_array_equal(z["ctrl.u"][:, 0], np.sin(np.arange(30.0)))
    m = scipy_io.loadmat(tmp_path / "signals.mat", simplify_cells=True)
    np.testing.assert_array_equal(m["plant"]["x"][:, 1], -np.arange(30.0))
    np.testing.assert_array_equal(np.ravel(m["t"]), np.arange(30) / 3)
    t, sig = rec.arrays()                                    # read back from the NPZ: exact
    np.testing.assert_array_equal(sig["ctrl.u"][:, 1], 1e6 * np.cos(np.arange(30.0)))


def test_arrays_from_disk_need_close(tmp_path):
    buf, views = _setup()
    rec = Recorder(tmp_path, COLS, views)
    rec.record(0, 0.0)
    with pytest.raises(RuntimeError):
        rec.arrays()
    rec.close()
    t, sig = rec.arrays()
    assert t.shape == (1,) and sig["plant.x"].shape == (1, 4)


def test_empty_run_publishes_header_only(tmp_path):
    buf, views = _setup()
    Recorder(tmp_path, COLS, views).close(ok=False)
    t, sig = read_signals_csv(tmp_path / "signals.csv")
    assert t.shape == (0,) and sig["plant.x"].shape == (0, 4)


def test_bad_arguments():
    buf, views = _setup()
    with pytest.raises(ValueError, match="column names"):
        Recorder(None, COLS[:-1], views)
    with pytest.raises(ValueError, match="format"):
        Recorder(None, COLS, views, fmt="xlsx")


def test_atomic_json_and_text(tmp_path):
    p = write_json_atomic(tmp_path / "sub" / "metrics.json",
                          {"a": np.float64(1.5), "b": [np.nan, 2], "c": np.arange(2)})
    assert json.loads(p.read_text()) == {"a": 1.5, "b": [None, 2], "c": [0, 1]}
    write_text_atomic(tmp_path / "x.txt", "hello\n")
    assert (tmp_path / "x.txt").read_text() == "hello\n"
    assert sorted(q.name for q in tmp_path.iterdir()) == ["sub", "x.txt"]


@pytest.mark.parametrize("pending, lowered", [(0, False), (5, True), (7, True), (3, False)])
def test_chunks_of_rows_after_the_flush_ticker_asked(tmp_path, pending, lowered):
    """The compiled loop hands rows over in chunks (``record_rows``) while the flush ticker may
    have lowered the flush limit to 1 (a flush at the next row): every row reaches the file
    once, in order, and a lowered limit flushes at the end of the chunk."""
    x = np.zeros(2)
    flushed = []
    rec = Recorder(tmp_path, ["x[0]", "x[1]"], [x], flush_every=16, flush_interval=None,
                   on_flush=lambda r: flushed.append(r.steps))   # steps flushed so far
    for n in range(pending):                      # rows the per-step path left pending
        x[:] = n, -n
        rec.record(n, n * 0.1)
    if lowered:
        rec._cap = 1                              # what the ticker does
    n0 = pending
    t = np.arange(n0, n0 + 40) * 0.1
    rows = np.column_stack([np.arange(n0, n0 + 40), -np.arange(n0, n0 + 40)]).astype(float)
    rec.record_rows(n0, t, rows)
    if lowered:                                   # flushed by the end of the chunk
        assert flushed and flushed[-1] + rec._n == n0 + 40, (flushed, rec._n)
    rec.close()
    t_file, sig = read_signals_csv(tmp_path / "signals.csv")
    np.testing.assert_array_equal(sig["x"][:, 0], np.arange(n0 + 40))
    np.testing.assert_array_equal(sig["x"][:, 1], -np.arange(n0 + 40))
    np.testing.assert_allclose(t_file, np.arange(n0 + 40) * 0.1)
