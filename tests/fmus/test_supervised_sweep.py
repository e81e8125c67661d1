"""Sweeps survive variants that crash or hang (issue 13): one failed row each, the others run
on, the summary is written, exit 1; locally and on a Dask cluster. A worker process that dies
(here: the FMU kills its process's parent, the worker) is reported for its variant, which runs
again at most ``--retries`` times."""
from __future__ import annotations

import csv
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from fmuloop.runner.app.api import load_diagram, run_diagram

from ..cli.inproc import fmuloop, fmuloop_process
from ..cli.test_run_outputs import interrupt_when_streaming
from .test_supervised import RESULT_FILES, diagram

EIGHT = """\
variants:
  - {blocks.plant.start.crash_mode: 0}
  - {blocks.plant.start.crash_mode: 1}                          # SIGSEGV in doStep
  - {blocks.plant.start.crash_mode: 0, blocks.plant.kind: me}
  - {blocks.plant.start.crash_mode: 2, blocks.plant.kind: me}   # exit(3) in the derivatives
  - {blocks.plant.start.crash_mode: 0}
  - {blocks.plant.start.crash_mode: 3}                          # doStep never returns
  - {blocks.plant.start.crash_mode: 0, blocks.plant.kind: me}
  - {blocks.plant.start.crash_mode: 0}
"""
STATUS = ["ok", "crashed", "ok", "crashed", "ok", "timeout", "ok", "ok"]
CAUSE = {1: "killed by signal SIGSEGV (11) in do_step", 3: "exited with code 3",
         5: "exceeded its wall-clock limit of 3 s"}


@pytest.fixture
def files(built_fmus, tmp_path):
    f = tmp_path / "d.yaml"
    f.write_text(diagram(built_fmus["crashing_robot"], "cs", 0, delay=0.0, stop=0.4))
    return f, tmp_path


def sweep(files, text, *args, run=fmuloop):
    f, tmp = files
    s = tmp / "sweep.yaml"
    s.write_text(text)
    out = tmp / "out"
    rc, stdout, stderr = run("sweep", f, s, "--out", out, *args)
    assert "Traceback" not in stderr, stderr
    return rc, stdout, stderr, out


def read_summary(out):
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["status"] for r in json.loads((out / "summary.json").read_text())] == \
        [r["status"] for r in rows]
    return rows


def check_eight(rc, stderr, out, f):
    assert rc == 1
    assert stderr.splitlines()[-1] == "fmuloop: error: 3 of 8 variant(s) failed: 001, 003, 005"
    rows = read_summary(out)
    assert [r["status"] for r in rows] == STATUS
    for i, cause in CAUSE.items():
        assert rows[i]["message"].startswith(f"{STATUS[i]}: ") and cause in rows[i]["message"]
        assert rows[i]["x_final[0]"] == ""
        run = json.loads((out / rows[i]["variant"] / "run.json").read_text())
        assert run["status"] == STATUS[i] and run["message"] == rows[i]["message"]
    # the ok rows are the runs a user gets alone
    direct = {}
    for kind in ("cs", "me"):
        res = run_diagram(load_diagram(f, [f"blocks.plant.kind={kind}"]), plots=False)
        direct[kind] = res.metrics["x_final"]
    for i, kind in ((0, "cs"), (2, "me"), (4, "cs"), (6, "me"), (7, "cs")):
        got = [float(rows[i][f"x_final[{j}]"]) for j in range(4)]
        np.testing.assert_allclose(got, direct[kind], rtol=1e-15)
        assert rows[i]["message"] == ""
    for r in rows:
        assert set(os.listdir(out / r["variant"])) == RESULT_FILES, r["variant"]


def test_eight_variants_two_crash_one_hangs_locally(files):
    rc, stdout, stderr, out = sweep(files, EIGHT, "--workers", "2", "--timeout", "3")
    check_eight(rc, stderr, out, files[0])
    assert "crashed: the process running the time loop was killed by signal SIGSEGV" in stdout
    # resuming: the five that finished are taken from their folders, the three that crashed
    # or timed out have not finished and run again (and fail again)
    rc, _, stderr, out = sweep(files, EIGHT, "--workers", "2", "--timeout", "3")
    check_eight(rc, stderr, out, files[0])
    again = sorted(ln.split("] ")[1].split()[0] for ln in stderr.splitlines()
                   if "not run again" not in ln and ln.startswith("fmuloop: sweep: ["))
    assert again == ["001", "003", "005"], stderr
    assert stderr.count("not run again") == 5


COUNTER = """\
simulation: {{stop_time: 1, step: 1.0e-3, solver: rk4}}
blocks:
  cnt: {{type: fmu, path: {path}, kind: cs, outputs: {{count: count, x: x}}}}
log: [cnt.count]
metrics:
  n: {{kind: final, signal: cnt.count}}
"""


def test_a_terminated_variant_is_finished_and_not_run_again(test_fmus, tmp_path):
    """The counter FMU asks to terminate at t = 0.5 s (its supervised run: status terminated,
    exit 0): an ok row with a note, taken from its folder on a rerun like an ok one."""
    f = tmp_path / "c.yaml"
    f.write_text(COUNTER.format(path=test_fmus["counter"]))
    text = "grid:\n  simulation.stop_time: [0.3, 1.0]\n"
    rc, _, stderr, out = sweep((f, tmp_path), text, "--workers", "2")
    assert rc == 0, stderr
    rows = read_summary(out)
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert [r["message"] for r in rows] == ["", "terminated at t = 0.5 s by 'cnt'"]
    assert [float(r["n"]) for r in rows] == [3.0, 5.0]
    assert json.loads((out / "001" / "run.json").read_text())["status"] == "terminated"
    rc, _, stderr, _ = sweep((f, tmp_path), text, "--workers", "2")
    assert rc == 0 and stderr.count("not run again") == 2, stderr
    assert read_summary(out) == rows


def on_dask(files, text, *args):
    """``sweep`` on a local Dask cluster of two worker processes (one thread each)."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        return sweep(files, text, "--scheduler", cluster.scheduler_address, *args,
                     run=fmuloop_process)


def test_eight_variants_two_crash_one_hangs_on_dask(files):
    rc, _, stderr, out = on_dask(files, EIGHT, "--timeout", "3")
    check_eight(rc, stderr, out, files[0])


KILLER = """\
variants:
  - {blocks.plant.start.crash_mode: 0}
  - {blocks.plant.start.crash_mode: 5}      # SIGKILL to the worker process
  - {blocks.plant.start.crash_mode: 0}
"""


@pytest.mark.parametrize("retries", [0, 1])
def test_a_dying_local_worker_is_its_variants_row(files, retries):
    rc, _, stderr, out = sweep(files, KILLER, "--workers", "2", "--retries", str(retries))
    check_killer(rc, out, retries)
    # a variant run again after its worker died gets a line saying so
    died = "the worker process running it died (killed from outside or out of memory)"
    assert (f"fmuloop: sweep: 001: {died}; running it again (retry 1 of 1)" in stderr) \
        == bool(retries), stderr
    assert f"001: {died}; running it again (retry 2" not in stderr
    assert "000: the worker process running it died" not in stderr


def test_a_dying_dask_worker_is_its_variants_row(files):
    rc, _, _, out = on_dask(files, KILLER, "--retries", "0")
    check_killer(rc, out, 0)


def check_killer(rc, out, retries: int) -> None:
    """001 (whose FMU kills its worker) is a crashed row after ``retries + 1`` deaths, with
    its flushed signals and run.json; the others are ok; no temporary file anywhere."""
    assert rc == 1
    rows = read_summary(out)
    assert [r["status"] for r in rows] == ["ok", "crashed", "ok"]
    assert rows[1]["message"] == (
        f"crashed: the worker process running this variant died {retries + 1} time(s) (killed "
        f"from outside or out of memory); it is run again at most {retries} time(s) "
        f"(--retries {retries})")
    assert json.loads((out / "001" / "run.json").read_text())["status"] == "crashed"
    for r in rows:
        names = set(os.listdir(out / r["variant"]))
        assert names == (RESULT_FILES - {"metrics.json"} if r["variant"] == "001"
                         else RESULT_FILES), names


def test_ctrl_c_reaches_the_supervised_variant(files):
    """SIGINT to the sweep's main process only: the worker forwards it to the supervised run
    of its variant, which publishes; the rest is cancelled; the summary is written."""
    f, tmp = files
    s = tmp / "sweep.yaml"
    s.write_text("grid:\n  blocks.plant.start.fd1: [5.3, 5.4, 5.5]\n")
    out = tmp / "out"
    proc = subprocess.Popen([sys.executable, "-m", "fmuloop.runner", "sweep", str(f), str(s),
                             "--out", str(out), "--workers", "1",
                             "--set", "simulation.stop_time=500",
                             "--set", "blocks.plant.start.step_delay=0.0005"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _, err = interrupt_when_streaming(proc, out / "000" / "signals.csv.part", 5000)
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert [r["status"] for r in read_summary(out)] == ["interrupted", "cancelled", "cancelled"]
    run = json.loads((out / "000" / "run.json").read_text())
    assert run["status"] == "interrupted" and run["message"].startswith("interrupted at t = ")
    assert set(os.listdir(out / "000")) == RESULT_FILES
