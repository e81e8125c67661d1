"""FMI 3 array ports of an FMU compiled here, and start values for every kind of variable
(against fmpy's reading after initialization)."""
from __future__ import annotations

import os
import re
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fmuloop.errors import FMUError, ParameterError
from fmuloop.fmus.block import FMUBlock
from fmuloop.fmus.info import describe

from .robot_blocks import started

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


def test_start_values_written_with_an_exponent(built_fmus, tmp_path):
    """``--set blocks.plant.start.p1=3.3e0`` reaches the FMU as 3.3: PyYAML reads a number with
    an exponent and no signed exponent/point as a text; a block parameter takes it (pydantic),
    and so does a start value. Other texts stay refused."""
    from tests.cli.inproc import error_line, fmuloop

    from .robot_blocks import IO, fmu_file
    path = str(fmu_file(built_fmus, "two_link_robot"))
    blk = FMUBlock(path=path, kind="cs", step=1e-3, start={"p1": "33e-1", "p2": "2.1E-1",
                                                            "p3": "+.25e0"}, **IO)
    started(blk)
    try:
        assert [blk._fmu.get_value(n) for n in ("p1", "p2", "p3")] == [3.3, 0.21, 0.25]
    finally:
        blk.stop()
    for text in ("3.3x", "e5", "1e", "0x1p3"):
        with pytest.raises(ParameterError, match=rf"'p1' \(Real\) cannot take '{text}': a "
                                                 rf"Real takes a number, got '{text}'"):
            FMUBlock(path=path, start={"p1": text})
    d = tmp_path / "d.yaml"
    d.write_text("simulation: {stop_time: 0.002, step: 1.0e-3}\nblocks:\n"
                 "  u: {type: constant, params: {value: [0.0, 0.0]}}\n"
                 f"  plant: {{type: fmu, path: {path}, inputs: {{u: [tau1, tau2]}}, "
                 "outputs: {q: [q1, q2]}}\nconnections:\n  - u.y -> plant.u\n")
    assert fmuloop("validate", d, "--set", "blocks.plant.start.q1_0=5e-1")[0] == 0
    rc, _, err = fmuloop("validate", d, "--set", "blocks.plant.start.q1_0=five")
    assert rc == 1 and "a Real takes a number, got 'five'" in error_line(err)
