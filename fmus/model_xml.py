"""modelDescription.xml of the bundled models, generated from their model.json.

``model_description_fmi2`` / ``model_description_fmi3`` write the XML of one model (every
variable a Real / Float64; value references follow model.json, 0 is the time);
``model_structure`` writes a ModelStructure for either version (also used by the test FMUs).
Used by ``build.py``, which generates the C header from the same model.json.
"""
from __future__ import annotations

from xml.etree import ElementTree as ET

# base-unit exponents for the unit names used in model.json
_UNITS = {
    "rad": {"rad": 1}, "rad/s": {"rad": 1, "s": -1}, "rad/s2": {"rad": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2}, "N.m.s": {"kg": 1, "m": 2, "s": -1},
    "kg.m2": {"kg": 1, "m": 2}, "s": {"s": 1}, "m": {"m": 1}, "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
}


def _num(x: float) -> str:
    return repr(float(x)) if float(x) != int(x) else str(int(x))


def _common_xml(root: ET.Element, spec: dict) -> None:
    units = sorted({v["unit"] for v in spec["variables"] if v.get("unit") in _UNITS})
    if units:
        ud = ET.SubElement(root, "UnitDefinitions")
        for u in units:
            ET.SubElement(ET.SubElement(ud, "Unit", name=u), "BaseUnit",
                          {k: str(e) for k, e in _UNITS[u].items()})
    cats = ET.SubElement(root, "LogCategories")
    for name, desc in (("logEvents", "state events"), ("logStatusWarning", "warnings"),
                       ("logStatusError", "errors")):
        ET.SubElement(cats, "Category", name=name, description=desc)
    ex = spec.get("default_experiment")
    if ex:
        ET.SubElement(root, "DefaultExperiment", {k: _num(x) for k, x in ex.items()})


def _var_attrs(v: dict) -> dict:
    a = {"name": v["name"], "valueReference": str(v["vr"])}
    if v.get("description"):
        a["description"] = v["description"]
    a["causality"], a["variability"] = v["causality"], v["variability"]
    if v["causality"] == "parameter":
        a["initial"] = "exact"
    elif v.get("initial"):
        a["initial"] = v["initial"]
    return a


def _value_attrs(v: dict, vr_or_index: dict) -> dict:
    a = {}
    if v.get("unit") in _UNITS:
        a["unit"] = v["unit"]
    if "start" in v:
        a["start"] = repr(float(v["start"]))
    if "derivative" in v:
        a["derivative"] = str(vr_or_index[v["derivative"]])
    if v.get("reinit"):
        a["reinit"] = "true"
    return a


def model_description_fmi2(spec: dict) -> bytes:
    name, V = spec["name"], spec["variables"]
    index = {v["name"]: i + 1 for i, v in enumerate(V)}      # FMI 2: 1-based list index
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": name, "guid": spec["token"],
        "description": spec.get("description", ""), "generationTool": "fmuloop.fmus.build",
        "variableNamingConvention": "structured",
        "numberOfEventIndicators": str(len(spec.get("event_indicators", [])))})
    me = ET.SubElement(root, "ModelExchange", modelIdentifier=name,
                       completedIntegratorStepNotNeeded="true", canGetAndSetFMUstate="true",
                       canNotUseMemoryManagementFunctions="true")
    cs = ET.SubElement(root, "CoSimulation", modelIdentifier=name,
                       canHandleVariableCommunicationStepSize="true", canInterpolateInputs="true",
                       canGetAndSetFMUstate="true", canNotUseMemoryManagementFunctions="true")
    for el in (me, cs):
        ET.SubElement(ET.SubElement(el, "SourceFiles"), "File", name="all.c")
    _common_xml(root, spec)
    mv = ET.SubElement(root, "ModelVariables")
    for v in V:
        ET.SubElement(ET.SubElement(mv, "ScalarVariable", _var_attrs(v)), "Real",
                      _value_attrs(v, index))
    model_structure(ET.SubElement(root, "ModelStructure"), "2.0",
                    [v for v in V if v["causality"] == "output"],
                    [v for v in V if "derivative" in v],
                    [v for v in V if v.get("initial") == "calculated"], index)
    return _to_bytes(root)


def model_structure(ms: ET.Element, version: str, outputs, derivatives, initial, ref) -> None:
    """Fill the ModelStructure element ``ms`` with the outputs, state derivatives and initial
    unknowns (FMI 2.0: Outputs/Derivatives/InitialUnknowns of Unknown elements by index; 3.0:
    Output/ContinuousStateDerivative/InitialUnknown by value reference). ``ref`` maps a name
    to its index or value reference; a variable's ``depends`` names are its dependencies
    (not written for initial unknowns)."""
    key = "index" if version == "2.0" else "valueReference"
    tags = (("Outputs", "Derivatives", "InitialUnknowns") if version == "2.0" else
            ("Output", "ContinuousStateDerivative", "InitialUnknown"))
    for tag, vs, deps in zip(tags, (outputs, derivatives, initial), (True, True, False)):
        if not vs:
            continue
        parent = ET.SubElement(ms, tag) if version == "2.0" else ms
        for v in vs:
            a = {key: str(ref[v["name"]])}
            if deps and "depends" in v:
                a["dependencies"] = " ".join(str(ref[d]) for d in v["depends"])
            ET.SubElement(parent, "Unknown" if version == "2.0" else tag, a)


def model_description_fmi3(spec: dict) -> bytes:
    name, V = spec["name"], spec["variables"]
    vr = {v["name"]: v["vr"] for v in V}
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": name, "instantiationToken": spec["token"],
        "description": spec.get("description", ""), "generationTool": "fmuloop.fmus.build",
        "variableNamingConvention": "structured"})
    ET.SubElement(root, "ModelExchange", modelIdentifier=name, canGetAndSetFMUState="true",
                  needsCompletedIntegratorStep="false")
    ET.SubElement(root, "CoSimulation", modelIdentifier=name, canGetAndSetFMUState="true",
                  canHandleVariableCommunicationStepSize="true", hasEventMode="false",
                  providesIntermediateUpdate="true", recommendedIntermediateInputSmoothness="0")
    _common_xml(root, spec)
    mv = ET.SubElement(root, "ModelVariables")
    ET.SubElement(mv, "Float64", name="time", valueReference="0", causality="independent",
                  variability="continuous", description="simulation time")
    for v in V:               # inputs may be set in intermediate update mode (interpolated)
        extra = {"intermediateUpdate": "true"} if v["causality"] == "input" else {}
        ET.SubElement(mv, "Float64", {**_var_attrs(v), **extra, **_value_attrs(v, vr)})
    ms = ET.SubElement(root, "ModelStructure")
    model_structure(ms, "3.0", [v for v in V if v["causality"] == "output"],
                    [v for v in V if "derivative" in v],
                    [v for v in V if v.get("initial") == "calculated"], vr)
    for z in spec.get("event_indicators", []):
        ET.SubElement(ms, "EventIndicator", valueReference=str(vr[z]))
    return _to_bytes(root)


def _to_bytes(root: ET.Element) -> bytes:
    ET.indent(root, "  ")
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="utf-8") + b"\n"
