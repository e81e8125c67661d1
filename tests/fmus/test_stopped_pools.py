"""SIGTERM and SIGHUP to a `fmuloop sweep` or `fmuloop tune` parent stop it as Ctrl-C does
(exit 130, the interrupted variants' files published) and leave no process behind: every
process it started (the local pool's workers, the supervised runs of their FMU variants, any
helper of multiprocessing) is gone once the parent has exited. Real FMUs, the real command
line, the process tree read from /proc."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .diagrams import robot_fmu_diagram

pytestmark = pytest.mark.skipif(not os.path.isdir("/proc/self/task"),
                                reason="reads the process tree from /proc (Linux)")

TUNE = """\
parameters:
  kp: {set: blocks.ctrl.params.kp, bounds: [5, 50]}
objective:
  distance: {"x_final[0]": 0.5}
optimizer:
  - {method: differential_evolution, budget: 8, options: {popsize: 4, seed: 1}}
"""


def _stat(pid: int) -> tuple[int, str, int] | None:
    """(parent pid, state, start time) of ``pid`` from /proc, None if it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()
    return int(fields[1]), fields[0], int(fields[19])


def descendants(root: int) -> dict[int, int]:
    """Every living descendant of ``root``: pid -> start time (to tell a reused pid)."""
    parents = {}
    for name in os.listdir("/proc"):
        if name.isdigit() and (st := _stat(int(name))) is not None and st[1] != "Z":
            parents[int(name)] = st
    found, todo = {}, [root]
    while todo:
        p = todo.pop()
        for pid, (ppid, _, start) in parents.items():
            if ppid == p and pid not in found:
                found[pid] = start
                todo.append(pid)
    return found


def alive(pids: dict[int, int]) -> list[int]:
    """Those of ``pids`` still running (not a zombie, not a new process of a reused pid)."""
    out = []
    for pid, start in pids.items():
        st = _stat(pid)
        if st is not None and st[2] == start and st[1] != "Z":
            out.append(pid)
    return out


def stop_when_busy(cmd: list[str], expect: int, sig: int, cwd: Path):
    """Start ``cmd``; once ``expect`` descendants have run for a moment, send ``sig`` to the
    parent alone; return (exit code, stderr, every descendant seen, those alive after)."""
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         cwd=cwd, preexec_fn=lambda: signal.signal(signal.SIGINT,
                                                                   signal.SIG_DFL))
    seen: dict[int, int] = {}
    deadline, since = time.time() + 90, None
    while time.time() < deadline:
        assert p.poll() is None, p.communicate()
        now = descendants(p.pid)
        seen.update(now)
        if len(now) >= expect:
            since = since or time.time()
            if time.time() - since > 1.0:
                break
        time.sleep(0.05)
    assert len(seen) >= expect, (seen, expect)
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    left = alive(seen)
    for _ in range(20):                 # a last moment for exits already under way
        if not left:
            break
        time.sleep(0.05)
        left = alive(seen)
    return p.returncode, err, seen, left


def long_robot(built_fmus, tmp_path: Path) -> Path:
    """A diagram of the robot FMU (co-simulation, supervised) that runs for minutes."""
    d = tmp_path / "d.yaml"
    d.write_text(robot_fmu_diagram(built_fmus["two_link_robot"], "cs", stop=300,
                                   metrics="  x_final: {kind: final, signal: plant.x}"))
    return d


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"])
def test_a_stopped_sweep_leaves_no_process(built_fmus, tmp_path, sig):
    d = long_robot(built_fmus, tmp_path)
    (tmp_path / "sweep.yaml").write_text("grid:\n  blocks.ctrl.params.kp: [10, 20, 30]\n")
    out = tmp_path / "out"
    # two workers, each running a supervised FMU variant: four descendants at least
    rc, err, seen, left = stop_when_busy(
        [sys.executable, "-m", "fmuloop.runner", "sweep", str(d), "sweep.yaml", "--out",
         str(out), "--workers", "2"], 4, sig, tmp_path)
    assert left == [], f"still running after the sweep exited: {left} of {sorted(seen)}"
    assert rc == 130 and "Traceback" not in err, err
    summary = json.loads((out / "summary.json").read_text())
    assert [s["status"] for s in summary] == ["interrupted", "interrupted", "cancelled"]
    for v in ("000", "001"):
        info = json.loads((out / v / "run.json").read_text())
        assert info["status"] == "interrupted" and info["steps"] > 0, info
    assert not list(out.rglob("*.part")), list(out.rglob("*.part"))


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP], ids=["SIGTERM", "SIGHUP"])
def test_a_stopped_tune_leaves_no_process(built_fmus, tmp_path, sig):
    d = long_robot(built_fmus, tmp_path)
    (tmp_path / "tune.yaml").write_text(TUNE)
    out = tmp_path / "out"
    rc, err, seen, left = stop_when_busy(
        [sys.executable, "-m", "fmuloop.runner", "tune", str(d), "tune.yaml", "--out",
         str(out), "--workers", "2"], 4, sig, tmp_path)
    assert left == [], f"still running after the tune exited: {left} of {sorted(seen)}"
    assert rc == 130 and "Traceback" not in err, err
    assert json.loads((out / "tune.json").read_text())["status"] == "interrupted"


def test_a_killed_sweep_takes_its_workers_with_it(built_fmus, tmp_path):
    """SIGKILL leaves the parent no time to stop its pool: the workers learn of its death
    (PR_SET_PDEATHSIG), stop their variants as SIGTERM does (files published, status
    interrupted) and exit, their supervised runs with them."""
    d = long_robot(built_fmus, tmp_path)
    (tmp_path / "sweep.yaml").write_text("grid:\n  blocks.ctrl.params.kp: [10, 20, 30]\n")
    out = tmp_path / "out"
    p = subprocess.Popen([sys.executable, "-m", "fmuloop.runner", "sweep", str(d), "sweep.yaml",
                          "--out", str(out), "--workers", "2"], cwd=tmp_path,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    seen: dict[int, int] = {}
    deadline, since = time.time() + 90, None
    while time.time() < deadline and (since is None or time.time() - since < 1.0):
        assert p.poll() is None
        now = descendants(p.pid)
        seen.update(now)
        since = since or (time.time() if len(now) >= 4 else None)
        time.sleep(0.05)
    p.kill()
    p.wait()
    deadline = time.time() + 30
    while (left := alive(seen)) and time.time() < deadline:
        time.sleep(0.05)
    assert left == [], f"still running after the sweep was killed: {left} of {sorted(seen)}"
    for v in ("000", "001"):
        assert json.loads((out / v / "run.json").read_text())["status"] == "interrupted"
