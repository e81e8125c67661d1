"""FMUBlock and FMUInstance fault paths: an FMU failing mid-run, missing, not an FMU, for another
platform, of another FMI version or kind, ports that do not map; and what ``describe`` prints."""
from __future__ import annotations

import os
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fmuloop.errors import FMUError, FmuloopError, ParameterError
from fmuloop.fmus.block import FMUBlock
from fmuloop.fmus.info import describe

from .robot_blocks import IO, ROBOTS, START, fmu_file, rk4_me, started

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


@pytest.mark.parametrize("validate", [False, True])
def test_a_start_failure_names_the_diagram_line(built_fmus, tmp_path, validate):
    """An FMU that fails to start (a wrong GUID: instantiate refuses it) is reported at the
    line of its block in the diagram, by `run` and `validate` alike, in one line."""
    from tests.cli.inproc import error_line, fmuloop

    src = fmu_file(built_fmus, "two_link_robot")
    _rezip(src, tmp_path / "guid.fmu", lambda n, b: (n, re.sub(
        rb'guid="[^"]*"', b'guid="{00000000-0000-0000-0000-000000000000}"', b)
        if n == "modelDescription.xml" else b))
    d = tmp_path / "d.yaml"
    d.write_text("simulation: {stop_time: 0.01, step: 1.0e-3}\n"
                 "blocks:\n"
                 "  u: {type: constant, params: {value: [0.0, 0.0]}}\n"
                 "  plant:\n"
                 "    type: fmu\n"
                 "    path: guid.fmu\n"
                 "    inputs: {u: [tau1, tau2]}\n"
                 "    outputs: {q: [q1, q2]}\n"
                 "connections:\n  - u.y -> plant.u\n")
    args = ("validate", d) if validate else ("run", d, "--out", tmp_path / "out", "--no-plots")
    rc, _, err = fmuloop(*args)
    line = error_line(err)
    assert rc == 1
    assert line.startswith(f"fmuloop: error: {d}:4: FMU 'plant', instantiate: "), line
    assert "wrong GUID {00000000-0000-0000-0000-000000000000}" in line
