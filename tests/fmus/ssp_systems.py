"""SSP and OSP systems built in the tests the way OMSimulator and libcosim write them, and the
small FMUs they use (built from C in the test session, see ``typed_fmus.py``):

* ``lag``: x' = (k u - x) / tau, outputs x, y = k u + bias (feedthrough), k_out = k;
* ``lag_degc`` / ``lag_k``: the same with u, x, y in degC / K (UnitDefinitions), for unit
  conversions; ``lag_mm``: in mm;
* ``add2``: y = k1 u1 + k2 u2, k1_out, k2_out (OMSimulator's ``addP``);
* ``names``: variables named ``p_Crane.e[1]``, ``a: b``, ``it's "q"``, ``x y #c``, ``u[1]``,
  ``gain.k`` (see ``csrc/names.c``).

``ssd(...)`` writes an SSD as OMSimulator does (``type`` on components, connectors with
``ssc:Real`` and geometry, ``oms:`` annotations) or, with ``style="osp"``, as libcosim's demo
(no ``type``, an ``osp:FixedStepAlgorithm`` annotation). ``zip_ssp`` packs it with its FMUs
under ``resources/``.
"""
from __future__ import annotations

import zipfile
from pathlib import Path
from xml.sax.saxutils import escape


def esc(text) -> str:
    """``text`` for a double-quoted XML attribute."""
    return escape(str(text), {'"': "&quot;", "\n": "&#10;"})

NS = ('xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
      'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
      'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
      'xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping" '
      'xmlns:oms="https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/'
      'oms.xsd" xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations"')


def _io(name, causality, variability, **kw):
    return {"name": name, "type": "Float64", "causality": causality,
            "variability": variability, **kw}


def lag_spec(name: str = "lag", unit: str | None = None, units: dict | None = None) -> dict:
    u = {"unit": unit} if unit else {}
    return {"name": name, "source": "lag.c", "units": units or {}, "variables": [
        _io("k", "parameter", "fixed", start=1.0),
        _io("tau", "parameter", "fixed", start=0.5),
        _io("x0", "parameter", "fixed", start=0.0, **u),
        _io("bias", "parameter", "fixed", start=0.0, **u),
        _io("u", "input", "continuous", start=0.0, **u),
        _io("x", "output", "continuous", state=True, depends=["x"], **u),
        _io("y", "output", "continuous", depends=["u"], **u),
        _io("k_out", "output", "discrete", depends=[]),
        _io("der(x)", "local", "continuous", derivative="x"),
    ]}


ADD2 = {"name": "add2", "source": "add2.c", "variables": [
    _io("k1", "parameter", "fixed", start=1.0),
    _io("k2", "parameter", "fixed", start=1.0),
    _io("u1", "input", "continuous", start=0.0),
    _io("u2", "input", "continuous", start=0.0),
    _io("y", "output", "continuous", depends=["u1", "u2"]),
    _io("k1_out", "output", "discrete", depends=[]),
    _io("k2_out", "output", "discrete", depends=[]),
]}

#: names that need quoting in YAML and care in XML (names.c)
ODD = ("p_Crane.e[1]", "a: b", "it's \"q\"", "x y #c")
NAMES = {"name": "names", "source": "names.c", "variables": [
    _io("gain.k", "parameter", "fixed", start=1.0),
    _io("u[1]", "input", "continuous", start=0.0),
    *[_io(n, "output", "continuous" if i < 3 else "discrete",
          depends=["u[1]"] if i < 3 else []) for i, n in enumerate(ODD)],
]}

UNITS = {"degC": {"K": 1, "offset": 273.15}, "K": {"K": 1}, "mm": {"m": 1, "factor": 0.001}}


def build_ssp_fmus(out: Path, build_test_fmu) -> dict[str, Path]:
    specs = [lag_spec(), lag_spec("lag_degc", "degC", {"degC": UNITS["degC"]}),
             lag_spec("lag_k", "K", {"K": UNITS["K"]}),
             lag_spec("lag_mm", "mm", {"mm": UNITS["mm"]}), ADD2, NAMES]
    return {s["name"]: build_test_fmu(s, "2.0", out) for s in specs}


# ------------------------------------------------------------------ SSD text
def connector(name: str, kind: str, unit: str | None = None, typ: str = "Real",
              geometry: bool = True) -> str:
    u = f' unit="{unit}"' if unit else ""
    g = '<ssd:ConnectorGeometry x="0" y="0.5"/>' if geometry else ""
    return f'<ssd:Connector name="{esc(name)}" kind="{kind}"><ssc:{typ}{u}/>{g}</ssd:Connector>'


def connectors(*items) -> str:
    return "<ssd:Connectors>" + "".join(connector(*i) if isinstance(i, tuple) else i
                                        for i in items) + "</ssd:Connectors>"


LAG_CONNECTORS = connectors(("u", "input"), ("x", "output"), ("y", "output"),
                            ("k_out", "output"))
ADD2_CONNECTORS = connectors(("u1", "input"), ("u2", "input"), ("y", "output"),
                             ("k1", "parameter"), ("k2", "parameter"), ("k1_out", "output"))


def component(name: str, fmu: str, body: str = "", style: str = "oms",
              extra: str = "") -> str:
    typ = ' type="application/x-fmu-sharedlibrary"' if style == "oms" else ""
    return (f'<ssd:Component name="{esc(name)}"{typ} source="resources/{fmu}.fmu"{extra}>'
            f"{body}</ssd:Component>")


def values(*params, name: str = "parameters", units: str = "") -> str:
    """An ``ssv:ParameterSet`` of ("name", value[, unit][, type]) tuples."""
    out = []
    for p in params:
        pname, value = p[0], p[1]
        unit = f' unit="{p[2]}"' if len(p) > 2 and p[2] else ""
        typ = p[3] if len(p) > 3 else "Real"
        out.append(f'<ssv:Parameter name="{esc(pname)}"><ssv:{typ} value="{esc(value)}"{unit}/>'
                   "</ssv:Parameter>")
    return (f'<ssv:ParameterSet version="1.0" name="{name}"><ssv:Parameters>'
            + "".join(out) + f"</ssv:Parameters>{units}</ssv:ParameterSet>")


def ssv_file(*params, units: str = "") -> str:
    return ('<?xml version="1.0" encoding="UTF-8"?>\n'
            + values(*params, units=units).replace("<ssv:ParameterSet ",
                                                   f"<ssv:ParameterSet {NS} ", 1))


def inline(*params) -> str:
    return ("<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>"
            + values(*params) + "</ssd:ParameterValues></ssd:ParameterBinding>"
            "</ssd:ParameterBindings>")


def binding(source: str, mapping: str | None = None, prefix: str | None = None) -> str:
    p = f' prefix="{prefix}"' if prefix else ""
    m = f'<ssd:ParameterMapping source="{mapping}"/>' if mapping else ""
    return f'<ssd:ParameterBindings><ssd:ParameterBinding source="{source}"{p}>{m}' \
           "</ssd:ParameterBinding></ssd:ParameterBindings>"


def connection(a: str, b: str, extra: str = "", attrs: str = "") -> str:
    """``a`` and ``b`` as "element.connector" (split at the first dot) or "=connector" / a
    dotless "connector" (of the system)."""
    def end(which, text):
        elem, _, conn = text.partition(".") if "." in text and not text.startswith("=") \
            else ("", "", text.lstrip("="))
        return (f'{which}Element="{esc(elem)}" ' if elem else "") + \
            f'{which}Connector="{esc(conn)}"'
    if extra:
        return f"<ssd:Connection {end('start', a)} {end('end', b)}{attrs}>{extra}" \
               "</ssd:Connection>"
    return f"<ssd:Connection {end('start', a)} {end('end', b)}{attrs}/>"


def lt(factor=None, offset=None) -> str:
    f = f' factor="{factor}"' if factor is not None else ""
    o = f' offset="{offset}"' if offset is not None else ""
    return f"<ssc:LinearTransformation{f}{o}/>"


def system(name: str, elements: str, connections: str = "", body: str = "",
           annotations: str = "") -> str:
    return (f'<ssd:System name="{name}">{body}<ssd:Elements>{elements}</ssd:Elements>'
            f"<ssd:Connections>{connections}</ssd:Connections>{annotations}</ssd:System>")


def oms_step(step: float) -> str:
    return ('<ssd:Annotations><ssc:Annotation type="org.openmodelica"><oms:Annotations>'
            f'<oms:SimulationInformation><oms:FixedStepMaster description="oms-ma" '
            f'stepSize="{step}"/></oms:SimulationInformation></oms:Annotations>'
            "</ssc:Annotation></ssd:Annotations>")


def osp_step(step: float) -> str:
    return ('<ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">'
            f'<osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{step}"/></osp:Algorithm>'
            "</ssc:Annotation></ssd:Annotations>")


def ssd(root_system: str, experiment: str | None = '<ssd:DefaultExperiment startTime="0" '
        'stopTime="1"/>', units: str = "", name: str = "system", version: str = "1.0") -> str:
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<ssd:SystemStructureDescription {NS} '
            f'version="{version}" name="{esc(name)}">{root_system}{units}{experiment or ""}'
            "</ssd:SystemStructureDescription>\n")


def experiment(start=None, stop=None, annotations: str = "") -> str:
    a = (f' startTime="{start}"' if start is not None else "") + \
        (f' stopTime="{stop}"' if stop is not None else "")
    return f"<ssd:DefaultExperiment{a}>{annotations}</ssd:DefaultExperiment>"


def unit_defs(**units) -> str:
    out = []
    for name, base in units.items():
        attrs = " ".join(f'{k}="{v}"' for k, v in base.items())
        out.append(f'<ssc:Unit name="{name}"><ssc:BaseUnit {attrs}/></ssc:Unit>')
    return "<ssd:Units>" + "".join(out) + "</ssd:Units>"


def zip_ssp(path: Path, ssd_text: str, fmus: dict[str, Path], files: dict | None = None) -> Path:
    """An .ssp: ``SystemStructure.ssd``, ``resources/<name>.fmu`` for each FMU and ``files``."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", ssd_text)
        for name, fmu in fmus.items():
            zf.write(fmu, f"resources/{name}.fmu")
        for name, text in (files or {}).items():
            zf.writestr(name, text)
    return path


# ------------------------------------------------------------------ OSP system structure
OSP_NS = "http://opensimulationplatform.com/MSMI/OSPSystemStructure"


def osp_structure(simulators: str, functions: str, connections: str, base=1e-4, end=2e-3,
                  start=0.0) -> str:
    """An OspSystemStructure.xml (libcosim's schema 0.1)."""
    return (f'<?xml version="1.0" encoding="utf-8"?>\n<OspSystemStructure xmlns="{OSP_NS}" '
            f'version="0.1">\n<StartTime>{start}</StartTime>\n<EndTime>{end}</EndTime>\n'
            f"<BaseStepSize>{base}</BaseStepSize>\n<Algorithm>fixedStep</Algorithm>\n"
            f"<Simulators>\n{simulators}</Simulators>\n<Functions>\n{functions}</Functions>\n"
            f"<Connections>\n{connections}</Connections>\n</OspSystemStructure>\n")


def simulator(name: str, fmu: str, step=None, **initial) -> str:
    s = f' stepSize="{step}"' if step is not None else ""
    ivs = "".join(f'<InitialValue variable="{esc(k)}"><Real value="{v}"/></InitialValue>'
                  for k, v in initial.items())
    body = f"<InitialValues>{ivs}</InitialValues>" if ivs else ""
    return f'<Simulator name="{name}" source="{fmu}.fmu"{s}>{body}</Simulator>\n'


def var(sim: str, name: str) -> str:
    return f'<Variable simulator="{sim}" name="{esc(name)}"/>'


def signal(fn: str, name: str) -> str:
    return f'<Signal function="{fn}" name="{name}"/>'


def osp_model_description(groups: dict) -> str:
    """``<modelName>_OspModelDescription.xml`` with Generic groups {name: [variables]}."""
    body = "".join(f'<Generic name="{g}">' + "".join(f'<Variable ref="{esc(v)}"/>' for v in vs)
                   + "</Generic>" for g, vs in groups.items())
    return ('<?xml version="1.0" encoding="utf-8"?>\n<OspModelDescription xmlns="https://'
            'open-simulation-platform.com/OspModelDescription/1.0.0" version="1.0">'
            f"<VariableGroups>{body}</VariableGroups></OspModelDescription>\n")
