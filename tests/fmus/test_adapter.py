"""FMUBlock and FMUInstance in isolation: the bundled FMUs against the native robot, events,
and every fault path (the fixture ``built_fmus`` builds the bundled FMUs once per session)."""
from __future__ import annotations

import math
import os
import re
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fmuloop.blocks.plants import TwoLinkRobot
from fmuloop.fmus.factory import open_fmu
from fmuloop.fmus.block import FMUBlock
from fmuloop.fmus.info import describe
from fmuloop.errors import FMUError, FmuloopError, ParameterError

ROBOTS = ["two_link_robot", "two_link_robot_fmi3"]
IO = dict(inputs={"u": ["tau1", "tau2"], "tau_d": ["td1", "td2"]},
          outputs={"x": ["q1", "q2", "dq1", "dq2"]})
PARAMS = dict(p1=3.3, p2=0.21, p3=0.25, fd=(5.0, 1.2), fs=(8.45, 2.35))
START = {"p1": 3.3, "p2": 0.21, "p3": 0.25, "fd1": 5.0, "fd2": 1.2, "fs1": 8.45, "fs2": 2.35}


def fmu_file(built_fmus, name: str) -> Path:
    if name not in built_fmus:
        pytest.fail(f"built_fmus has no {name!r} (has {sorted(built_fmus)})")
    return Path(built_fmus[name])


def robot(built_fmus, name, kind, **kw) -> FMUBlock:
    args = dict(IO, start=dict(START), name="plant")
    args.update(kw)
    return FMUBlock(path=str(fmu_file(built_fmus, name)), kind=kind, **args)


def started(blk: FMUBlock, u=None, t0: float = 0.0):
    """``start`` and the ``initialize`` hook (the inputs at t0, zeros by default), as the
    master calls them: returns the initial state vector (kind me) or None."""
    blk.start(t0, None)
    x = tuple(np.zeros(s) for s in blk.state_shapes().values())
    if u is None:
        u = tuple(np.zeros(s) for s in blk.in_shapes().values())
    blk.initialize(t0, x, u)
    return x[0] if x else None


def torque(t: float) -> np.ndarray:
    return np.array([10.0 * math.sin(3.0 * t) + 2.0, -4.0 * math.cos(2.0 * t)])


def tau_d(t: float) -> np.ndarray:
    return np.array([0.5 * math.sin(t), 0.2])


def rk4_me(blk: FMUBlock, x0: np.ndarray, h: float, n: int) -> np.ndarray:
    """RK4 on the ME block with the inputs held over each step (zero-order hold, as CS does)."""
    x = x0.copy()
    dx = (np.zeros(4),)
    for k in range(n):
        t = k * h
        u = (torque(t), tau_d(t))
        ks = []
        for c, xs in ((0.0, x), (0.5, None), (0.5, None), (1.0, None)):
            if xs is None:
                xs = x + c * h * ks[-1]
            blk.derivative(t + c * h, (xs,), u, dx)
            ks.append(dx[0].copy())
        x = x + h / 6.0 * (ks[0] + 2 * ks[1] + 2 * ks[2] + ks[3])
    return x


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


# ---------------------------------------------------------------- faults
@pytest.mark.parametrize("name", ["faulty_robot", "faulty_robot_fmi3"])
def test_faulty_robot_cs_fails_mid_run_and_frees(built_fmus, name):
    if name not in built_fmus:
        pytest.skip(f"{name} not built")
    blk = FMUBlock(path=str(fmu_file(built_fmus, name)), kind="cs", step=1e-3, name="plant",
                   **IO)
    started(blk)
    d = blk._fmu.unzip_dir
    u = (np.ones(2), np.zeros(2))
    with pytest.raises(FMUError) as ei:
        for k in range(2000):
            blk.update(k * 1e-3, (), u)
    err = ei.value
    fn = "fmi3DoStep" if name.endswith("fmi3") else "fmi2DoStep"
    assert err.fmu == "plant" and err.function == fn and err.status == "error"
    assert abs(err.t - 0.5) < 1.5e-3
    assert "plant" in str(err) and fn in str(err) and "actuator failure" in str(err)
    assert blk._fmu is None and not os.path.exists(d)        # freed at once
    blk.stop()


def test_faulty_robot_me_fails_in_derivatives(built_fmus):
    blk = FMUBlock(path=str(fmu_file(built_fmus, "faulty_robot")), kind="me", name="plant",
                   start={"fail_time": 0.2}, **IO)
    x = (started(blk),)
    d = blk._fmu.unzip_dir
    dx, u = (np.zeros(4),), (np.ones(2), np.zeros(2))
    blk.derivative(0.1, x, u, dx)
    with pytest.raises(FMUError) as ei:
        blk.derivative(0.2, x, u, dx)
    assert ei.value.function == "fmi2GetDerivatives" and ei.value.t == 0.2
    assert "t = 0.2 s" in str(ei.value)
    assert blk._fmu is None and not os.path.exists(d)


def test_missing_bundled_fmu_names_build_command(tmp_path):
    p = tmp_path / "build" / "fmus" / "two_link_robot_fmi3.fmu"
    with pytest.raises(FMUError, match=r"`fmuloop fmu build two_link_robot`"):
        FMUBlock(path=str(p))
    with pytest.raises(FMUError, match="does not exist") as ei:
        FMUBlock(path="nowhere.fmu", base_dir=str(tmp_path))
    assert "fmuloop fmu build" not in str(ei.value) and str(tmp_path) in str(ei.value)
    assert isinstance(ei.value, FmuloopError)


def test_not_an_fmu(tmp_path):
    txt = tmp_path / "x.fmu"
    txt.write_text("hello")
    with pytest.raises(FMUError, match="not an FMU"):
        FMUBlock(path=str(txt))
    z = tmp_path / "z.fmu"
    with zipfile.ZipFile(z, "w") as zf:
        zf.writestr("readme.txt", "no model description")
    with pytest.raises(FMUError, match="no modelDescription.xml"):
        FMUBlock(path=str(z))
    bad = tmp_path / "bad.fmu"
    with zipfile.ZipFile(bad, "w") as zf:
        zf.writestr("modelDescription.xml", "<fmiModelDescription fmiVersion='2.0'")
    with pytest.raises(FMUError, match="modelDescription.xml:1: is not well-formed XML"):
        FMUBlock(path=str(bad))


def _rezip(src: Path, dst: Path, edit) -> Path:
    with zipfile.ZipFile(src) as zi, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zo:
        for item in zi.infolist():
            out = edit(item.filename, zi.read(item.filename))
            if out is not None:
                zo.writestr(out[0], out[1])
    return dst


def test_no_binary_for_this_platform(built_fmus, tmp_path, monkeypatch):
    import fmuloop.fmus.adapter as adapter
    made = []
    real_mkdtemp = adapter.tempfile.mkdtemp

    def mkdtemp(*a, **kw):
        made.append(real_mkdtemp(*a, **kw))
        return made[-1]
    monkeypatch.setattr(adapter.tempfile, "mkdtemp", mkdtemp)
    src = fmu_file(built_fmus, "two_link_robot")

    def binary_only(keep):        # the bundled robot ships its sources too: drop them
        def edit(n, b):
            if n.startswith("sources/") or not keep(n):
                return None
            return (n, re.sub(rb"\s*<SourceFiles>.*?</SourceFiles>", b"", b, flags=re.S)
                    if n == "modelDescription.xml" else b)
        return edit
    none = _rezip(src, tmp_path / "nobin.fmu", binary_only(lambda n: not n.startswith("bin")))
    blk = FMUBlock(path=str(none), kind="cs", step=1e-3)      # loads: only start() needs it
    with pytest.raises(FMUError, match=r"no binary for this platform.*and has no C sources to "
                                       r"build one; it has binaries for: none"):
        blk.start(0.0, None)
    other = _rezip(src, tmp_path / "winonly.fmu", binary_only(lambda n: True))
    other = _rezip(other, tmp_path / "winonly2.fmu",
                   lambda n, b: (n.replace("linux64", "win64").replace(".so", ".dll"), b))
    with pytest.raises(FMUError, match=r"linux64.*it has binaries for: win64"):
        FMUBlock(path=str(other), kind="me").start(0.0, None)
    assert len(made) == 2 and not any(os.path.exists(d) for d in made)   # unzip folders deleted
    # with its sources and no binary the robot is compiled (cached) and runs as the binary does
    sources = _rezip(src, tmp_path / "sources_only.fmu",
                     lambda n, b: None if n.startswith("binaries/") else (n, b))
    ends = []
    for p in (src, sources):
        blk = FMUBlock(path=str(p), kind="me", **IO, start=dict(START))
        try:
            ends.append(rk4_me(blk, started(blk), 1e-3, 100))
        finally:
            blk.stop()
    assert np.array_equal(ends[0], ends[1]) and np.any(ends[0] != 0)


def test_fmi_version_and_kind(built_fmus, tmp_path):
    src = fmu_file(built_fmus, "two_link_robot")
    v1 = _rezip(src, tmp_path / "v1.fmu", lambda n, b: (n, b.replace(
        b'fmiVersion="2.0"', b'fmiVersion="1.0"')) if n == "modelDescription.xml" else (n, b))
    with pytest.raises(FMUError, match=r"v1.fmu is an FMI 1.0 FMU; fmuloop supports FMI 2.0 and 3.0"):
        FMUBlock(path=str(v1))
    me_only = _rezip(src, tmp_path / "me_only.fmu", lambda n, b: (n, _drop_cs(b))
                     if n == "modelDescription.xml" else (n, b))
    with pytest.raises(FMUError, match=r"does not offer co-simulation.*it offers: me"):
        FMUBlock(path=str(me_only), kind="cs")
    with pytest.raises(FMUError, match="kind 'xx' is unknown"):
        FMUBlock(path=str(src), kind="xx")
    with pytest.raises(ParameterError, match="does not apply to kind me"):
        FMUBlock(path=str(src), kind="me", step=1e-3)
    with pytest.raises(ParameterError, match="positive"):
        FMUBlock(path=str(src), kind="cs", step=-1.0)


def _drop_cs(xml: bytes) -> bytes:
    s = xml.decode()
    i = s.index("<CoSimulation")
    j = s.index(">", i)
    if s[j - 1] != "/":
        j = s.index("</CoSimulation>", i) + len("</CoSimulation>") - 1
    return (s[:i] + s[j + 1:]).encode()


def test_mapping_errors(built_fmus):
    p = str(fmu_file(built_fmus, "two_link_robot"))
    with pytest.raises(ParameterError, match=r"'tau3'.*close matches: tau2, tau1") as ei:
        FMUBlock(path=p, inputs={"u": ["tau1", "tau3"]}, name="plant")
    assert ei.value.block == "plant" and ei.value.param == "inputs"
    with pytest.raises(ParameterError, match=r"'p1' has causality 'parameter'.*start"):
        FMUBlock(path=p, inputs={"u": ["p1"]})
    with pytest.raises(ParameterError, match=r"'tau1' has causality 'input'"):
        FMUBlock(path=p, outputs={"y": ["tau1"]})
    with pytest.raises(ParameterError, match="mapped twice"):
        FMUBlock(path=p, inputs={"u": ["tau1", "tau2"], "v": ["tau2"]})
    both = FMUBlock(path=p, kind="me", outputs={"x": ["q1", "q2", "dq1", "dq2"], "q": ["q1", "q2"]})
    assert both.out_shapes() == {"x": (4,), "q": (2,)}       # an output may feed several ports
    x = np.array([0.1, 0.2, 0.3, 0.4])
    started(both)
    try:
        y, _ = both.evaluate(0.0, x={"x": x}, u={})
        assert np.array_equal(y["x"], x) and np.array_equal(y["q"], x[:2])
    finally:
        both.stop()
    with pytest.raises(ParameterError, match="maps no variable"):
        FMUBlock(path=p, inputs={"u": []})
    with pytest.raises(ParameterError, match="identifier"):
        FMUBlock(path=p, inputs={"a.b": ["tau1"]})
    with pytest.raises(ParameterError, match=r"'p1' takes 1 value\(s\), got 2"):
        FMUBlock(path=p, start={"p1": [1.0, 2.0]})
    with pytest.raises(ParameterError, match=r"'q1'.*cannot be given a start value"):
        FMUBlock(path=p, start={"q1": 0.1})          # initial calculated: use q1_0
    with pytest.raises(ParameterError, match="cannot take"):
        FMUBlock(path=p, start={"p1": "abc"})
    with pytest.raises(ParameterError, match="close matches: p1"):
        FMUBlock(path=p, start={"p11": 1.0})


def test_describe(built_fmus):
    for name in ROBOTS:
        text = describe(fmu_file(built_fmus, name))
        assert ("FMI version : 3.0" if name.endswith("fmi3") else "FMI version : 2.0") in text
        assert "me (model exchange), cs (co-simulation)" in text
        assert "tau1 : " in text and "(N.m)" in text and "p1 : " in text and "3.473" in text
        real = "Float64" if name.endswith("fmi3") else "Real"
        assert "    # inputs:\n    #   u: [tau1, tau2, td1, td2]\n" in text
        assert f"    # y: 4 {real}\n    outputs:\n" in text
        assert "stopTime=10" in text and text.endswith("\n")
    import yaml
    snippet = text.split("to drive the FMU):\n", 1)[1]
    blk = yaml.safe_load(snippet)
    (spec,) = blk.values()
    assert spec["type"] == "fmu" and isinstance(spec["start"]["cs_max_step"], float)
    assert spec["outputs"] == {"y": ["q1", "q2", "dq1", "dq2"]} and "inputs" not in spec
    FMUBlock(**{k: v for k, v in spec.items() if k != "type"})   # the snippet loads
    wired = yaml.safe_load(snippet.replace("    # inputs:", "    inputs:").replace("#   u:", "  u:"))
    (spec,) = wired.values()                                    # uncommented: inputs mapped
    assert spec["inputs"] == {"u": ["tau1", "tau2", "td1", "td2"]}


# ---------------------------------------------------------------- FMI 3 arrays
# A tiny FMI 3.0 model (ME + CS) with array variables, compiled here: dx/dt = A x + B u,
# y = x, P = u x^T (2x3, feedthrough from u). CS does one explicit Euler step per doStep and
# discards communication steps longer than 0.05 s.
_ARRAY_C = r"""
#include <stdlib.h>
#include <string.h>
#include <stdbool.h>
#include <stddef.h>
typedef struct { double x[3], u[2], A[9], B[6], t; } M;
static void der(const M *m, double *dx) {
    for (int i = 0; i < 3; i++) {
        dx[i] = 0.0;
        for (int j = 0; j < 3; j++) dx[i] += m->A[3 * i + j] * m->x[j];
        for (int k = 0; k < 2; k++) dx[i] += m->B[2 * i + k] * m->u[k];
    }
}
static void *make(void) {
    M *m = calloc(1, sizeof(M));
    double x[3] = {1, 2, 3}, A[9] = {-1, 0, 0, 0, -2, 0, 0, 0, -3}, B[6] = {1, 0, 0, 1, 1, 1};
    memcpy(m->x, x, sizeof x); memcpy(m->A, A, sizeof A); memcpy(m->B, B, sizeof B);
    return m;
}
void *fmi3InstantiateModelExchange(const char *a, const char *b, const char *c, bool v, bool l,
                                   void *env, void *cb) { return make(); }
void *fmi3InstantiateCoSimulation(const char *a, const char *b, const char *c, bool v, bool l,
    bool em, bool er, const unsigned *req, size_t nreq, void *env, void *cb, void *iu) {
    return make(); }
void fmi3FreeInstance(void *m) { free(m); }
const char *fmi3GetVersion(void) { return "3.0"; }
int fmi3SetDebugLogging(void *m, bool on, size_t n, const char *const c[]) { return 0; }
int fmi3EnterInitializationMode(void *m, bool td, double tol, double t0, bool sd, double st) {
    ((M *)m)->t = t0; return 0; }
int fmi3ExitInitializationMode(void *m) { return 0; }
int fmi3EnterEventMode(void *m) { return 0; }
int fmi3Terminate(void *m) { return 0; }
int fmi3EnterContinuousTimeMode(void *m) { return 0; }
int fmi3EnterStepMode(void *m) { return 0; }
int fmi3UpdateDiscreteStates(void *m, bool *a, bool *b, bool *c, bool *d, bool *e, double *f) {
    *a = *b = *c = *d = *e = false; *f = 0.0; return 0; }
int fmi3CompletedIntegratorStep(void *m, bool n, bool *e, bool *t) { *e = *t = false; return 0; }
int fmi3SetTime(void *m, double t) { ((M *)m)->t = t; return 0; }
int fmi3SetContinuousStates(void *m, const double *x, size_t n) {
    if (n != 3) return 3; memcpy(((M *)m)->x, x, 3 * sizeof(double)); return 0; }
int fmi3GetContinuousStates(void *m, double *x, size_t n) {
    if (n != 3) return 3; memcpy(x, ((M *)m)->x, 3 * sizeof(double)); return 0; }
int fmi3GetContinuousStateDerivatives(void *m, double *dx, size_t n) {
    if (n != 3) return 3; der(m, dx); return 0; }
int fmi3GetEventIndicators(void *m, double *z, size_t n) { return n ? 3 : 0; }
int fmi3GetNominalsOfContinuousStates(void *m, double *x, size_t n) {
    for (size_t i = 0; i < n; i++) x[i] = 1.0; return 0; }
int fmi3GetNumberOfEventIndicators(void *m, size_t *n) { *n = 0; return 0; }
int fmi3GetNumberOfContinuousStates(void *m, size_t *n) { *n = 3; return 0; }
int fmi3DoStep(void *mm, double t, double h, bool nos, bool *ev, bool *term, bool *early,
               double *last) {
    M *m = mm; double dx[3];
    if (h > 0.05) { *ev = *term = *early = false; *last = t; return 2; }   /* discard */
    der(m, dx);
    for (int i = 0; i < 3; i++) m->x[i] += h * dx[i];
    *ev = *term = *early = false; *last = t + h; m->t = t + h; return 0; }
static double *slot(M *m, unsigned vr, size_t *n, double *tmp) {
    switch (vr) {
    case 1: case 4: *n = 3; return m->x;
    case 2: *n = 3; der(m, tmp); return tmp;
    case 3: *n = 2; return m->u;
    case 5: *n = 9; return m->A;
    case 6: *n = 6; return m->B;
    case 7: *n = 6; for (int i = 0; i < 2; i++) for (int j = 0; j < 3; j++)
                tmp[3 * i + j] = m->u[i] * m->x[j]; return tmp;
    default: return NULL; }
}
int fmi3GetFloat64(void *m, const unsigned *vr, size_t nvr, double *v, size_t nv) {
    size_t off = 0, n; double tmp[9];
    for (size_t i = 0; i < nvr; i++) {
        double *p = slot(m, vr[i], &n, tmp);
        if (!p || off + n > nv) return 3;
        memcpy(v + off, p, n * sizeof(double)); off += n; }
    return off == nv ? 0 : 3;
}
int fmi3SetFloat64(void *m, const unsigned *vr, size_t nvr, const double *v, size_t nv) {
    size_t off = 0, n; double tmp[9];
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == 2 || vr[i] == 4 || vr[i] == 7) return 3;
        double *p = slot(m, vr[i], &n, tmp);
        if (!p || off + n > nv) return 3;
        memcpy(p, v + off, n * sizeof(double)); off += n; }
    return off == nv ? 0 : 3;
}
"""

_ARRAY_XML = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="linarr" instantiationToken="{0b9e3a41-1}">
  <ModelExchange modelIdentifier="linarr"/>
  <CoSimulation modelIdentifier="linarr" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions><Unit name="N"/><Unit name="m"/></UnitDefinitions>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="x" valueReference="1" causality="local" variability="continuous" initial="exact" start="1 2 3" unit="m"><Dimension start="3"/></Float64>
    <Float64 name="der(x)" valueReference="2" causality="local" variability="continuous" derivative="1"><Dimension start="3"/></Float64>
    <Float64 name="u" valueReference="3" causality="input" variability="continuous" start="0 0" unit="N"><Dimension start="2"/></Float64>
    <Float64 name="y" valueReference="4" causality="output" variability="continuous" unit="m"><Dimension start="3"/></Float64>
    <Float64 name="A" valueReference="5" causality="parameter" variability="fixed" start="-1 0 0 0 -2 0 0 0 -3"><Dimension start="3"/><Dimension start="3"/></Float64>
    <Float64 name="B" valueReference="6" causality="parameter" variability="fixed" start="1 0 0 1 1 1"><Dimension start="3"/><Dimension start="2"/></Float64>
    <Float64 name="P" valueReference="7" causality="output" variability="continuous"><Dimension start="2"/><Dimension start="3"/></Float64>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="4" dependencies="1"/>
    <Output valueReference="7" dependencies="1 3"/>
    <ContinuousStateDerivative valueReference="2"/>
    <InitialUnknown valueReference="4"/>
    <InitialUnknown valueReference="7"/>
    <InitialUnknown valueReference="2"/>
  </ModelStructure>
</fmiModelDescription>
"""


@pytest.fixture(scope="module")
def array_fmu(tmp_path_factory) -> Path:
    import subprocess

    from fmpy import platform_tuple, sharedLibraryExtension
    from fmpy.fmi3 import FMU3Model, FMU3Slave
    if shutil.which("gcc") is None:
        pytest.skip("no C compiler (gcc) on PATH")
    d = tmp_path_factory.mktemp("linarr")
    needed = {n for cls in (FMU3Model, FMU3Slave) for n in dir(cls) if n.startswith("fmi3")}
    stubs = "".join(f"int {n}(void) {{ return 3; }}\n" for n in sorted(needed)
                    if re.search(rf"\b{n}\(", _ARRAY_C) is None)
    (d / "linarr.c").write_text(_ARRAY_C + stubs)
    lib = d / ("linarr" + sharedLibraryExtension)
    subprocess.run(["gcc", "-shared", "-fPIC", "-O1", "-w", "-o", str(lib), str(d / "linarr.c")],
                   check=True)
    fmu = d / "linarr.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.writestr("modelDescription.xml", _ARRAY_XML)
        zf.write(lib, f"binaries/{platform_tuple}/{lib.name}")
    return fmu


def test_fmi3_array_ports(array_fmu):
    blk = FMUBlock(path=str(array_fmu), inputs={"u": "u"}, outputs={"y": "y", "P": ["P"]},
                   start={"A": [[-1, 0.5, 0], [0, -2, 0], [0.1, 0, -3]], "x": [0.5, 0.25, -1]})
    assert blk.kind == "me" and blk.states == {"x": 3}
    assert blk.in_shapes() == {"u": (2,)} and blk.out_shapes() == {"y": (3,), "P": (2, 3)}
    assert blk.in_ports["u"].unit == "N" and blk.out_ports["y"].unit == "m"
    assert blk.feedthrough == {"y": (), "P": ("u",)}   # from the ModelStructure dependencies
    A = np.array([[-1, 0.5, 0], [0, -2, 0], [0.1, 0, -3]])
    B = np.array([[1, 0], [0, 1], [1, 1]])
    x0 = started(blk)
    try:
        assert np.array_equal(x0, [0.5, 0.25, -1])
        x, u = np.array([0.3, -0.7, 2.0]), np.array([1.5, -2.5])
        y, dx = blk.evaluate(0.1, x={"x": x}, u={"u": u})
        assert np.allclose(dx["x"], A @ x + B @ u, rtol=0, atol=1e-14)
        assert np.array_equal(y["y"], x) and np.allclose(y["P"], np.outer(u, x), atol=1e-15)
    finally:
        blk.stop()
    flat = FMUBlock(path=str(array_fmu), kind="cs", step=0.01, outputs={"z": ["y", "P"]},
                    inputs={"u": ["u"]})
    assert flat.out_shapes() == {"z": (9,)} and flat.feedthrough == {"z": ("u",)}
    started(flat)
    try:
        z, u = (np.zeros(9),), (np.array([1.0, 2.0]),)
        flat.output(0.0, (), u, z)
        assert np.allclose(z[0], np.r_[1, 2, 3, np.outer(u[0], [1, 2, 3]).ravel()])
        flat.update(0.0, (), u)
        flat.output(0.01, (), u, z)
        x1 = np.array([1, 2, 3]) + 0.01 * (np.diag([-1, -2, -3]) @ [1, 2, 3] + B @ u[0])
        assert np.allclose(z[0][:3], x1, rtol=0, atol=1e-15)
    finally:
        flat.stop()
    coarse = FMUBlock(path=str(array_fmu), kind="cs", step=0.1, name="lin")
    started(coarse)
    d = coarse._fmu.unzip_dir
    with pytest.raises(FMUError, match=r"discarded the communication step \[0, 0.1\].*smaller") as ei:
        coarse.update(0.0, (), ())
    assert (ei.value.fmu, ei.value.function, ei.value.status) == ("lin", "fmi3DoStep", "discard")
    assert coarse._fmu is None and not os.path.exists(d)
    with pytest.raises(ParameterError, match=r"'A' takes 9 value\(s\), got 2"):
        FMUBlock(path=str(array_fmu), start={"A": [1.0, 2.0]})
    with pytest.raises(ParameterError, match=r"'der\(x\)'.*cannot be given a start value"):
        FMUBlock(path=str(array_fmu), start={"der(x)": [1, 2, 3]})
    assert "x[3] : Float64 (m)" in describe(array_fmu) and "A[3x3]" in describe(array_fmu)


def test_start_values_for_every_kind_of_variable(fmu_kits, tmp_path):
    """Parameters (fixed and tunable), a local with initial="exact" and an input take start
    values (equal to fmpy's reading of them after initialization); a calculatedParameter, a
    constant and the independent time are refused, each with its reason."""
    from fmpy import simulate_fmu
    from fmuloop.errors import ParameterError
    typed = fmu_kits.typed
    io = typed._io
    spec = {**{k: v for k, v in typed.COUNTER.items() if k != "extra_binaries"},
            "name": "kinds", "variables": typed.COUNTER["variables"] + [
                io("tuned", "Float64", "parameter", "tunable", start=1.5),
                io("derived", "Float64", "calculatedParameter", "fixed"),
                io("held", "Float64", "local", "discrete", start=4.0),
                io("ext", "Int32", "input", "discrete", start=0),
                io("g0", "Float64", "local", "constant", start=9.81)]}
    for version in ("2.0", "3.0"):
        path = typed.build_test_fmu(spec, version, tmp_path)
        values = {"period": 0.2, "tuned": 2.5, "held": -3.0, "ext": 7}
        blk = FMUBlock(path=str(path), kind="cs", name="k", start=values, step=0.01,
                       outputs={"y": ["count"]})
        started(blk)
        try:
            got = {n: blk._fmu.get_value(n) for n in values}
        finally:
            blk.stop()
        ref = simulate_fmu(str(path), fmi_type="CoSimulation", stop_time=0.01, output_interval=
                           0.01, start_values=values, output=list(values))
        assert got == values == {n: ref[n][0] for n in values}, (version, got)
        for name, why in (("derived", "the FMU calculates it"), ("g0", "it is a constant"),
                          ("time" if version == "3.0" else None, "it is the independent variable "
                                                                 "(time)")):
            if name is None:
                continue
            with pytest.raises(ParameterError, match=rf"'{name}' \(causality .*\) cannot be "
                                                     rf"given a start value; {re.escape(why)}"):
                FMUBlock(path=str(path), start={name: 1.0})
    with pytest.raises(ParameterError, match=r"'ext' \(Integer\) cannot take 2.5: an Integer "
                                             r"takes a whole number"):
        FMUBlock(path=str(path.with_name("kinds.fmu")), start={"ext": 2.5})
