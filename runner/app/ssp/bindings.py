"""Parameter bindings applied as SSP 1.0 says (SSD section "ParameterBindings"):

* a binding on a component names the FMU's variables directly; one on a system names them
  hierarchically, ``element.variable`` (``sub.element.variable`` two levels down), or a
  connector of that system by its name. Element names may hold dots, so every split is
  tried, and a name that reaches several variables ("punning") sets them all;
* a ``prefix`` is put before every name of the set; with a mapping only the mapped
  parameters apply, under their target names, transformed;
* **a binding at a higher level of the hierarchy takes precedence** over one lower down (the
  root system's value wins over the component's own: OMSimulator's ``addP.k1 = -200``);
  of two bindings at one level the later in the file wins;
* a name that matches nothing is ignored (SSP allows sets larger than what they are applied
  to), and so is a value for a variable that takes none before initialization (constant,
  calculated, an output): both are reported as notes, never silently.

Values reaching an FMU variable are converted to its unit (from the set's unit, unless the
mapping entry suppresses it) and checked against its type; the result is the ``start:`` of
each component and the values of system connectors (which the connections hand on).
"""
from __future__ import annotations

from dataclasses import dataclass

from fmuloop.fmus.description import settable_before_init, variable_unit
from fmuloop.fmus.fmi_types import enum_items

from .container import Container
from .paramsets import Param, ParamSet, read_mapping, read_paramset, transformed
from .ssd import Component, Element, System, SystemDescription, systems
from .units import conversion
from .xmlsafe import SSPError, parse_xml

_REAL = ("Real", "Float64", "Float32")
_INTEGER = ("Integer", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")


@dataclass
class Assignment:
    """One value for one target, ``("c", component path, variable)`` or ``("s", system path,
    connector)``, with the level it comes from (0: the root system) and its file order."""

    target: tuple
    param: Param
    value: object
    suppress_units: bool
    depth: int
    order: int
    origin: str


def targets(element: Element, name: str, variables: dict) -> list[tuple]:
    """Every variable or system connector the (relative) ``name`` reaches from ``element``."""
    if isinstance(element, Component):
        return [("c", element.path, name)] if name in variables[element.path] else []
    out = [("s", element.path, name)] if name in element.connectors else []
    for child in element.elements.values():
        if name.startswith(child.name + "."):
            out += targets(child, name[len(child.name) + 1:], variables)
    return out


class _Sets:
    """Parameter sets and mappings read once per member."""

    def __init__(self, container: Container):
        self.container, self.docs = container, {}

    def doc(self, member: str, what: str):
        if member not in self.docs:
            self.docs[member] = parse_xml(self.container.read(member, what),
                                          f"{self.container.label}: {member}")
        return self.docs[member]

    def paramset(self, binding) -> ParamSet:
        if binding.source is not None:
            d = self.doc(binding.source, "parameter set (.ssv)")
            return read_paramset(d, d.root)
        return read_paramset(binding.doc, binding.inline)

    def mapping(self, binding):
        if binding.mapping_source is not None:
            d = self.doc(binding.mapping_source, "parameter mapping (.ssm)")
            return read_mapping(d, d.root)
        if binding.mapping_inline is not None:
            return read_mapping(binding.doc, binding.mapping_inline)
        return None


def _elements(system: System) -> list[Element]:
    out: list[Element] = []
    for s in systems(system):
        out.append(s)
        out += [e for e in s.elements.values() if isinstance(e, Component)]
    return out


def assignments(sd: SystemDescription, container: Container, variables: dict,
                notes: list[str]) -> dict[tuple, Assignment]:
    """The winning value of every target reached by a binding (see the module docstring)."""
    sets, won, order = _Sets(container), {}, 0
    for element in _elements(sd.root):
        for b in element.bindings:
            pset, mapping = sets.paramset(b), sets.mapping(b)
            where = b.doc.at(b.el)
            applied = []
            for p in pset.params:
                name = b.prefix + p.name
                if mapping is None:
                    applied.append((name, p, p.value, False))
                    continue
                for e in (e for e in mapping if e.source == name):
                    try:
                        v = transformed(p.value, p.kind, e.transform)
                    except ValueError as err:
                        raise SSPError(f"{e.where} <MappingEntry source={e.source!r}>: "
                                       f"{err}") from None
                    applied.append((e.target, p, v, e.suppress_units))
            missed = []
            for name, p, value, suppress in applied:
                found = targets(element, name, variables)
                if not found:
                    missed.append(name)
                order += 1
                for t in found:
                    a = Assignment(t, p, value, suppress, len(element.path), order,
                                   f"{p.name!r} ({p.where})")
                    old = won.get(t)
                    if old is None or a.depth < old.depth or \
                            (a.depth == old.depth and a.order > old.order):
                        won[t] = a
            if missed:
                shown = ", ".join(repr(m) for m in missed[:5]) + \
                    (f" and {len(missed) - 5} more" if len(missed) > 5 else "")
                owner = "the root system" if not element.path else repr(".".join(element.path))
                notes.append(f"{len(missed)} parameter(s) of the binding at {where} name no "
                             f"variable or connector of {owner} and are ignored, as SSP "
                             f"allows: {shown}")
    return won


def coerce(value: object, kind: str, var) -> object:
    """``value`` (of SSP ``kind``) as the YAML start value of FMU variable ``var``; a
    ``ValueError`` says why it does not fit."""
    t = var.type
    if t in _REAL and kind in ("real", "integer"):
        return float(value)
    if t in _INTEGER and (kind == "integer" or (kind == "real" and float(value).is_integer())):
        return int(value)
    if t == "Boolean" and (kind == "boolean" or (kind == "integer" and value in (0, 1))):
        return bool(value)
    if t == "Enumeration":
        items = enum_items(var)
        if kind == "integer":
            return int(value)
        if kind == "enumeration":
            if value in items:
                return value
            raise ValueError(f"{value!r} is not an item of its enumeration "
                             f"({', '.join(items)})")
    if t in ("String", "Binary") and kind in ("string", "binary"):
        return str(value)
    raise ValueError(f"a {kind} value does not fit the {t} variable")


def start_values(won: dict[tuple, Assignment], variables: dict, fmu_units: dict,
                 notes: list[str]) -> dict[tuple, dict[str, object]]:
    """``{component path: {variable: start value}}`` from the winning assignments."""
    out: dict[tuple, dict[str, object]] = {}
    for (kind, path, name), a in won.items():
        if kind != "c":
            continue
        var = variables[path][name]
        label = f"parameter {a.origin}"
        here = f"{a.param.where} <Parameter name={a.param.name!r}>"
        if not settable_before_init(var):
            notes.append(f"{label} is ignored: variable {name!r} of {'.'.join(path)!r} "
                         f"takes no value before initialization (causality {var.causality}, "
                         f"variability {var.variability}, initial {var.initial})")
            continue
        value = a.value
        vu = variable_unit(var)
        if a.param.unit and vu and a.param.unit != vu and not a.suppress_units \
                and a.param.kind == "real":
            conv = conversion(a.param.unit, vu, a.param.units, fmu_units[path])
            if isinstance(conv, str):
                raise SSPError(f"{here}: for {'.'.join(path + (name,))!r}: {conv}")
            value = conv(value)
        try:
            out.setdefault(path, {})[name] = coerce(value, a.param.kind, var)
        except ValueError as err:
            raise SSPError(f"{here}: for {'.'.join(path + (name,))!r}: {err}") from None
    return out
