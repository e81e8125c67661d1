"""Lossless results (issue 25, item 1): every completed step survives whatever ends a run.

* An FMU that SIGSEGVs at t = 0.5 s within the first 100 ms of wall time (no flush of the
  signals has happened yet): the C and the PythonFMU robot. The published rows are exactly
  those of a run that stopped at t = 0.5 s, and run.json and metrics.json agree.
* SIGTERM at random moments to ``fmuloop run``, in-process and supervised: complete files
  that end at the same step, status ``interrupted``, nothing temporary left (a few trials
  here; bench/bench_stop_trials.py runs 20 of each).
* SIGHUP as Ctrl-C; a full disk (a file size limit) in-process and supervised.
"""
from __future__ import annotations

import json
import random
import resource
import signal
import subprocess

import numpy as np
import pytest

from ..cli.test_bad_input import GOOD
from .diagrams import robot_fmu_diagram
from .stop_trials import CMD, RESULTS, check_folder, read_rows, stop_at

H = 1e-3
METRICS = "  x_final: {kind: final, signal: plant.x}\n  u_rms: {kind: rms, signal: ctrl.u}"


def crash_diagram(fmu, mode: int, stop: float) -> str:
    return robot_fmu_diagram(fmu, "cs", stop=stop, step=H, metrics=METRICS,
                             start={"crash_time": 0.5, "crash_mode": mode, "step_delay": 0.0})


@pytest.mark.parametrize("stem", ["crashing_robot", "crashing_robot_pythonfmu"])
def test_a_crash_before_the_first_flush_keeps_every_completed_step(built_fmus, tmp_path,
                                                                   stem):
    if stem not in built_fmus:
        pytest.skip("pythonfmu is not installed")
    fmu = built_fmus[stem]
    crash, ref = tmp_path / "crash.yaml", tmp_path / "ref.yaml"
    crash.write_text(crash_diagram(fmu, 1, stop=1.0))
    ref.write_text(crash_diagram(fmu, 0, stop=0.5))
    p = subprocess.run(CMD + ["run", str(crash), "--out", str(tmp_path / "c"), "--no-plots"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 1 and "Traceback" not in p.stderr
    assert "killed by signal SIGSEGV (11)" in p.stderr
    assert "after t = 0.5 s (its last completed step)" in p.stderr, p.stderr
    q = subprocess.run(CMD + ["run", str(ref), "--out", str(tmp_path / "r"), "--no-plots"],
                       capture_output=True, text=True, timeout=120)
    assert q.returncode == 0, q.stderr
    # every row up to the last completed step (t = 0.5: the crash is in the doStep after it)
    header, data, lines = read_rows(tmp_path / "c" / "signals.csv")
    _, _, ref_lines = read_rows(tmp_path / "r" / "signals.csv")
    assert len(lines) == 501 and lines == ref_lines
    run = json.loads((tmp_path / "c" / "run.json").read_text())
    assert run["status"] == "crashed" and run["signal"] == "SIGSEGV"
    assert run["t_end"] == 0.5 and run["steps"] == 500 and run["rows"] == 501
    assert run["metrics_up_to_t"] == 0.5
    assert run["wall_time_s"] < 30
    m = json.loads((tmp_path / "c" / "metrics.json").read_text())
    m_ref = json.loads((tmp_path / "r" / "metrics.json").read_text())
    for k in m_ref:
        np.testing.assert_allclose(m[k], m_ref[k], rtol=1e-12)
    np.testing.assert_allclose(m["x_final"], data[-1, 1:5], rtol=1e-9)
    assert {p.name for p in (tmp_path / "c").iterdir()} == RESULTS


NATIVE = GOOD.replace("stop_time: 0.1", "stop_time: 4").replace(
    "log: [plant.q]", "log: [plant.q, ctrl.u]\nmetrics:\n  q_final: {kind: final, signal: plant.q}")


def stop_diagram(built_fmus, supervised: bool, stop: float) -> tuple[str, str, int]:
    """(diagram text, its final metric, the columns it covers) of a run of ``stop`` s."""
    if supervised:
        return (robot_fmu_diagram(built_fmus["two_link_robot"], "cs", stop=stop, step=H,
                                  metrics="  q_final: {kind: final, signal: plant.x}"),
                "q_final", 4)
    return NATIVE.replace("stop_time: 4", f"stop_time: {stop:g}"), "q_final", 2


@pytest.mark.parametrize("supervised", [False, True], ids=["in-process", "supervised"])
def test_sigterm_at_random_moments_leaves_agreeing_files(built_fmus, tmp_path, supervised):
    """Random moments (startup, compile, the loop, publishing, after the end) and one surely
    inside the loop: every outcome is consistent. 20 per case: bench/bench_stop_trials.py."""
    text, final, columns = stop_diagram(built_fmus, supervised, 60.0)
    f = tmp_path / "d.yaml"
    f.write_text(text)
    rng = random.Random(25 + supervised)
    seen = []
    for k in range(3):
        out = tmp_path / f"out{k}"
        args = ["run", f, "--out", out, "--no-plots", "--no-progress"]
        if k == 0:
            rc, err = stop_at(args, out, 0.0, streaming=out / "signals.csv.part")
        else:
            rc, err = stop_at(args, out, rng.uniform(0.0, 5.0))
        seen.append(check_folder(out, rc, err, 60.0, final, columns))
    assert seen[0] == "interrupted", seen


def test_sighup_is_ctrl_c(tmp_path):
    f = tmp_path / "d.yaml"
    f.write_text(NATIVE.replace("stop_time: 4", "stop_time: 300"))
    out = tmp_path / "out"
    p = subprocess.Popen(CMD + ["run", str(f), "--out", str(out), "--no-plots"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    part = out / "signals.csv.part"
    while not (part.exists() and part.stat().st_size > 20000):
        assert p.poll() is None, p.communicate()
    p.send_signal(signal.SIGHUP)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130 and err.startswith("fmuloop: interrupted by SIGHUP at t = ")
    assert check_folder(out, p.returncode, err, 300.0, "q_final", 2) == "interrupted"
    run = json.loads((out / "run.json").read_text())
    assert err.strip() == f"fmuloop: {run['message']} [partial results in {out}]"


def _file_size_limit(nbytes: int):
    def limit():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)     # a write past it fails (EFBIG)
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))
    return limit


@pytest.mark.parametrize("supervised", [False, True], ids=["in-process", "supervised"])
def test_a_full_disk_keeps_signals_metrics_and_run_json_in_agreement(built_fmus, tmp_path,
                                                                    supervised):
    """The signal file stops growing (a file size limit: writes past it fail as on a full
    disk): the run fails with one line, and what was published ends at one step."""
    if supervised:
        text = robot_fmu_diagram(built_fmus["two_link_robot"], "cs", stop=20.0, step=H,
                                 metrics="  q_final: {kind: final, signal: plant.x}")
        columns = 4
    else:
        text, columns = NATIVE.replace("stop_time: 4", "stop_time: 20"), 2
    f = tmp_path / "d.yaml"
    f.write_text(text)
    out = tmp_path / "out"
    p = subprocess.run(CMD + ["run", str(f), "--out", str(out), "--no-plots"],
                       capture_output=True, text=True, timeout=300,
                       preexec_fn=_file_size_limit(600_000))
    assert p.returncode == 1 and p.stderr.count("\n") == 1 and "Traceback" not in p.stderr
    assert "writing results to" in p.stderr and "failed at t = " in p.stderr, p.stderr
    _, data, lines = read_rows(out / "signals.csv")
    run = json.loads((out / "run.json").read_text())
    assert run["status"].startswith("failed: writing results to")
    assert 0 < len(data) < 20001
    assert lines[-1].split(",")[0] == f"{run['t_end']:.12g}" and run["steps"] == len(data) - 1
    assert run["metrics_up_to_t"] == run["t_end"]
    m = json.loads((out / "metrics.json").read_text())
    np.testing.assert_allclose(m["q_final"], data[-1, 1:1 + columns], rtol=1e-9)
    assert {q.name for q in out.iterdir()} == RESULTS
