"""SSP and OSP systems built in the tests the way OMSimulator and libcosim write them, and the
small FMUs they use (built from C in the test session, see ``typed_fmus.py``):

* ``lag``: x' = (k u - x) / tau, outputs x, y = k u + bias (feedthrough), k_out = k;
* ``lag_degc`` / ``lag_k``: the same with u, x, y in degC / K (UnitDefinitions), for unit
  conversions; ``lag_mm``: in mm;
* ``add2``: y = k1 u1 + k2 u2, k1_out, k2_out (OMSimulator's ``addP``);
* ``crash_init``: raises SIGSEGV when it is instantiated (``crash`` = 1);
* ``odd_names``: variables named ``p_Crane.e[1]``, ``a: b``, ``it's "q"``, ``x y #c``, ``u[1]``,
  ``gain.k`` (see ``csrc/odd_names.c``).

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

#: names that need quoting in YAML and care in XML (odd_names.c)
ODD = ("p_Crane.e[1]", "a: b", "it's \"q\"", "x y #c")
NAMES = {"name": "odd_names", "source": "odd_names.c", "variables": [
    _io("gain.k", "parameter", "fixed", start=1.0),
    _io("u[1]", "input", "continuous", start=0.0),
    *[_io(n, "output", "continuous" if i < 3 else "discrete",
          depends=["u[1]"] if i < 3 else []) for i, n in enumerate(ODD)],
]}

CRASH = {"name": "crash_init", "source": "crash_init.c", "variables": [
    _io("crash", "parameter", "fixed", start=1.0),
    _io("y", "output", "discrete", depends=[]),
]}

UNITS = {"degC": {"K": 1, "offset": 273.15}, "K": {"K": 1}, "mm": {"m": 1, "factor": 0.001}}


def build_ssp_fmus(out: Path, build_test_fmu) -> dict[str, Path]:
    specs = [lag_spec(), lag_spec("lag_degc", "degC", {"degC": UNITS["degC"]}),
             lag_spec("lag_k", "K", {"K": UNITS["K"]}),
             lag_spec("lag_mm", "mm", {"mm": UNITS["mm"]}), ADD2, NAMES, CRASH]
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


# ------------------------------------------------------------------ the cases
#: every case below: an SSD, the FMUs it packs ({name in resources/: key of the FMU fixture})
#: and its other files; the tests and studies/ssp_cases.py use the same ones
def _nested_ssd(root_params: str, comp_params: str = "") -> str:
    sub = system(
        "sub",
        component("filt", "lag", connectors(("u", "input"), ("x", "output")))
        + component("add", "add2", connectors(("u1", "input"), ("u2", "input"),
                                               ("y", "output"), ("k1_out", "output"))
                    + comp_params),
        connection("uin", "filt.u") + connection("filt.x", "add.u1")
        + connection("uin", "add.u2") + connection("add.y", "yout"),
        body=connectors(("uin", "input"), ("yout", "output")))
    return ssd(system(
        "root", component("src", "lag", connectors(("x", "output"))
                          + binding("resources/src.ssv")) + sub,
        connection("src.x", "sub.uin") + connection("sub.yout", "y"),
        body=connectors(("y", "output")) + root_params, annotations=oms_step(0.01)))


def case_nested() -> tuple[str, dict, dict]:
    """root { src (lag), sub { filt (lag), add (add2) } }: src.x -> sub.uin -> filt.u and
    add.u2, filt.x -> add.u1, add.y -> sub.yout -> the root's output y; the root's .ssv sets
    add's k1 = -200, the component's own inline binding 10 (the root wins)."""
    return (_nested_ssd(binding("resources/root.ssv"), inline(("k1", 10), ("k2", 20))),
            {"lag": "lag", "add2": "add2"},
            {"resources/src.ssv": ssv_file(("u", 1.0), ("k", 2.0)),
             "resources/root.ssv": ssv_file(("sub.add.k1", -200))})


def case_precedence() -> tuple[str, dict, dict]:
    """Two bindings on the root (a prefix on the first), the later one winning; a parameter
    that names nothing."""
    root = ("<ssd:ParameterBindings>"
            '<ssd:ParameterBinding source="resources/a.ssv" prefix="sub.add."/>'
            '<ssd:ParameterBinding source="resources/b.ssv"/></ssd:ParameterBindings>')
    return (_nested_ssd(root), {"lag": "lag", "add2": "add2"},
            {"resources/src.ssv": ssv_file(("u", 1.0)),
             "resources/a.ssv": ssv_file(("k1", 3), ("k2", 4)),
             "resources/b.ssv": ssv_file(("sub.add.k2", 5), ("nothing.here", 1))})


#: the maps case_transforms puts between src.x and each destination's u (y = u)
TRANSFORMS = {"d1.y": (1.0, 273.15), "d2.y": (2.0, 1.0), "d3.y": (1.0, 0.0),
              "d4.y": (2.0, 2 * 273.15 + 1), "sub__d5.y": (1.0, 273.15)}


def case_transforms() -> tuple[str, dict, dict]:
    """src.x (degC) drives: a K input (+273.15), a unitless input through factor 2 offset 1,
    a K input with suppressUnitConversion (unchanged), a K input through both (the
    conversion first), and, through a subsystem connector declared in degF, a K input
    (degC -> degF -> K)."""
    lagc = connectors(("u", "input"), ("y", "output"))
    sub = system("sub", component("d5", "lag_k", lagc), connection("tin", "d5.u"),
                 body=connectors(("tin", "input", "degF")))
    text = ssd(system(
        "root",
        component("src", "lag_degc", connectors(("x", "output"))
                  + inline(("u", 50.0), ("tau", 0.2)))
        + component("d1", "lag_k", lagc) + component("d2", "lag", lagc)
        + component("d3", "lag_k", lagc) + component("d4", "lag_k", lagc) + sub,
        connection("src.x", "d1.u") + connection("src.x", "d2.u", lt(2, 1))
        + connection("src.x", "d3.u", attrs=' suppressUnitConversion="true"')
        + connection("src.x", "d4.u", lt(factor=2, offset=1))
        + connection("src.x", "sub.tin"), annotations=oms_step(0.01)),
        units=unit_defs(degF={"K": 1, "factor": 5 / 9, "offset": 459.67 * 5 / 9}))
    return text, {"lag_degc": "lag_degc", "lag_k": "lag_k", "lag": "lag"}, {}


def case_mapping() -> tuple[str, dict, dict]:
    """An .ssm on the root's binding (OMSimulator's LinearTransformation3: k = 4 v + 5, and
    a parameter in degC mapped to a K variable, once converted, once with
    suppressUnitConversion), and an inline mapping on a component's binding."""
    ssm = ('<?xml version="1.0" encoding="UTF-8"?>\n<ssm:ParameterMapping '
           f'{NS} version="1.0">'
           '<ssm:MappingEntry source="mapped_k" target="a.k">'
           '<ssc:LinearTransformation factor="4" offset="5"/></ssm:MappingEntry>'
           '<ssm:MappingEntry source="t0" target="a.x0"/>'
           '<ssm:MappingEntry source="t0" target="b.x0" suppressUnitConversion="true"/>'
           "</ssm:ParameterMapping>")
    inline_map = ("<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>"
                  + values(("gain", 3.0)) + "</ssd:ParameterValues><ssd:ParameterMapping>"
                  "<ssm:ParameterMapping version=\"1.0\"><ssm:MappingEntry source=\"gain\" "
                  'target="k"><ssc:LinearTransformation offset="0.5"/></ssm:MappingEntry>'
                  "</ssm:ParameterMapping></ssd:ParameterMapping></ssd:ParameterBinding>"
                  "</ssd:ParameterBindings>")
    text = ssd(system(
        "root", component("a", "lag_k", connectors(("x", "output"), ("k_out", "output")))
        + component("b", "lag_k", connectors(("x", "output")))
        + component("c", "lag", connectors(("k_out", "output")) + inline_map),
        body=binding("resources/p.ssv", "resources/p.ssm"), annotations=oms_step(0.1)),
        experiment(0, 0.5))
    units = '<ssv:Units><ssc:Unit name="degC"><ssc:BaseUnit K="1" offset="273.15"/>' \
            "</ssc:Unit></ssv:Units>"
    return text, {"lag_k": "lag_k", "lag": "lag"}, {
        "resources/p.ssv": ssv_file(("mapped_k", 2.0), ("t0", 20.0, "degC"), ("a.k", 99.0),
                                    units=units),
        "resources/p.ssm": ssm}


def case_osp_demo(lt_on: bool = False) -> tuple[str, dict, dict]:
    """libcosim's demo layout: no component type, osp:FixedStepAlgorithm baseStepSize 1e-4
    (the FMUs' default step is 1e-3), a stop time of 2e-3, osp:StepSizeHint 3.1e-4 on
    'slow' (3 base steps); ``lt_on``: factor 2 offset 1 on src.x -> dst.u."""
    hint = ('<ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">'
            '<osp:StepSizeHint value="3.1e-4"/></ssc:Annotation></ssd:Annotations>')
    text = ssd(system(
        "demo", component("src", "lag", connectors(("x", "output"))
                          + inline(("u", 1.0), ("tau", 1e-3)), style="osp")
        + component("dst", "lag", connectors(("u", "input"), ("x", "output"), ("y", "output")),
                    style="osp")
        + component("slow", "lag", connectors(("u", "input"), ("x", "output")) + hint,
                    style="osp"),
        connection("src.x", "dst.u", lt(2, 1) if lt_on else "")
        + connection("src.x", "slow.u")),
        experiment(0.0, 2e-3, osp_step(1e-4)))
    return text, {"lag": "lag"}, {}


def case_one_component() -> tuple[str, dict, dict]:
    """One component, its outputs connected to nothing (logged), its input bound to 2."""
    text = ssd(system("one", component(
        "only", "lag", connectors(("u", "input"), ("x", "output"), ("y", "output"))
        + inline(("u", 2.0))), annotations=oms_step(0.05)), experiment(0, 1))
    return text, {"lag": "lag"}, {}


def case_root_inputs() -> tuple[str, dict, dict]:
    """OMSimulator's toplevelparameter / import_hierarchical_ssv_sources layouts: a root input
    bound to -20 drives a.u and e.u, an unbound one b.u, and a subsystem's parameter connector
    (bound in its own binding to 7.5) an FMU parameter through a connection."""
    sub = system("sub", component("c", "lag", connectors(("k", "parameter"),
                                                         ("k_out", "output"))),
                 connection("p", "c.k"), body=connectors(("p", "parameter"))
                 + inline(("p", 7.5)))
    lagc = connectors(("u", "input"), ("y", "output"))
    text = ssd(system("root", component("a", "lag", lagc) + component("b", "lag", lagc)
                      + component("e", "lag", lagc) + sub,
                      connection("u_bound", "a.u") + connection("u_free", "b.u")
                      + connection("u_bound", "e.u"),
                      body=connectors(("u_bound", "input"), ("u_free", "input"))
                      + inline(("u_bound", -20)), annotations=oms_step(0.25)))
    return text, {"lag": "lag"}, {}


ROBOT = ('<ssd:Component name="{name}" type="application/x-fmu-sharedlibrary" '
         'source="resources/two_link_robot.fmu"><ssd:Connectors>'
         '<ssd:Connector name="tau1" kind="input"><ssc:Real unit="N.m"/></ssd:Connector>'
         '<ssd:Connector name="q1" kind="output"><ssc:Real/></ssd:Connector>'
         "</ssd:Connectors></ssd:Component>")


def case_robots(suppress: bool = True) -> tuple[str, dict, dict]:
    """Two bundled robots, each one's angle q1 (rad) driving the other's torque tau1 (N.m),
    robot_a started with dq1_0 = 2 by the root's .ssv; units that measure different
    quantities need ``suppressUnitConversion``."""
    attrs = ' suppressUnitConversion="true"' if suppress else ""
    comps = ROBOT.format(name="robot_a") + ROBOT.format(name="robot_b")
    text = ssd(system("loop", comps, connection("robot_a.q1", "robot_b.tau1", attrs=attrs)
                      + connection("robot_b.q1", "robot_a.tau1", attrs=attrs),
                      body=binding("resources/p.ssv")), experiment(0, 2))
    return text, {"two_link_robot": "two_link_robot"}, \
        {"resources/p.ssv": ssv_file(("robot_a.dq1_0", 2.0))}


def pack(path: Path, case: tuple[str, dict, dict], fmus: dict) -> Path:
    """Zip a case as an .ssp, its FMUs taken from ``fmus`` (a fixture's {key: Path})."""
    text, names, files = case
    return zip_ssp(path, text, {n: fmus[key] for n, key in names.items()}, files)


def osp_folder(folder: Path, fmus: dict, connections: str | None = None,
               functions: str | None = None) -> Path:
    """An OSP system structure with its FMUs (lag, add2) and lag's OspModelDescription:
    src -> lt (factor 2, offset 1) -> a.u; s = a.x + src.x -> add.u1; b.x -> add.u2
    (a VariableConnection); src's group 'state' -> b's 'input' (a VariableGroupConnection);
    vs = src.state + a.state -> c.input (VectorSum); d connected to nothing; b steps every
    2e-4 s, the base step is 1e-4 s."""
    import shutil
    folder.mkdir()
    for name in ("lag", "add2"):
        shutil.copy(fmus[name], folder / f"{name}.fmu")
    (folder / "lag_OspModelDescription.xml").write_text(
        osp_model_description({"state": ["x"], "input": ["u"], "pair": ["x", "y"]}))
    sims = (simulator("src", "lag", u=1.0, tau=1e-3) + simulator("a", "lag")
            + simulator("b", "lag", step=2e-4) + simulator("add", "add2")
            + simulator("c", "lag") + simulator("d", "lag", step=1e-4))
    fns = functions if functions is not None else (
        '<LinearTransformation name="lt" factor="2" offset="1"/>\n'
        '<Sum name="s" inputCount="2"/>\n<VectorSum name="vs" inputCount="2" dimension="1"/>\n')
    cons = connections if connections is not None else (
        f"<SignalConnection>{var('src', 'x')}{signal('lt', 'in')}</SignalConnection>\n"
        f"<SignalConnection>{signal('lt', 'out')}{var('a', 'u')}</SignalConnection>\n"
        f"<SignalConnection>{var('a', 'x')}{signal('s', 'in[0]')}</SignalConnection>\n"
        f"<SignalConnection>{var('src', 'x')}{signal('s', 'in[1]')}</SignalConnection>\n"
        f"<SignalConnection>{signal('s', 'out')}{var('add', 'u1')}</SignalConnection>\n"
        f"<VariableConnection>{var('add', 'u2')}{var('b', 'x')}</VariableConnection>\n"
        '<VariableGroupConnection><VariableGroup simulator="src" name="state"/>'
        '<VariableGroup simulator="b" name="input"/></VariableGroupConnection>\n'
        '<SignalGroupConnection><VariableGroup simulator="src" name="state"/>'
        '<SignalGroup function="vs" name="in[0]"/></SignalGroupConnection>\n'
        '<SignalGroupConnection><VariableGroup simulator="a" name="state"/>'
        '<SignalGroup function="vs" name="in[1]"/></SignalGroupConnection>\n'
        '<SignalGroupConnection><SignalGroup function="vs" name="out"/>'
        '<VariableGroup simulator="c" name="input"/></SignalGroupConnection>\n')
    (folder / "OspSystemStructure.xml").write_text(osp_structure(sims, fns, cons))
    return folder


def osp_multirate(folder: Path, fmus: dict) -> Path:
    """src -> b (stepping every 2 base steps) -> c (every 3): steps that are not multiples of
    one another."""
    import shutil
    folder.mkdir()
    shutil.copy(fmus["lag"], folder / "lag.fmu")
    sims = (simulator("src", "lag", u=1.0, tau=1e-3) + simulator("b", "lag", step=2e-4)
            + simulator("c", "lag", step=3e-4))
    cons = (f"<VariableConnection>{var('src', 'x')}{var('b', 'u')}</VariableConnection>\n"
            f"<VariableConnection>{var('b', 'x')}{var('c', 'u')}</VariableConnection>\n")
    (folder / "OspSystemStructure.xml").write_text(osp_structure(sims, "", cons))
    return folder
