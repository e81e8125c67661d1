"""`fmuloop sweep` is resumable: a rerun into the same --out skips the variants that finished
there (same resolved diagram), reruns the ones that failed, changed or never ran; --fresh runs
all."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

CMD = [sys.executable, "-m", "fmuloop.runner", "sweep"]
PD = str(Path(__file__).resolve().parents[2] / "diagrams" / "pd_robot.yaml")
SETS = ["--set", "simulation.stop_time=0.2",
        "--set", "metrics.rms_all={kind: rms, signal: plant.q, reference: ref.q}"]
SWEEP = """\
variants:
  - {label: soft, blocks.ctrl.params.kp: 10}
  - {label: stiff, blocks.ctrl.params.kp: 30}
  - {label: broken, blocks.ctrl.params.kp: 1.0e+300}
"""


def sweep(tmp: Path, text: str, *args):
    f = tmp / "sweep.yaml"
    f.write_text(text)
    p = subprocess.run(CMD + [PD, str(f), "--out", str(tmp / "out"), "--workers", "2", *SETS,
                              *args], capture_output=True, text=True, timeout=300)
    assert "Traceback" not in p.stderr, p.stderr
    return p


def skipped(p) -> list[str]:
    return sorted(line.split("] ")[1].split()[0] for line in p.stderr.splitlines()
                  if "not run again" in line)


def test_rerun_skips_what_finished_and_reruns_the_rest(tmp_path):
    first = sweep(tmp_path, SWEEP)
    assert first.returncode == 1 and "1 of 3 variant(s) failed: 002" in first.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    again = sweep(tmp_path, SWEEP)
    # the two finished variants are not run again; the failed one is (and fails again)
    assert skipped(again) == ["000", "001"], again.stderr
    assert "002 failed" in again.stderr
    assert json.loads((tmp_path / "out" / "summary.json").read_text()) == summary
    assert again.stdout.splitlines()[:5] == first.stdout.splitlines()[:5]
    # a changed value runs again; the unchanged variant is still taken from its folder
    changed = sweep(tmp_path, SWEEP.replace("kp: 30", "kp: 40"))
    assert skipped(changed) == ["000"], changed.stderr
    rows = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert rows[1]["values"] == {"blocks.ctrl.params.kp": 40}
    assert rows[1]["metrics"] != summary[1]["metrics"]
    # --fresh runs everything
    fresh = sweep(tmp_path, SWEEP, "--fresh")
    assert skipped(fresh) == [] and fresh.stderr.count(" ok (") == 2


def test_completed_run_loads_the_diagram_only_for_a_finished_run(tmp_path):
    """The resume check of a fresh --out loads no diagram (a sweep of n variants would load
    each once more for nothing); the loader runs once a run.json says finished, and its
    errors are the caller's."""
    from fmuloop.runner.app.sweep_workers import completed_run

    calls = []

    def data():
        calls.append(1)
        return {"a": 1}
    assert completed_run(tmp_path / "never", data) is None
    (tmp_path / "run.json").write_text(json.dumps({"status": "failed: x"}))
    assert completed_run(tmp_path, data) is None and calls == []
    (tmp_path / "run.json").write_text(json.dumps({"status": "ok", "wall_time_s": 0.5}))
    (tmp_path / "diagram.resolved.yaml").write_text("# resolved\na: 1\n")
    (tmp_path / "metrics.json").write_text(json.dumps({"m": 2.0}))
    r = completed_run(tmp_path, data)
    assert calls == [1] and r["status"] == "ok" and r["resumed"] and r["metrics"] == {"m": 2.0}
    assert completed_run(tmp_path, {"a": 2}) is None

    def broken():
        raise ValueError("not a diagram")
    try:
        completed_run(tmp_path, broken)
    except ValueError as err:
        assert "not a diagram" in str(err)
    else:
        raise AssertionError("the loader's error was swallowed")
