"""Table 5-1 from the command a user runs (the sweep of diagrams/ch5_table5_1.yaml over
diagrams/ch5_ofb.yaml), the ranking of the dissertation in bands around the numbers this
implementation measured (seed 1, rk4, 1 ms, the documented 20 s runs, steady state 10-20 s);
what the network contributes; a wrong nominal inertia.

Dissertation (hardware): PID 0.4538 / 0.2700 deg, 6.5805 / 2.4133 N m; [1] 0.3552 / 0.2947,
8.6509 / 1.2585; proposed 0.1743 / 0.1740, 6.3484 / 0.6944 (error link 1 / 2, torque 1 / 2).
Measured here: PID 0.5553 / 1.438 deg, 7.790 / 2.304 N m; proposed 0.2353 / 0.4053 deg,
7.622 / 2.299 N m. Both torques are within 2 % of the inverse dynamics of (4-41) along x_d
(7.634 / 2.303 N m RMS): in simulation the torque is what the model's inertia and friction
need, so the controllers can only differ by their feedback noise.
"""
from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fmuloop.runner.app.api import load_diagram, run_diagram

DIAGRAMS = Path(__file__).resolve().parents[2] / "diagrams"
OFB = DIAGRAMS / "ch5_ofb.yaml"
MEASURED = {"PID": [0.5553, 1.438, 7.790, 2.304], "proposed": [0.2353, 0.4053, 7.622, 2.299]}
INVERSE_DYNAMICS_TORQUE = (7.634, 2.303)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    out = tmp_path_factory.mktemp("t51") / "sweep"
    p = subprocess.run([sys.executable, "-m", "fmuloop.runner", "sweep", str(OFB),
                        str(DIAGRAMS / "ch5_table5_1.yaml"), "--out", str(out), "--workers", "2"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    with open(out / "table.csv", newline="") as f:
        rows = list(csv.reader(f))
    return p.stdout, rows, out


def test_the_command_prints_table_5_1_beside_the_paper(table):
    stdout, rows, _ = table
    assert stdout.splitlines()[0].startswith("Table 5-1: steady-state (10-20 s) RMS")
    assert rows[0] == ["row", "error link 1 (deg)", "error link 2 (deg)", "torque link 1 (N m)",
                       "torque link 2 (N m)", "status"]
    assert [r[0] for r in rows[1:]] == ["PID", "paper", "proposed", "paper"]
    assert [float(v) for v in rows[2][1:5]] == [0.4538, 0.2700, 6.5805, 2.4133]
    assert [float(v) for v in rows[4][1:5]] == [0.1743, 0.1740, 6.3484, 0.6944]
    for line in ("PID ", "  paper", "proposed "):
        assert any(s.startswith(line) for s in stdout.splitlines()), line


def test_numbers_within_bands_and_the_ranking(table):
    _, rows, _ = table
    got = {r[0]: np.array([float(v) for v in r[1:5]]) for r in rows[1:] if r[0] != "paper"}
    for label, want in MEASURED.items():
        np.testing.assert_allclose(got[label], want, rtol=0.05, err_msg=label)
    pid, prop = got["PID"], got["proposed"]
    assert np.all(prop[:2] < 0.6 * pid[:2]), (prop, pid)          # paper: 0.38x and 0.64x
    # torques: proposed at most PID's (link 1 2 % lower, link 2 equal to 0.3 %), both at the
    # inverse dynamics torque of the trajectory
    assert prop[2] < pid[2] and prop[3] < 1.003 * pid[3], (prop, pid)
    for torque in (prop[2:], pid[2:]):
        np.testing.assert_allclose(torque, INVERSE_DYNAMICS_TORQUE, rtol=0.025)


def test_each_run_names_its_metrics_and_summary_has_labels(table):
    _, _, out = table
    for run in ("000", "001"):
        m = json.loads((out / run / "metrics.json").read_text())
        assert len(m["ss_rms_error"]) == 2 and len(m["ss_rms_torque"]) == 2
    with open(out / "summary.csv", newline="") as f:
        summary = list(csv.DictReader(f))
    assert [r["label"] for r in summary] == ["PID", "proposed"]
    assert all(r["status"] == "ok" for r in summary)


# ------------------------------------------------------------------ link 2 without friction
def inverse_dynamics_rms_torque(fd2: float, fs2: float) -> np.ndarray:
    """RMS over 10-20 s of the torque (4-41) needs to follow x_d of 5.6 exactly, per link, with
    link 2's viscous and static friction ``fd2``, ``fs2`` (link 1's as printed)."""
    p1, p2, p3 = 3.473, 0.196, 0.242
    t = np.linspace(0, 20, 400001)
    deg = np.pi / 180

    def xd(a, w, c):                 # q, q', q'' of a sin(w t)(1 - exp(-c t^3)), exact
        s, ds, dds = (1 - np.exp(-c * t ** 3), 3 * c * t ** 2 * np.exp(-c * t ** 3),
                      (6 * c * t - 9 * c ** 2 * t ** 4) * np.exp(-c * t ** 3))
        f, df, ddf = a * np.sin(w * t), a * w * np.cos(w * t), -a * w * w * np.sin(w * t)
        return f * s, df * s + f * ds, ddf * s + 2 * df * ds + f * dds
    q1, d1, dd1 = xd(30 * deg, 1.5, 0.01)
    q2, d2, dd2 = xd(30 * deg, 2.0, 0.05)
    c2, s2 = np.cos(q2), np.sin(q2)
    tau1 = ((p1 + 2 * p3 * c2) * dd1 + (p2 + p3 * c2) * dd2 - p3 * s2 * d2 * d1
            - p3 * s2 * (d1 + d2) * d2 + 5.3 * d1 + 8.45 * np.tanh(d1))
    tau2 = (p2 + p3 * c2) * dd1 + p2 * dd2 + p3 * s2 * d1 ** 2 + fd2 * d2 + fs2 * np.tanh(d2)
    w = t >= 10
    return np.sqrt([np.mean(tau1[w] ** 2), np.mean(tau2[w] ** 2)])


@pytest.fixture(scope="module")
def link2(table):
    """diagrams/ch5_table5_1_link2.yaml rerun into the folder of ``table``: its first two
    variants are that sweep's (resumed, not run again), the last two run the same
    controllers with link 2's printed friction removed."""
    out = table[2]
    p = subprocess.run([sys.executable, "-m", "fmuloop.runner", "sweep", str(OFB),
                        str(DIAGRAMS / "ch5_table5_1_link2.yaml"), "--out", str(out),
                        "--workers", "2"], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    assert p.stderr.count("finished before in") == 2           # PID, proposed: resumed
    with open(out / "table.csv", newline="") as f:
        rows = list(csv.reader(f))
    return {r[0]: np.array([float(v) for v in r[1:5]]) for r in rows[1:] if r[0] != "paper"}


def test_the_printed_model_cannot_give_the_papers_link_2_torque(link2):
    """The paper's proposed link-2 torque (0.6944 N m) is below the inverse dynamics of the
    printed model along x_d (2.303 N m) and above that of the model without link 2's
    friction (0.450); removing it brings the simulated torque to the latter and the link-2
    errors near the paper's (PID 0.286 deg, paper 0.270; proposed 0.152, paper 0.174),
    while the paper's PID torque (2.41) is the printed model's: no one plant of the printed
    form gives both rows. Measured: PID 0.5544 / 0.2858 deg, 7.780 / 0.4753 N m; proposed
    0.2039 / 0.1523 deg, 7.629 / 0.4494 N m."""
    printed, bare = inverse_dynamics_rms_torque(1.1, 2.35), inverse_dynamics_rms_torque(0, 0)
    np.testing.assert_allclose(printed, INVERSE_DYNAMICS_TORQUE, rtol=1e-3)
    np.testing.assert_allclose(bare, [7.634, 0.4498], rtol=1e-3)
    assert bare[1] < 0.6944 < printed[1]
    np.testing.assert_allclose(link2["PID"], MEASURED["PID"], rtol=0.05)       # unchanged
    np.testing.assert_allclose(link2["proposed"], MEASURED["proposed"], rtol=0.05)
    free_pid, free = link2["PID, no link-2 friction"], link2["proposed, no link-2 friction"]
    np.testing.assert_allclose(free_pid, [0.5544, 0.2858, 7.780, 0.4753], rtol=0.05)
    np.testing.assert_allclose(free, [0.2039, 0.1523, 7.629, 0.4494], rtol=0.05)
    np.testing.assert_allclose(free[2:], bare, rtol=0.02)          # the model's torque again
    assert free[1] < 0.6944 < link2["proposed"][3]
    assert abs(free_pid[1] / 0.2700 - 1) < 0.1 and abs(free[1] / 0.1740 - 1) < 0.15


# ------------------------------------------------------------------ what the network adds
@pytest.fixture(scope="module")
def network(shared_run):
    """Short (3 s) runs of the proposed loop: the mechanisms, not the table (the 20 s table is
    diagrams/ch5_network.yaml)."""
    short = ["simulation.stop_time=3"]
    cases = {"proposed": [], "frozen": ["blocks.dnn.params.adapt=false"],
             "removed": ["blocks.dnn.params.w_init=[0, 0]", "blocks.dnn.params.adapt=false",
                         "log=[ctrl.u_nn]"],
             "fast": ["blocks.dnn.params.gamma_w=200", "blocks.dnn.params.gamma_v1=200",
                      "blocks.dnn.params.gamma_v2=200"]}
    return {k: shared_run(OFB, short + v) for k, v in cases.items()}


def test_network_contribution_mechanisms(network):
    drift = {k: r.metrics["drift.weights"] for k, r in network.items()}
    assert drift["frozen"] == 0.0 and drift["removed"] == 0.0
    assert not network["removed"].signals["ctrl.u_nn"].any()       # W = 0: no feedforward
    # measured over 3 s: 9.0e-4 with the gains of 5.6, 0.30 with 1000 times them
    assert 1e-4 < drift["proposed"] < 1e-2, drift
    assert drift["fast"] > 100 * drift["proposed"], drift


# ------------------------------------------------------------------ wrong nominal model
def test_wrong_nominal_inertia_degrades_tracking_but_does_not_crash():
    """Observer and controller both use p1, p2, p3 30 % below the plant's (one --set each
    under parameters:, the same G in both): the run completes and the steady-state error grows. Measured: 0.2353 / 0.4053 deg ->
    0.3379 / 0.5900 deg. (30 % above the plant's gives 0.1838 / 0.3065 deg: a larger M in
    u = M [...] is a larger effective feedback gain.)"""
    sets = [f"parameters.{p}={0.7 * v}" for p, v in (("p1", 3.473), ("p2", 0.196), ("p3", 0.242))]
    r = run_diagram(load_diagram(OFB, sets), plots=False)
    err = np.array(r.metrics["ss_rms_error"])
    assert r.t[-1] == pytest.approx(20.0)
    assert np.all(np.isfinite(err))
    assert np.all(err > 1.3 * np.array(MEASURED["proposed"][:2])), err
    np.testing.assert_allclose(err, [0.3379, 0.5900], rtol=0.05)


def test_every_chapter_5_diagram_and_sweep_builds():
    """The diagrams and sweep files a user runs: loaded and built (validate), no time loop."""
    from fmuloop.runner.app.api import build
    from fmuloop.runner.app.sweep import check_variants, load_sweep

    for name in ("ch5_ofb", "ch5_pid", "ch5_figures"):
        build(load_diagram(DIAGRAMS / f"{name}.yaml"))
    for sweep in ("ch5_table5_1", "ch5_table5_1_link2", "ch5_network"):
        s = load_sweep(DIAGRAMS / f"{sweep}.yaml")
        check_variants(s, str(OFB), [])
        assert [v.label for v in s.variants][0] in ("PID", "proposed")
