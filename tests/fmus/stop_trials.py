"""Stopping ``fmuloop run`` at a random moment and checking what it leaves (issue 25): the
signals, run.json and metrics.json end at the same step, no temporary file or lock is left,
and the exit code says what happened. Used by test_lossless.py (a few trials) and
bench/bench_stop_trials.py (20 per case)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

CMD = [sys.executable, "-m", "fmuloop.runner"]
#: what an output folder may hold after a run (no lock, no temporary file)
RESULTS = {"diagram.resolved.yaml", "metrics.json", "run.json", "signals.csv",
           ".fmuloop-manifest.json"}


def read_rows(path: Path) -> tuple[list[str], np.ndarray, list[str]]:
    """Header, rows and the raw lines of a signals.csv, asserting every row is complete."""
    text = path.read_text()
    assert text.endswith("\n")
    lines = text.splitlines()
    header = lines[0].split(",")
    cells = [ln.split(",") for ln in lines[1:]]
    assert all(len(c) == len(header) for c in cells), "a row is incomplete"
    data = np.array(cells, dtype=float).reshape(len(cells), len(header))
    return header, data, lines[1:]


def check_folder(out: Path, rc: int, stderr: str, stop_time: float, final: str,
                 columns: int) -> str:
    """The outcome of a run that ended with ``rc`` (checked): ``early`` (stopped before its
    output folder held anything), ``interrupted`` or ``ok``. ``final`` is a ``final`` metric
    over the first ``columns`` logged columns: it must equal the last row's."""
    assert "Traceback" not in stderr, stderr
    if rc == -signal.SIGTERM or (rc == 130 and not out.exists()):
        assert not out.exists() or not any(out.iterdir()), sorted(os.listdir(out))
        return "early"                       # before fmuloop took the signal, or compiling
    assert rc in (0, 130), (rc, stderr)
    assert set(os.listdir(out)) == RESULTS, (sorted(os.listdir(out)), rc, stderr)
    run = json.loads((out / "run.json").read_text())
    _, data, lines = read_rows(out / "signals.csv")
    assert np.all(np.diff(data[:, 0]) > 0)
    metrics = json.loads((out / "metrics.json").read_text())
    if rc == 0:
        assert run["status"] == "ok" and run["t_end"] == stop_time
    else:
        assert run["status"] in ("interrupted", "ok"), run["status"]   # ok: stopped after
        assert stderr.startswith("fmuloop: interrupted"), stderr
    if len(data):
        assert lines[-1].split(",")[0] == f"{run['t_end']:.12g}", (lines[-1], run["t_end"])
        assert run["steps"] == len(data) - 1
        np.testing.assert_allclose(metrics[final], data[-1, 1:1 + columns], rtol=1e-9)
    else:
        assert run["steps"] == 0 and metrics[final] is None
    if run["status"] == "interrupted":
        assert run["metrics_up_to_t"] in (run["t_end"], None)
    return "ok" if run["status"] == "ok" else "interrupted"


def stop_at(args: list, out: Path, delay: float, sig: int = signal.SIGTERM,
            timeout: float = 300, streaming: Path | None = None) -> tuple[int, str]:
    """``fmuloop ARGS``, sent ``sig`` after ``delay`` s of wall time (or, with ``streaming``,
    once that file holds rows), if still running; its exit code and stderr."""
    p = subprocess.Popen(CMD + [str(a) for a in args], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + delay
    while p.poll() is None and (time.monotonic() < deadline or streaming is not None and not (
            streaming.exists() and streaming.stat().st_size > 20000)):
        time.sleep(0.005)
    if p.poll() is None:
        p.send_signal(sig)
    _, err = p.communicate(timeout=timeout)
    return p.returncode, err
