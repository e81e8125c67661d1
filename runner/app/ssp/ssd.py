"""The system structure description (SystemStructure.ssd, SSP 1.0 and 2.0) as a tree of plain
objects: systems with their elements (components, nested systems), connectors, connections
(with their LinearTransformation and ``suppressUnitConversion``), parameter bindings, the unit
definitions, the DefaultExperiment and the step annotations tools write (OSP's
``osp:FixedStepAlgorithm baseStepSize`` and ``osp:StepSizeHint``, OMSimulator's
``oms:FixedStepMaster stepSize``).

What fmuloop does not import is collected over the whole file and refused in one message, each
item with its line: signal dictionaries and their references, components that are not FMUs (or
reference other SSDs), array connectors and index ranges, mapping transformations (Boolean,
Integer, Enumeration) on connections, parameter sources inside a component
(``sourceBase="component"``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .container import Container
from .units import Affine, BaseUnit, base_unit
from .xmlsafe import SSC, SSD, SSPError, Doc, describe, local, parse_xml

FMU_TYPE = "application/x-fmu-sharedlibrary"
#: connector and parameter types (SSP 1.0 and 2.0 names) -> the kind of value they carry
VALUE_TYPES = {"Real": "real", "Float64": "real", "Float32": "real", "Integer": "integer",
               "Int8": "integer", "UInt8": "integer", "Int16": "integer", "UInt16": "integer",
               "Int32": "integer", "UInt32": "integer", "Int64": "integer", "UInt64": "integer",
               "Boolean": "boolean", "String": "string", "Enumeration": "enumeration",
               "Binary": "binary", "Clock": "clock"}
_MAPPINGS = ("BooleanMappingTransformation", "IntegerMappingTransformation",
             "EnumerationMappingTransformation")


@dataclass
class Connector:
    name: str
    kind: str                   # input, output, parameter, calculatedParameter, ...
    type: str | None            # a VALUE_TYPES value, None if the SSD gives none
    unit: str | None
    el: object


@dataclass
class Binding:
    """A ParameterBinding: its parameter set (a member, or the inline ssv:ParameterSet) and
    its mapping (a member, or the inline ssm:ParameterMapping), both optional."""

    el: object
    doc: Doc
    prefix: str
    source: str | None = None
    inline: object = None
    mapping_source: str | None = None
    mapping_inline: object = None


@dataclass
class Element:
    name: str
    path: tuple[str, ...]       # element names from the root system (the root: ())
    el: object
    connectors: dict[str, Connector] = field(default_factory=dict)
    bindings: list[Binding] = field(default_factory=list)


@dataclass
class Component(Element):
    source: str = ""            # the FMU's name inside the container
    implementation: str = "any"
    step_hint: float | None = None


@dataclass
class Connection:
    el: object
    start: tuple[str | None, str]     # (element name or None for the system, connector)
    end: tuple[str | None, str]
    transform: Affine | None = None
    suppress_units: bool = False


@dataclass
class System(Element):
    elements: dict[str, Element] = field(default_factory=dict)
    connections: list[Connection] = field(default_factory=list)


@dataclass
class Step:
    """A communication step some tool's annotation gives, and where."""

    value: float
    where: str


@dataclass
class SystemDescription:
    doc: Doc
    name: str
    root: System
    units: dict[str, BaseUnit]
    start_time: float | None = None
    stop_time: float | None = None
    has_experiment: bool = False
    step: Step | None = None


def _annotations(el):
    """The ``ssc:Annotation`` elements under ``el``'s ``ssd:Annotations``."""
    out = []
    for anns in el:
        if isinstance(anns.tag, str) and local(anns) == "Annotations":
            out += [a for a in anns if isinstance(a.tag, str) and local(a) == "Annotation"]
    return out


def _descendant(el, name: str):
    return next((d for d in el.iter() if isinstance(d.tag, str) and local(d) == name), None)


class _Reader:
    def __init__(self, doc: Doc, container: Container, member: str):
        self.doc, self.container, self.member = doc, container, member
        self.unsupported: list[str] = []

    def refuse(self, el, what: str) -> None:
        self.unsupported.append(f"{what} ({self.doc.at(el)})")

    # ------------------------------------------------------------------ pieces
    def connectors(self, el) -> dict[str, Connector]:
        out: dict[str, Connector] = {}
        box = self.doc.child(el, SSD, "Connectors")
        for c in self.doc.children(box, SSD, "Connector") if box is not None else ():
            name = self.doc.attr(c, "name", required=True)
            if name in out:
                raise self.doc.error(c, f"a second connector named {name!r} in "
                                        f"{describe(el)}")
            kind = self.doc.attr(c, "kind", "unspecified")
            typ = unit = None
            for t in c:
                if isinstance(t.tag, str) and t.tag.startswith(f"{{{SSC}}}") \
                        and local(t) in VALUE_TYPES:
                    typ, unit = VALUE_TYPES[local(t)], t.get("unit")
                elif isinstance(t.tag, str) and local(t) == "Dimension":
                    self.refuse(c, f"array connector {name!r} (Dimension)")
            out[name] = Connector(name, kind, typ, unit, c)
        return out

    def bindings(self, el) -> list[Binding]:
        out = []
        box = self.doc.child(el, SSD, "ParameterBindings")
        for b in self.doc.children(box, SSD, "ParameterBinding") if box is not None else ():
            kind = b.get("type", "application/x-ssp-parameter-set")
            if kind != "application/x-ssp-parameter-set":
                self.refuse(b, f"parameter binding of type {kind!r}")
                continue
            if b.get("sourceBase", "SSD") != "SSD":
                self.refuse(b, "parameter source inside a component (sourceBase="
                               f"{b.get('sourceBase')!r})")
                continue
            binding = Binding(b, self.doc, b.get("prefix") or "")
            src = b.get("source")
            values = self.doc.child(b, SSD, "ParameterValues")
            if src is not None:
                binding.source = self.container.resolve(
                    self.member, src, f"{self.doc.at(b)} ParameterBinding source")
            elif values is not None:
                binding.inline = next((c for c in values if isinstance(c.tag, str)), None)
            if binding.source is None and binding.inline is None:
                raise self.doc.error(b, "has neither a source nor ParameterValues")
            pm = self.doc.child(b, SSD, "ParameterMapping")
            if pm is not None:
                if pm.get("sourceBase", "SSD") != "SSD":
                    self.refuse(pm, "parameter mapping inside a component (sourceBase="
                                    f"{pm.get('sourceBase')!r})")
                elif pm.get("source") is not None:
                    binding.mapping_source = self.container.resolve(
                        self.member, pm.get("source"), f"{self.doc.at(pm)} ParameterMapping "
                        "source")
                else:
                    binding.mapping_inline = next((c for c in pm if isinstance(c.tag, str)),
                                                  None)
            out.append(binding)
        return out

    def transform(self, c) -> tuple[Affine | None, bool]:
        lt = self.doc.child(c, SSC, "LinearTransformation")
        for name in _MAPPINGS:
            if self.doc.child(c, SSC, name) is not None:
                self.refuse(c, f"{name} on a connection (not linear; fmuloop has no block "
                               "for it)")
        suppress = (c.get("suppressUnitConversion") or "false").strip() in ("true", "1")
        if lt is None:
            return None, suppress
        return Affine(self.doc.number(lt, "factor", 1.0), self.doc.number(lt, "offset", 0.0)), \
            suppress

    # ------------------------------------------------------------------ the tree
    def system(self, el, path: tuple[str, ...]) -> System:
        sys_ = System(el.get("name") or "", path, el, self.connectors(el), self.bindings(el))
        for box in self.doc.children(el, SSD, "SignalDictionaries"):
            for sd in box:
                if isinstance(sd.tag, str):
                    self.refuse(sd, f"signal dictionary {sd.get('name')!r}")
        elements = self.doc.child(el, SSD, "Elements")
        skipped = set()                 # refused elements: connections to them say nothing
        for e in (c for c in elements if isinstance(c.tag, str)) if elements is not None else ():
            name = self.doc.attr(e, "name", required=True)
            if name in sys_.elements:
                raise self.doc.error(e, f"a second element named {name!r} in system "
                                        f"{sys_.name!r}")
            what = local(e)
            if what == "System":
                sys_.elements[name] = self.system(e, path + (name,))
            elif what == "Component":
                comp = self.component(e, path + (name,))
                if comp is not None:
                    sys_.elements[name] = comp
                else:
                    skipped.add(name)
            elif what == "SignalDictionaryReference":
                skipped.add(name)
                self.refuse(e, f"signal dictionary reference {name!r} (to "
                               f"{e.get('dictionary')!r})")
            else:
                skipped.add(name)
                self.refuse(e, f"element {describe(e)}")
        box = self.doc.child(el, SSD, "Connections")
        for c in self.doc.children(box, SSD, "Connection") if box is not None else ():
            for a in ("startIndices", "endIndices"):
                if c.get(a) is not None:
                    self.refuse(c, f"a connection of array elements ({a})")
            start = (c.get("startElement"), self.doc.attr(c, "startConnector", required=True))
            end = (c.get("endElement"), self.doc.attr(c, "endConnector", required=True))
            for elem, _ in (start, end):
                if elem is not None and elem not in sys_.elements and elem not in skipped:
                    raise self.doc.error(c, f"names the element {elem!r}, which system "
                                            f"{sys_.name!r} does not have")
            t, suppress = self.transform(c)
            sys_.connections.append(Connection(c, start, end, t, suppress))
        return sys_

    def component(self, e, path: tuple[str, ...]) -> Component | None:
        kind = e.get("type", FMU_TYPE)
        if kind != FMU_TYPE:
            self.refuse(e, f"component {e.get('name')!r} of type {kind!r} (only FMUs, "
                           f"{FMU_TYPE}, are imported)")
            return None
        src = self.doc.attr(e, "source", required=True)
        comp = Component(e.get("name"), path, e, self.connectors(e), self.bindings(e),
                         source=self.container.resolve(self.member, src,
                                                       f"{self.doc.at(e)} component "
                                                       f"{e.get('name')!r} source"),
                         implementation=e.get("implementation", "any"))
        for a in _annotations(e):
            hint = _descendant(a, "StepSizeHint") if a.get("type") == \
                "com.opensimulationplatform" else None
            if hint is not None:
                comp.step_hint = self.doc.number(hint, "value", required=True)
                if not comp.step_hint > 0:
                    raise self.doc.error(hint, f"value={hint.get('value')!r} must be a "
                                               "positive step")
        return comp

    def units(self) -> dict[str, BaseUnit]:
        out = {}
        box = self.doc.child(self.doc.root, SSD, "Units")
        for u in self.doc.children(box, SSC, "Unit") if box is not None else ():
            b = self.doc.child(u, SSC, "BaseUnit")
            try:
                out[self.doc.attr(u, "name", required=True)] = base_unit(
                    (lambda n: None) if b is None else b.get)
            except ValueError as err:
                raise self.doc.error(b if b is not None else u, str(err)) from None
        return out

    def experiment(self, sd: SystemDescription) -> None:
        de = self.doc.child(self.doc.root, SSD, "DefaultExperiment")
        if de is not None:
            sd.has_experiment = True
            sd.start_time = self.doc.number(de, "startTime")
            sd.stop_time = self.doc.number(de, "stopTime")
            for a in _annotations(de):
                fixed = _descendant(a, "FixedStepAlgorithm") if a.get("type") == \
                    "com.opensimulationplatform" else None
                if fixed is not None:
                    attr = "baseStepSize" if fixed.get("baseStepSize") is not None \
                        else "stepSize"
                    sd.step = Step(self.doc.number(fixed, attr, required=True),
                                   f"osp:FixedStepAlgorithm {attr} ({self.doc.at(fixed)})")
        if sd.step is None:
            for a in _annotations(sd.root.el):
                master = _descendant(a, "FixedStepMaster") if a.get("type") == \
                    "org.openmodelica" else None
                if master is not None and master.get("stepSize") is not None:
                    sd.step = Step(self.doc.number(master, "stepSize"),
                                   f"oms:FixedStepMaster stepSize ({self.doc.at(master)})")


def read_ssd(container: Container, member: str) -> SystemDescription:
    """Read the SSD ``member`` of ``container``; raises ``SSPError`` for what is invalid or
    not supported (see the module docstring)."""
    doc = parse_xml(container.read(member, "system structure description"),
                    f"{container.label}: {member}" if member else container.label)
    root = doc.root
    if root.tag != f"{{{SSD}}}SystemStructureDescription":
        raise doc.error(root, "is not an SSP system structure description (expected "
                              f"ssd:SystemStructureDescription in the namespace {SSD})")
    version = root.get("version", "")
    if version not in ("1.0", "2.0"):
        raise doc.error(root, f"version={version!r}: fmuloop reads SSP 1.0 and 2.0")
    reader = _Reader(doc, container, member)
    system_el = doc.child(root, SSD, "System")
    if system_el is None:
        raise doc.error(root, "has no System")
    sd = SystemDescription(doc, root.get("name") or "", reader.system(system_el, ()),
                           reader.units())
    reader.experiment(sd)
    if reader.unsupported:
        raise SSPError(f"{doc.file} uses what fmuloop does not import: "
                       + "; ".join(reader.unsupported))
    return sd


def components(system: System) -> list[Component]:
    """Every component of ``system`` and its subsystems, depth first in file order."""
    out = []
    for e in system.elements.values():
        out += components(e) if isinstance(e, System) else [e]
    return out


def systems(system: System) -> list[System]:
    """``system`` and all its subsystems, depth first in file order."""
    out = [system]
    for e in system.elements.values():
        if isinstance(e, System):
            out += systems(e)
    return out
