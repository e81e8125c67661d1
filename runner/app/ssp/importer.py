"""``fmuloop ssp import SYSTEM.ssp -o DIAGRAM.yaml``: an SSP 1.0 system as an ordinary diagram.

The system structure (SystemStructure.ssd) is read with fmpy's ``fmpy.ssp.ssd.read_ssd`` (which
validates it against the SSP 1.0 schema). Each component becomes an ``fmu`` block whose FMU is
extracted next to the diagram; each connection a wire (one port per connected connector, named
after it); the parameter bindings (inline ParameterValues or .ssv files, on a component or,
with dotted names ``component.variable``, on the system) become ``start:`` values; the
outputs of the root system and every connected output are logged. The written diagram is an
ordinary diagram: ``fmuloop run DIAGRAM.yaml``.

What SSP 1.0 does not say is chosen and written into the diagram's comments: the
communication step (``--step``, else the components' common default-experiment step), the stop
time (the SSD's DefaultExperiment, else ``--stop-time``, else 1 s), kind ``cs`` unless a
component's ``implementation`` is ModelExchange. Refused, each named with its element and line
(one message listing all): nested systems, signal dictionaries and their references, unit
conversions (transformations on connections, connector or parameter units that differ from
the FMU's), parameter mappings (.ssm), components that are not FMUs, and inputs of the root
system (nothing would drive them).
"""
from __future__ import annotations

import math
import re
import zipfile
from pathlib import Path, PurePosixPath

import yaml

from fmuloop.errors import FmuloopError

from fmuloop.fmus.description import read_description, variable_unit
from fmuloop.fmus.fmi_types import enum_items

NS = {"ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
FMU_TYPE = "application/x-fmu-sharedlibrary"
_TRANSFORMS = ("LinearTransformation", "BooleanMappingTransformation",
               "IntegerMappingTransformation", "EnumerationMappingTransformation")


class SSPError(FmuloopError, ValueError):
    """An SSP file fmuloop cannot import (invalid, or using what it does not support)."""


def _name(text: str) -> str:
    n = re.sub(r"\W", "_", text)
    return n if re.match(r"^[A-Za-z_]", n) else f"_{n}"


def _unsupported(root, where: str) -> list[str]:
    """Everything fmuloop refuses, with its element and line in SystemStructure.ssd."""
    out = []
    system = root.find("ssd:System", NS)
    line = f"{where} line"
    for el in system.iterfind(".//ssd:Elements/ssd:System", NS):
        out.append(f"nested system {el.get('name')!r} ({line} {el.sourceline})")
    for tag in ("ssd:SignalDictionaries/ssd:SignalDictionary", ".//ssd:SignalDictionaryReference"):
        for el in system.iterfind(tag, NS):
            out.append(f"signal dictionary {el.get('name') or el.get('dictionary')!r} "
                       f"({line} {el.sourceline})")
    for c in system.iterfind("ssd:Connections/ssd:Connection", NS):
        for t in _TRANSFORMS:
            if c.find(f"ssc:{t}", NS) is not None:
                out.append(f"unit conversion ({t}) on the connection {_conn(c)} "
                           f"({line} {c.sourceline})")
    for pm in system.iterfind(".//ssd:ParameterMapping", NS):
        out.append(f"parameter mapping {pm.get('source') or '(inline)'!r} ({line} "
                   f"{pm.sourceline})")
    for comp in system.iterfind("ssd:Elements/ssd:Component", NS):
        if comp.get("type", FMU_TYPE) != FMU_TYPE:
            out.append(f"component {comp.get('name')!r} of type {comp.get('type')!r} (only FMUs, "
                       f"{FMU_TYPE}) ({line} {comp.sourceline})")
    for conn in system.iterfind("ssd:Connectors/ssd:Connector", NS):
        if conn.get("kind") in ("input", "parameter"):
            out.append(f"system {conn.get('kind')} connector {conn.get('name')!r} (a diagram has "
                       f"no outside to drive it) ({line} {conn.sourceline})")
    return out


def _conn(c) -> str:
    def end(e, k):
        return f"{c.get(e) + '.' if c.get(e) else ''}{c.get(k)}"
    return f"{end('startElement', 'startConnector')} -> {end('endElement', 'endConnector')}"


def _connector_units(root) -> dict[tuple[str, str], str]:
    units = {}
    system = root.find("ssd:System", NS)
    for comp in system.iterfind("ssd:Elements/ssd:Component", NS):
        for conn in comp.iterfind("ssd:Connectors/ssd:Connector", NS):
            real = conn.find("ssc:Real", NS)
            if real is not None and real.get("unit"):
                units[(comp.get("name"), conn.get("name"))] = real.get("unit")
    return units


def import_ssp(ssp: str | Path, diagram: str | Path, step: float | None = None,
               stop_time: float | None = None) -> tuple[Path, list[Path]]:
    """Write ``diagram`` (and the FMUs next to it) from the SSP file ``ssp``; returns the
    diagram's path and the FMUs written. Raises ``SSPError`` naming what is unsupported."""
    from lxml import etree
    from fmpy.ssp.ssd import System, read_ssd

    ssp, diagram = Path(ssp), Path(diagram)
    where = f"{ssp.name}: SystemStructure.ssd"
    if not zipfile.is_zipfile(ssp):
        raise SSPError(f"{ssp}: not an SSP file (not a zip archive)")
    with zipfile.ZipFile(ssp) as zf:
        if "SystemStructure.ssd" not in zf.namelist():
            raise SSPError(f"{ssp.name}: no SystemStructure.ssd at the top of the archive")
        root = etree.fromstring(zf.read("SystemStructure.ssd"))
    bad = _unsupported(root, where)
    if bad:
        raise SSPError(f"{ssp.name} uses what fmuloop does not support: " + "; ".join(bad))
    try:
        ssd = read_ssd(str(ssp), validate=True)
    except Exception as err:  # fmpy raises bare Exception for schema errors
        raise SSPError(f"{where} is invalid: {' '.join(str(err).split())}") from err
    units = _connector_units(root)
    system = ssd.system
    comps = [e for e in system.elements if not isinstance(e, System)
             and getattr(e, "source", None) is not None]
    comp_el = {c.get("name"): c for c in root.find("ssd:System", NS).iterfind(
        "ssd:Elements/ssd:Component", NS)}

    # components -> fmu blocks (FMUs extracted next to the diagram)
    out_dir = diagram.parent
    blocks, written, mds, names, steps = {}, [], {}, {}, []
    with zipfile.ZipFile(ssp) as zf:
        for c in comps:
            src = PurePosixPath(c.source)
            if src.is_absolute() or ".." in src.parts or c.source not in zf.namelist():
                raise SSPError(f"{where}: component {c.name!r}: source {c.source!r} is not a file "
                               "inside the SSP")
            target = out_dir / src.name
            if target not in written:
                out_dir.mkdir(parents=True, exist_ok=True)
                target.write_bytes(zf.read(c.source))
                written.append(target)
            names[c.name] = _name(c.name)
            mds[c.name] = md = read_description(target, names[c.name])
            impl = comp_el[c.name].get("implementation", "any")
            kind = "me" if impl == "ModelExchange" else "cs"
            blocks[names[c.name]] = {"type": "fmu", "path": target.name, "kind": kind,
                                     "inputs": {}, "outputs": {}}
            de = md.defaultExperiment
            if de is not None and de.stepSize is not None:
                steps.append(float(de.stepSize))

    def var(comp: str, connector: str, line_of=None):
        v = {x.name: x for x in mds[comp].modelVariables}.get(connector)
        if v is None:
            at = f" (line {line_of})" if line_of else ""
            raise SSPError(f"{where}: component {comp!r} has no variable {connector!r}{at}")
        unit = units.get((comp, connector))
        if unit and variable_unit(v) and unit != variable_unit(v):
            bad.append(f"unit conversion: connector {comp}.{connector} in {unit!r}, the FMU's "
                       f"variable in {variable_unit(v)!r} ({where})")
        return v

    connections, log = [], []
    conn_lines = [c.sourceline for c in root.find("ssd:System", NS).iterfind(
        "ssd:Connections/ssd:Connection", NS)]
    for conn, line in zip(system.connections, conn_lines):
        a, b = conn.startElement, conn.endElement
        if a is None or b is None:       # to a root output connector: log the source
            if a is not None:
                var(a, conn.startConnector, line)
                port = _port(blocks[names[a]], "outputs", conn.startConnector)
                log.append(f"{names[a]}.{port}")
            continue
        va, vb = var(a, conn.startConnector, line), var(b, conn.endConnector, line)
        if va.causality == "input" and vb.causality != "input":   # written end to start
            a, b, va, vb = b, a, vb, va
            conn.startConnector, conn.endConnector = conn.endConnector, conn.startConnector
        pa = _port(blocks[names[a]], "outputs", conn.startConnector)
        pb = _port(blocks[names[b]], "inputs", conn.endConnector)
        connections.append(f"{names[a]}.{pa} -> {names[b]}.{pb}")
        if f"{names[a]}.{pa}" not in log:
            log.append(f"{names[a]}.{pa}")

    # parameter bindings -> start values
    for owner in [system, *comps]:
        for binding in owner.parameterBindings:
            prefix = binding.prefix or ""
            for pset in binding.parameterValues:
                for p in pset.parameters:
                    full = prefix + p.name
                    comp, vname = (owner.name, full) if owner is not system else (
                        full.split(".", 1) + [""])[:2]
                    if comp not in mds or not vname:
                        raise SSPError(f"{where}: parameter {full!r} of the binding "
                                       f"{binding.source or '(inline)'!r} names no component "
                                       "variable (expected component.variable on the system)")
                    v = var(comp, vname)
                    if p.unit and variable_unit(v) and p.unit != variable_unit(v):
                        bad.append(f"unit conversion: parameter {full!r} in {p.unit!r}, the FMU's "
                                   f"variable in {variable_unit(v)!r}")
                    blocks[names[comp]].setdefault("start", {})[vname] = _value(v, p)
    if bad:
        raise SSPError(f"{ssp.name} uses what fmuloop does not support: " + "; ".join(bad))
    for b in blocks.values():
        for key in ("inputs", "outputs"):
            if not b[key]:
                del b[key]

    de = root.find("ssd:DefaultExperiment", NS)
    t0 = float(de.get("startTime", 0.0)) if de is not None else 0.0
    ssd_stop = de.get("stopTime") if de is not None else None
    t1 = float(stop_time if stop_time is not None else ssd_stop if ssd_stop is not None else
               t0 + 1.0)
    if step is None:
        if not steps or len({round(s, 15) for s in steps}) != 1:
            raise SSPError(f"{ssp.name}: SSP 1.0 does not give a communication step and the "
                           "components' default experiments do not agree on one; give --step")
        step, why_step = steps[0], "the components' default-experiment step"
    else:
        why_step = "--step"
    if not (math.isfinite(step) and step > 0):
        raise SSPError(f"--step must be a positive number of seconds, got {step}")
    text = _yaml(ssp, system.name, t0, t1, float(step), why_step, ssd_stop is not None or
                 stop_time is not None, blocks, connections, log)
    from fmuloop.runner.results.atomic import write_text_atomic
    write_text_atomic(diagram, text)
    return diagram, written


def _port(block: dict, key: str, connector: str) -> str:
    """The port of ``block`` for ``connector`` (created on first use, one variable each)."""
    for port, v in block[key].items():
        if v == connector:
            return port
    port, k = _name(connector), 1
    while port in block[key]:
        k += 1
        port = f"{_name(connector)}_{k}"
    block[key][port] = connector
    return port


def _value(v, p):
    """A parameter value of an .ssv as the YAML ``start:`` value for variable ``v``."""
    val = p.value
    kind = p.type or "Real"
    if kind == "Real":
        return float(val)
    if kind == "Integer":
        return int(val)
    if kind == "Boolean":
        return str(val).lower() in ("true", "1")
    if kind == "Enumeration":
        items = enum_items(v)
        return val if val in items else int(val)
    return str(val)     # String; Binary stays its hex text


def _yaml(ssp, name, t0, t1, step, why_step, stop_given, blocks, connections, log) -> str:
    head = [f"# imported from {ssp.name} (SSP 1.0 system {name!r}) by `fmuloop ssp import`;",
            "# the FMUs were extracted next to this file. SSP 1.0 does not fix the master: the",
            f"# communication step is {why_step}, the stop time "
            + ("the SSD's DefaultExperiment (or --stop-time)" if stop_given else
               "1 s (no DefaultExperiment; --stop-time changes it)") + ", kind cs unless a",
            "# component's implementation is ModelExchange. Components step in parallel (Jacobi):",
            "# each reads the others' outputs of the previous communication point."]
    body = {"description": f"SSP system {name!r} from {ssp.name}",
            "simulation": {"start_time": t0, "stop_time": t1, "step": step, "solver": "rk4"},
            "blocks": blocks, "connections": connections, "log": log}
    return "\n".join(head) + "\n" + yaml.safe_dump(body, sort_keys=False, width=100)
