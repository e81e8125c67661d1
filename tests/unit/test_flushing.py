"""What a run that dies leaves: the recorder's timed flushes (rows reach the .part file without
waiting for a full chunk), ``publish_partial`` (complete rows only, NPZ from the spill), and
errors that keep their type across processes."""
from __future__ import annotations

import pickle
import time

import numpy as np
import pytest

from fmuloop.errors import BlockError, DiagramError, FMUError, NonFiniteError, RunCrashed
from fmuloop.runner.results.recorder import Recorder, publish_partial, read_signals_csv


def rows_in(path) -> list[str]:
    lines = path.read_bytes().decode().split("\n")
    assert lines[-1] == ""                      # the file ends with a complete row
    return lines[1:-1]


def test_rows_reach_the_file_without_a_full_chunk(tmp_path):
    """A slow run (a row every 10 ms) gets its rows into the .part file by the ticker, long
    before a chunk of 2000 rows is full; the file always ends with a complete row."""
    x = np.zeros(2)
    rec = Recorder(tmp_path, ["x[0]", "x[1]"], [x], flush_interval=0.05)
    part = tmp_path / "signals.csv.part"
    n, deadline = 0, time.monotonic() + 20
    while not rows_in(part) and time.monotonic() < deadline:
        x[:] = (n, -n)
        rec.record(n, n * 1e-3)
        n += 1
        time.sleep(0.01)
    got = rows_in(part)
    assert 0 < len(got) <= n < 2000
    assert got == [f"{k * 1e-3:.12g},{k},{-k}" for k in range(len(got))]
    rec.close()
    t, s = read_signals_csv(tmp_path / "signals.csv")
    assert len(t) == n and s["x"][-1].tolist() == [n - 1, -(n - 1)]


def test_without_a_flush_interval_rows_wait_for_a_full_chunk(tmp_path):
    x = np.zeros(1)
    rec = Recorder(tmp_path, ["x"], [x], flush_interval=None, flush_every=50)
    for n in range(30):
        rec.record(n, n * 1e-3)
        time.sleep(0.01)
    assert rows_in(tmp_path / "signals.csv.part") == []
    for n in range(30, 50):
        rec.record(n, n * 1e-3)
    assert len(rows_in(tmp_path / "signals.csv.part")) == 50
    rec.close()


def test_publish_partial_cuts_the_torn_row(tmp_path):
    (tmp_path / "signals.csv.part").write_bytes(b"t,a,b\n0,1,2\n0.1,3,4\n0.2,5,6\n0.3,7")
    paths, rows, last = publish_partial(tmp_path, ["a", "b"])
    assert (rows, last) == (3, 0.2) and set(paths) == {"csv"}
    assert (tmp_path / "signals.csv").read_bytes() == b"t,a,b\n0,1,2\n0.1,3,4\n0.2,5,6\n"
    assert not (tmp_path / "signals.csv.part").exists()


@pytest.mark.parametrize("content", [b"", b"t,a", b"t,a,b\n"])
def test_publish_partial_before_any_row_gives_the_header(tmp_path, content):
    (tmp_path / "signals.csv.part").write_bytes(content)
    _, rows, last = publish_partial(tmp_path, ["a", "b"])
    assert (rows, last) == (0, None)
    assert (tmp_path / "signals.csv").read_text() == "t,a,b\n"


def test_publish_partial_exports_the_npz_of_the_flushed_rows(tmp_path):
    """A recorder that is never closed (its process died): 8 rows in two chunks were flushed,
    2 were not; the NPZ holds the 8 exactly, and the binary spill is gone."""
    x = np.zeros(3)
    rec = Recorder(tmp_path, ["x[0]", "x[1]", "x[2]"], [x], fmt="npz", flush_every=4,
                   flush_interval=None)
    for n in range(10):
        x[:] = np.sqrt([n, n + 1, n + 2]) / 3
        rec.record(n, n / 7)
    paths, rows, last = publish_partial(tmp_path, rec.columns, ("csv", "npz"))
    assert rows == 8 and last == pytest.approx(1.0, abs=1e-11)
    with np.load(paths["npz"]) as z:
        np.testing.assert_array_equal(z["t"], np.arange(8) / 7)
        np.testing.assert_array_equal(z["x"], np.sqrt(np.arange(8)[:, None] + [0, 1, 2]) / 3)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["signals.csv", "signals.npz"]


@pytest.mark.parametrize("err", [
    NonFiniteError("plant", "state x[0]", 0.5),
    FMUError("plant", "simulated failure", "doStep", "error", 0.25),
    BlockError("ctrl", "output", 0.1, ZeroDivisionError("float division by zero")),
    DiagramError("unknown key 'foo'", "d.yaml", 3, "block 'plant'"),
    RunCrashed("crashed: the process running the time loop exited with code 3"),
])
def test_errors_keep_type_message_and_attributes_through_pickle(err):
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is type(err) and str(back) == str(err)
    assert back.__dict__ == err.__dict__


def test_publish_partial_appends_the_rows_the_file_does_not_hold(tmp_path):
    """A dead recorder's file holds rows 0-2 and a torn row 3; its chunk holds rows 2-5 (the
    chunk being flushed when it died): the published file has rows 0-5, each once, and the
    NPZ the same exact values."""
    (tmp_path / "signals.csv.part").write_bytes(b"t,a\n0,0\n0.1,1\n0.2,2\n0.3,3.00")
    raw = np.array([[0, 0], [0.1, 1], [0.2, 2], [0.3, 3]], dtype=float)
    raw.tofile(tmp_path / "signals.csv.raw.part")
    extra = np.array([[0.2, 2.0], [0.3, 3.0], [0.4, 4.0], [0.5, 1 / 3]])
    paths, rows, last = publish_partial(tmp_path, ["a"], ("csv", "npz"), extra=extra,
                                        first_row=2)
    assert (rows, last) == (6, 0.5)
    assert (tmp_path / "signals.csv").read_text() == \
        "t,a\n0,0\n0.1,1\n0.2,2\n0.3,3\n0.4,4\n0.5,0.3333333333\n"
    with np.load(paths["npz"]) as z:
        np.testing.assert_array_equal(z["t"], [0, 0.1, 0.2, 0.3, 0.4, 0.5])
        np.testing.assert_array_equal(z["a"][:, 0], [0, 1, 2, 3, 4, 1 / 3])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["signals.csv", "signals.npz"]


def test_step_rows_after_a_death(tmp_path):
    """Rows are committed by their time; what a reader finds after the writer died are the
    committed rows after the last flush, in order."""
    from fmuloop.runner.results.step_rows import StepRows
    rows = StepRows.shared(8, 3)
    a = rows.array
    for k in range(5):
        a[k, 1:] = (k, -k)
        a[k, 0] = 0.1 * k
    a[5, 1:] = (5, -5)                          # values written, time not yet: not committed
    assert rows.after(None)[:, 0].tolist() == [0.0, 0.1, 0.2, 0.30000000000000004, 0.4]
    assert rows.after(0.2)[:, 1].tolist() == [3.0, 4.0]
    rows.free(5)
    assert rows.after(None).shape == (0, 3)
    rows.close()


def test_the_flush_mark_of_a_dead_child_is_its_last_whole_one():
    """A forked child marks two flushes in the shared memory, starts a third (its slot half
    written) and dies: the parent reads the second mark, the metrics state exactly."""
    import os

    from fmuloop.runner.results.step_rows import StepRows
    rows = StepRows.shared(8, 3, state=5)
    assert rows.flushed() is None
    state = np.array([1.5, np.nan, -2.0, 7.0, 1 / 3])
    pid = os.fork()
    if pid == 0:                                    # the child: never returns
        try:
            rows.mark(8, 7, 0.7, 8, state - 1)
            rows.mark(16, 15, 1.5, 16, state)
            rows._marks[0, :3] = (99, 99, 99.0)     # the next mark, cut short
        finally:
            os._exit(0)
    os.waitpid(pid, 0)
    got = rows.flushed()
    assert {k: got[k] for k in ("steps", "last_step", "t", "rows")} == \
        {"steps": 16, "last_step": 15, "t": 1.5, "rows": 16}
    np.testing.assert_array_equal(got["metrics"], state)
    rows.close()
