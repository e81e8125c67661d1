"""Tunes survive evaluations that crash or hang (issue 13): such an evaluation is one failed
entry of the history (status ``crashed`` / ``timeout``, its cause, the objective's penalty),
the optimiser goes on, the results are written, the exit code is 1; a resumed tune runs such
evaluations again; locally and on a Dask
cluster, where an evaluation whose worker dies runs again at most ``--retries`` times.

The tuned ``ct`` is the crashing FMU's ``crash_time``: a run of 0.4 s crashes (or hangs) exactly
when ct < 0.4, so which evaluations fail is known from their values."""
from __future__ import annotations

import csv

import pytest

from ..cli.inproc import fmuloop, fmuloop_process
from .test_supervised import diagram

STOP = 0.4
PENALTY = 1000.0
TUNE = f"""\
parameters:
  ct: {{set: blocks.plant.start.crash_time, bounds: [0.1, 1.0]}}
  kp: {{set: blocks.ctrl.params.kp, bounds: [5, 50]}}
objective:
  weighted_sum: {{"u_rms[0]": 1, "u_rms[1]": 1}}
  penalty: {PENALTY:g}
optimizer: {{method: differential_evolution, budget: 8, options: {{popsize: 4, seed: 1}}}}
"""
ONE = TUNE.replace("  kp: {set: blocks.ctrl.params.kp, bounds: [5, 50]}\n", "") \
          .replace("budget: 8", "budget: 5")      # one parameter: a population of 5


def tune(built_fmus, tmp_path, mode: int, text: str, *args, run=fmuloop):
    f, t = tmp_path / "d.yaml", tmp_path / "t.yaml"
    f.write_text(diagram(built_fmus["crashing_robot"], "cs", mode, delay=0.0, stop=STOP))
    t.write_text(text)
    out = tmp_path / "out"
    rc, stdout, stderr = run("tune", f, t, "--out", out, *args)
    assert "Traceback" not in stderr, stderr
    with open(out / "history.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    return rc, stderr, rows, out


def check(rc, stderr, rows, out, status: str, cause: str, n: int) -> None:
    """Evaluations with ct < STOP are ``status`` rows whose message has ``cause``, scored
    with the penalty; the others are ok; the tune finished and says which failed."""
    assert len(rows) == n
    bad = [r for r in rows if float(r["ct"]) < STOP - 2e-3]
    good = [r for r in rows if float(r["ct"]) > STOP + 2e-3]
    assert bad and good and len(bad) + len(good) == n, [r["ct"] for r in rows]
    for r in bad:
        assert r["status"] == status and r["message"].startswith(f"{status}: "), r
        assert cause in r["message"], r["message"]
        assert float(r["objective"]) == PENALTY and r["u_rms[0]"] == ""
    for r in good:
        assert r["status"] == "ok" and float(r["objective"]) < 100, r
    assert rc == 1
    numbers = ", ".join(f"#{r['eval']}" for r in sorted(bad, key=lambda r: int(r["eval"])))
    assert stderr.splitlines()[-1] == (
        f"fmuloop: error: {len(bad)} of {n} evaluation(s) crashed or timed out: {numbers} "
        "(penalised; the results above are written)")
    assert (out / "best.yaml").is_file() and (out / "tune.json").is_file()


def test_crashing_evaluations_are_penalised_locally(built_fmus, tmp_path):
    rc, stderr, rows, out = tune(built_fmus, tmp_path, 1, TUNE, "--workers", "2")
    check(rc, stderr, rows, out, "crashed", "killed by signal SIGSEGV (11) in do_step", 8)
    # resuming: the ok evaluations come from the history, the crashed ones have not finished
    # and run again (and crash again); the history keeps one line per evaluation
    n_ok = sum(r["status"] == "ok" for r in rows)
    rc, stderr, again, out = tune(built_fmus, tmp_path, 1, TUNE, "--workers", "2")
    check(rc, stderr, again, out, "crashed", "killed by signal SIGSEGV (11) in do_step", 8)
    assert f"fmuloop: tune: {n_ok} evaluation(s) taken from" in stderr
    assert stderr.count(": crashed: ") == 8 - n_ok
    key = lambda r: (r["eval"], r["ct"], r["kp"], r["status"])  # noqa: E731
    assert sorted(map(key, again)) == sorted(map(key, rows))


def on_dask(built_fmus, tmp_path, mode, text, *args):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        return tune(built_fmus, tmp_path, mode, text, "--scheduler", cluster.scheduler_address,
                    *args, run=fmuloop_process)


def test_hanging_evaluations_time_out_on_dask(built_fmus, tmp_path):
    rc, stderr, rows, out = on_dask(built_fmus, tmp_path, 3, ONE, "--timeout", "2")
    check(rc, stderr, rows, out, "timeout", "exceeded its wall-clock limit of 2 s", 5)


def test_an_evaluation_whose_dask_worker_dies_runs_again_at_most_retries_times(built_fmus,
                                                                               tmp_path):
    """crash_mode 5: the FMU kills its process's parent, the Dask worker; with --retries 0 the
    evaluation's second start (the scheduler's reschedule) is refused, counted without a
    folder (the scheduler's metadata)."""
    rc, stderr, rows, out = on_dask(built_fmus, tmp_path, 5, ONE, "--retries", "0")
    check(rc, stderr, rows, out, "crashed", "the worker process running this variant died 1 "
          "time(s) (killed from outside or out of memory); it is run again at most 0 time(s) "
          "(--retries 0)", 5)



SCENARIOS = f"""\
parameters:
  ct: {{set: blocks.plant.start.crash_time, bounds: [0.1, 1.0]}}
scenarios:
  - {{label: short, simulation.stop_time: 0.25}}
  - {{label: long}}
objective:
  weighted_sum: {{"u_rms[0]": 1, "u_rms[1]": 1}}
  penalty: {PENALTY:g}
optimizer: {{method: differential_evolution, budget: 10, options: {{popsize: 10, seed: 1}}}}
"""


def test_a_crashing_scenario_is_penalised_and_runs_again_on_resume(built_fmus, tmp_path):
    """Every evaluation runs the FMU for 0.25 s (``short``) and 0.4 s (``long``); a run
    segfaults from ``ct`` on. With 0.25 < ct < 0.4 only the long scenario crashes: the
    evaluation is ``crashed`` and scores the penalty plus the short run's objective (sum), and
    the short run's metrics are in the history; a resumed tune runs such evaluations again
    (a crash has not finished) and takes the others from the history."""
    rc, stderr, rows, out = tune(built_fmus, tmp_path, 1, SCENARIOS, "--workers", "2")
    assert rc == 1 and len(rows) == 10
    ct = {r["eval"]: float(r["ct"]) for r in rows}
    half = [r for r in rows if 0.25 + 2e-3 < ct[r["eval"]] < STOP - 2e-3]
    fine = [r for r in rows if ct[r["eval"]] > STOP + 2e-3]
    assert half and fine, sorted(ct.values())
    for r in half:
        assert r["status"] == r["long: status"] == "crashed", r
        assert r["short: status"] == "ok" and float(r["short: u_rms[0]"]) > 0
        assert r["long: u_rms[0]"] == "" and float(r["long: objective"]) == PENALTY
        assert float(r["objective"]) == PENALTY + float(r["short: objective"])
        assert r["message"].startswith("crashed: in scenario 'long': the process running "
                                       "the time loop was killed by signal SIGSEGV (11)"), r
    for r in fine:
        assert r["status"] == "ok" and float(r["objective"]) < 100, r
    broken = sorted(int(r["eval"]) for r in rows if r["status"] == "crashed")
    assert stderr.splitlines()[-1] == (
        f"fmuloop: error: {len(broken)} of 10 evaluation(s) crashed or timed out: "
        + ", ".join(f"#{n}" for n in broken) + " (penalised; the results above are written)")
    rc, stderr, again, _ = tune(built_fmus, tmp_path, 1, SCENARIOS, "--workers", "2")
    assert rc == 1 and f"{10 - len(broken)} evaluation(s) taken from" in stderr
    assert stderr.count(": crashed: in scenario") == len(broken)
    key = lambda r: (r["eval"], r["ct"], r["status"], r["short: u_rms[0]"])  # noqa: E731
    assert sorted(map(key, again)) == sorted(map(key, rows))
