"""Test FMUs that behave as other tools' exports do, built from C in the test session with the
harness of ``typed_fmus.py`` (its ``build_test_fmu``, passed in: the tests import these files
by path). Each spec names the exporter behaviour it reproduces; ``build_exporter_fmus(out,
typed)`` builds them all: {stem: path}.
"""
from __future__ import annotations

from pathlib import Path

MODE = [("slow", 1), ("medium", 2), ("fast", 3)]


def _io(name, t, causality, variability, **kw):
    return {"name": name, "type": t, "causality": causality, "variability": variability, **kw}


#: 20-sim (FMI 2): parameters reset in fmi2SetupExperiment
CRANE = {"name": "crane_20sim", "source": "crane_20sim.c", "defines": ["RESET_IN_SETUP"],
         "variables": [
             _io("mt0_init", "Float64", "parameter", "fixed", start=1.0),
             _io("k", "Float64", "parameter", "fixed", start=2.0),
             _io("mt0", "Float64", "output", "continuous", depends=[]),
             _io("x", "Float64", "output", "continuous", state=True, depends=["x"]),
             _io("der(x)", "Float64", "local", "continuous", derivative="x"),
         ]}

#: names as Modelica tools, 20-sim and fmuloop's own exports write them (flat naming)
NAMES = {"name": "names", "source": "names.c", "naming": "flat", "variables": [
    _io("p_Crane.e[1]", "Float64", "parameter", "fixed", start=2.0),
    _io("a.b'c", "Float64", "parameter", "fixed", start=0.5),
    _io("x0", "Float64", "parameter", "fixed", start=0.25),
    _io("u[1]", "Float64", "input", "continuous", start=0.0),
    _io("x y", "Float64", "output", "continuous", state=True, depends=["x y"]),
    _io("der(x y)", "Float64", "local", "continuous", derivative="x y"),
    _io("yes", "Float64", "output", "continuous", depends=["x y"]),
    _io("1e3", "Float64", "output", "continuous", depends=[]),
    _io("#n", "Float64", "output", "continuous", depends=["u[1]"]),
    _io("ü", "Float64", "output", "continuous", depends=[]),
]}

#: an ME FMU without continuous states (the Reference FMUs' Stair; Parker's hydraulics)
STAIR = {"name": "stair", "source": "stair.c", "variables": [
    _io("period", "Float64", "parameter", "fixed", start=0.1),
    _io("counter", "Int32", "output", "discrete", depends=[]),
    _io("indicator_calls", "Int32", "output", "discrete", depends=[]),
]}

#: Simulink FMI Kit 2.7 (Enumeration input declared continuous) + Hopsan 2.22 (undefined unit)
FMIKIT = {"name": "fmikit_enum", "source": "fmikit_enum.c", "enums": {"Mode": MODE},
          "variables": [
              _io("gain", "Float64", "parameter", "fixed", start=3.0),
              _io("mode", "Enumeration", "input", "continuous", start=1, declaredType="Mode"),
              _io("u", "Float64", "input", "continuous", start=0.0),
              _io("q", "Float64", "output", "continuous", depends=["mode", "u"], unit="m3/s"),
              _io("y", "Float64", "output", "continuous", depends=["u"]),
          ]}

#: a co-simulation slave that cannot vary its communication step
FIXED = {"name": "fixed_step", "source": "fixed_step.c", "interfaces": ("cs",),
         "variable_step": False, "defines": ["FIXED_STEP_ONLY"], "variables": [
             _io("x0", "Float64", "parameter", "fixed", start=1.0),
             _io("u", "Float64", "input", "continuous", start=0.0),
             _io("x", "Float64", "output", "continuous", state=True, depends=["x"]),
             _io("der(x)", "Float64", "local", "continuous", derivative="x"),
         ]}

#: reports the tolerance and stop time it was given; a DefaultExperiment with a tolerance only
TOLERANCE = {"name": "tolerance", "source": "tolerance.c", "experiment": {"tolerance": "1e-07"},
             "variables": [
                 _io("tol_seen", "Float64", "output", "discrete", depends=[]),
                 _io("stop_seen", "Float64", "output", "discrete", depends=[]),
             ]}

#: no inputs, no outputs (parameters only); names YAML must quote
PARAMS_ONLY = {"name": "params_only", "source": "params_only.c", "naming": "flat", "variables": [
    _io("a.b", "Float64", "parameter", "fixed", start=1.0),
    _io("on", "Float64", "parameter", "fixed", start=2.0),
    _io("text", "String", "parameter", "fixed", start="x: y # z"),
]}

#: FMI 3 scheduled execution only (a model description with no binary)
SCHEDULED = {"name": "scheduled", "source": "params_only.c", "interfaces": ("se",),
             "variables": [_io("y", "Float64", "output", "continuous", depends=[])]}

#: Modelica tools (Dymola, OpenModelica) export every parameter of the model: thousands of
#: them, with record names; the counter model of typed_fmus underneath (built by the test)
def dymola_sized(counter: dict, n: int = 6000) -> dict:
    src = {k: v for k, v in counter.items() if k != "extra_binaries"}
    return {**src, "name": "counter_big", "variables": src["variables"] + [
        _io(f"body{i // 10}.p[{i % 10 + 1}]", "Float64", "parameter", "fixed", start=0.5 * i)
        for i in range(n)]}


SPECS = ((CRANE, ("2.0",)), (NAMES, ("2.0", "3.0")), (STAIR, ("2.0", "3.0")),
         (FMIKIT, ("2.0",)), (FIXED, ("2.0", "3.0")), (TOLERANCE, ("2.0", "3.0")),
         (PARAMS_ONLY, ("2.0",)), (SCHEDULED, ("3.0",)))


def build_exporter_fmus(out: Path, typed) -> dict[str, Path]:
    """Every FMU of ``SPECS``, and typed_fmus' counter shipped as C sources only (no
    binaries/: "counter_src", "counter_src_fmi3"): {stem: path}."""
    src = {k: v for k, v in typed.COUNTER.items() if k != "extra_binaries"}
    built = {}
    for spec, versions in (*SPECS, ({**src, "name": "counter_src", "source_only": True},
                                    ("2.0", "3.0"))):
        for v in versions:
            p = typed.build_test_fmu(spec, v, Path(out))
            built[p.stem] = p
    return built
