"""FMUBlock and FMUInstance in isolation: the bundled FMUs against the native robot, events and
the instance's lifecycle (faults in test_fmu_faults.py, arrays and start values in
test_fmu_arrays_starts.py; the fixture ``built_fmus`` builds the bundled FMUs once per session)."""
from __future__ import annotations

import math
import os

import numpy as np
import pytest

from fmuloop.blocks.plants import TwoLinkRobot
from fmuloop.fmus.factory import open_fmu
from fmuloop.fmus.block import FMUBlock
from fmuloop.errors import FMUError

from .robot_blocks import PARAMS, ROBOTS, START, fmu_file, rk4_me, robot, started, tau_d, torque


# ---------------------------------------------------------------- declarations
@pytest.mark.parametrize("name", ROBOTS)
def test_ports_states_units_feedthrough(built_fmus, name):
    me = robot(built_fmus, name, "me")
    assert me.type_name == "fmu" and me.kind == "me"
    assert me.in_shapes() == {"u": (2,), "tau_d": (2,)} and me.out_shapes() == {"x": (4,)}
    assert me.state_shapes() == {"x": (4,)}
    assert me.in_ports["u"].unit == "N.m" and me.out_ports["x"].unit == "rad|rad/s"
    assert me.feedthrough == {"x": ()}            # outputs are states: no feedthrough
    assert me.sample_period is None and not me.inherit_sample_period
    cs = robot(built_fmus, name, "cs")
    assert cs.states == {} and cs.feedthrough == {"x": ()}
    assert cs.sample_period is None and cs.inherit_sample_period   # runner sets simulation.step
    assert robot(built_fmus, name, "cs", step=2e-3).sample_period == 2e-3
    default = FMUBlock(path=str(fmu_file(built_fmus, name)))       # ME first, all outputs
    assert default.kind == "me" and list(default.out_ports) == ["q1", "q2", "dq1", "dq2"]


def test_local_derivative_output_is_feedthrough(built_fmus):
    blk = FMUBlock(path=str(fmu_file(built_fmus, "two_link_robot")), kind="me",
                   inputs={"u": ["tau1", "tau2"]}, outputs={"acc": ["der(dq1)", "der(dq2)"]})
    assert blk.feedthrough == {"acc": ("u",)}
    forced = FMUBlock(path=str(fmu_file(built_fmus, "two_link_robot")), kind="me",
                      inputs={"u": ["tau1", "tau2"]}, outputs={"q": ["q1"]}, direct_feedthrough=True)
    assert forced.feedthrough == {"q": ("u",)}


# ---------------------------------------------------------------- numerics
@pytest.mark.parametrize("name", ROBOTS)
def test_me_derivatives_equal_native_block(built_fmus, name):
    blk = robot(built_fmus, name, "me")
    native = TwoLinkRobot(**PARAMS)
    rng = np.random.default_rng(7)
    x0 = started(blk)
    try:
        assert np.array_equal(x0, np.zeros(4))
        worst = 0.0
        for _ in range(200):
            x = rng.uniform(-3, 3, 4)
            u, td = rng.uniform(-20, 20, 2), rng.uniform(-2, 2, 2)
            y, dx = blk.evaluate(0.25, x={"x": x}, u={"u": u, "tau_d": td})
            yn, dxn = native.evaluate(0.25, x={"q": x[:2], "dq": x[2:]}, u={"u": u, "tau_d": td})
            assert np.array_equal(y["x"], x)
            assert np.array_equal([blk._fmu.get_value(n) for n in ("q1", "q2", "dq1", "dq2")], x)
            worst = max(worst, float(np.max(np.abs(dx["x"] - np.r_[dxn["q"], dxn["dq"]]))))
        assert worst <= 1e-12
    finally:
        blk.stop()


@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("step,substeps", [(1e-3, 1), (4e-3, 4)])
def test_cs_dostep_matches_me_rk4(built_fmus, name, step, substeps):
    """CS integrates with RK4 substeps of cs_max_step = 1 ms, inputs held: the same as RK4 on the
    ME block with a 1 ms step and the inputs held over each communication step."""
    cs = robot(built_fmus, name, "cs", step=step, start=dict(START, q1_0=0.3, dq2_0=-0.5))
    me = robot(built_fmus, name, "me", start=dict(START, q1_0=0.3, dq2_0=-0.5))
    started(cs)
    x0 = started(me)
    n_comm = int(round(0.5 / step))
    y = (np.zeros(4),)
    try:
        x_me = x0.copy()
        dx = (np.zeros(4),)
        h = step / substeps
        for k in range(n_comm):
            t = k * step
            u = (torque(t), tau_d(t))
            cs.output(t, (), u, y)
            assert np.allclose(y[0], x_me, rtol=0, atol=1e-12), t
            cs.update(t, (), u)
            for j in range(substeps):            # RK4 with u held over the communication step
                ts = t + j * h
                ks = []
                for c in (0.0, 0.5, 0.5, 1.0):
                    xs = x_me if not ks else x_me + c * h * ks[-1]
                    me.derivative(ts + c * h, (xs,), u, dx)
                    ks.append(dx[0].copy())
                x_me = x_me + h / 6.0 * (ks[0] + 2 * ks[1] + 2 * ks[2] + ks[3])
        cs.output(n_comm * step, (), (torque(0), tau_d(0)), y)
        assert np.max(np.abs(y[0] - x_me)) <= 1e-12
        assert np.max(np.abs(x_me - x0)) > 0.05      # it moved
    finally:
        cs.stop()
        me.stop()


def test_fmi2_and_fmi3_agree(built_fmus):
    ends = []
    for name in ROBOTS:
        blk = robot(built_fmus, name, "me")
        try:
            ends.append(rk4_me(blk, started(blk), 1e-3, 300))
        finally:
            blk.stop()
    assert np.array_equal(ends[0], ends[1])


def test_pythonfmu_robot_matches_c_robot(built_fmus):
    path = fmu_file(built_fmus, "two_link_robot_pythonfmu")
    blk = FMUBlock(path=str(path), inputs={"u": ["tau1", "tau2"]},
                   outputs={"x": ["q1", "q2", "dq1", "dq2"]}, step=1e-3, name="pyplant")
    assert blk.kind == "cs"                 # PythonFMU offers co-simulation only
    assert blk.feedthrough == {"x": ()}     # no ModelStructure dependencies: CS lag choice
    ref = robot(built_fmus, "two_link_robot", "cs", step=1e-3, start={})
    y, yr = (np.zeros(4),), (np.zeros(4),)
    started(blk)
    started(ref)
    try:
        for k in range(300):
            t = k * 1e-3
            u = (torque(t),)
            blk.output(t, (), u, y)
            blk.update(t, (), u)
            ref.output(t, (), (torque(t), np.zeros(2)), yr)
            ref.update(t, (), (torque(t), np.zeros(2)))
        blk.output(0.3, (), u, y)
        ref.output(0.3, (), (torque(0.3), np.zeros(2)), yr)
        assert np.max(np.abs(yr[0])) > 0.05
        assert np.max(np.abs(y[0] - yr[0])) <= 1e-12     # same RK4, same operation order
    finally:
        blk.stop()
        ref.stop()


@pytest.mark.parametrize("name", ["bouncing_ball", "bouncing_ball_fmi3"])
def test_bouncing_ball_state_event(built_fmus, name):
    """The master's event protocol, by hand: RK4 steps, event indicators after each step,
    bisection on a sign change, handle_event, step_completed."""
    blk = FMUBlock(path=str(fmu_file(built_fmus, name)), kind="me", name="ball")
    assert blk.n_event_indicators == 1 and blk.states == {"x": 2}
    x = started(blk).copy()
    g, e, h0 = 9.81, 0.7, 1.0
    z0, z1, dx, y = np.zeros(1), np.zeros(1), (np.zeros(2),), (np.zeros(1), np.zeros(1))

    def rk4(t, x, h):
        ks = []
        for c in (0.0, 0.5, 0.5, 1.0):
            blk.derivative(t + c * h, (x if not ks else x + c * h * ks[-1],), (), dx)
            ks.append(dx[0].copy())
        return x + h / 6.0 * (ks[0] + 2 * ks[1] + 2 * ks[2] + ks[3])

    try:
        t, h, bounces = 0.0, 1e-3, []
        blk.event_indicators(t, (x,), (), z0)
        assert blk.next_event_time() == math.inf
        while t < 1.2:
            xn = rk4(t, x, h)
            blk.event_indicators(t + h, (xn,), (), z1)
            if z0[0] * z1[0] < 0:
                lo, hi = 0.0, h
                while hi - lo > 1e-13:
                    mid = 0.5 * (lo + hi)
                    blk.event_indicators(t + mid, (rk4(t, x, mid),), (), z1)
                    lo, hi = (lo, mid) if z0[0] * z1[0] < 0 else (mid, hi)
                t, x = t + hi, rk4(t, x, hi)
                xv = (x,)
                assert blk.handle_event(t, xv, ()) is True     # states reset in place
                bounces.append((t, x.copy()))
            else:
                t, x = t + h, xn
            assert blk.step_completed(t, (x,), ()) is False
            blk.event_indicators(t, (x,), (), z0)
        t1 = math.sqrt(2 * h0 / g)
        assert len(bounces) == 2
        assert abs(bounces[0][0] - t1) < 1e-9
        assert abs(bounces[0][1][0]) < 1e-9 and abs(bounces[0][1][1] - e * g * t1) < 1e-8
        assert abs(bounces[1][0] - (t1 + 2 * e * g * t1 / g)) < 1e-8
        blk.output(t, (x,), (), y)
        assert y[0][0] == x[0] and y[1][0] == x[1]
    finally:
        blk.stop()


# ---------------------------------------------------------------- lifecycle
def test_instance_frees_and_deletes_on_every_exit(built_fmus):
    path = fmu_file(built_fmus, "two_link_robot")
    with open_fmu(path, kind="cs", name="plant") as fmu:
        d = fmu.unzip_dir
        assert os.path.isdir(d)
        fmu.initialize({"p1": 3.5})
        assert fmu.get_value("p1") == 3.5
    assert not os.path.exists(d) and fmu.fmu is None and fmu.closed
    with pytest.raises(ZeroDivisionError):
        with open_fmu(path, kind="me") as fmu:
            d = fmu.unzip_dir
            fmu.initialize()
            1 / 0
    assert not os.path.exists(d) and fmu.fmu is None
    fmu.close()                                           # idempotent


def test_stop_is_idempotent_and_restart_resets(built_fmus):
    blk = robot(built_fmus, "two_link_robot", "cs", step=1e-3)
    y = (np.zeros(4),)
    for _ in range(2):
        started(blk)
        for k in range(50):
            blk.update(k * 1e-3, (), (np.ones(2) * 20, np.zeros(2)))
        blk.output(0.05, (), (), y)
        first = y[0].copy()
        blk.stop()
        blk.stop()
    assert np.array_equal(first, y[0]) and np.any(first != 0)
    with pytest.raises(FMUError, match="not running"):
        blk.output(0.0, (), (), y)
