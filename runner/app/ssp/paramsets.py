"""Parameter sets (.ssv, ``ssv:ParameterSet``) and parameter mappings (.ssm,
``ssm:ParameterMapping``), in files or inline, read into plain values.

A parameter is a name, a kind of value (``real``, ``integer``, ``boolean``, ``string``,
``enumeration`` (an item name), ``binary`` (hex text)), its unit (Real only, a unit of the
set's own ``Units``) and where it was written. A mapping entry renames a parameter
(``source`` -> ``target``) and may transform its value: a LinearTransformation (Real values),
or a Boolean/Integer/Enumeration mapping table (values not in the table are kept, as SSP's
common content says). Array parameters (``Dimension``) are refused with their line.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .ssd import VALUE_TYPES
from .units import Affine, BaseUnit, base_unit
from .xmlsafe import SSC, SSM, SSV, Doc, local


@dataclass
class Param:
    name: str
    kind: str
    value: object
    unit: str | None
    units: dict[str, BaseUnit]       # the unit definitions of the file it is in
    where: str                       # "file line N"


@dataclass
class Entry:
    source: str
    target: str
    transform: object = None         # Affine, or a dict (mapping table), or None
    suppress_units: bool = False
    where: str = ""


@dataclass
class ParamSet:
    name: str
    params: list[Param] = field(default_factory=list)


def _units(doc: Doc, root) -> dict[str, BaseUnit]:
    out = {}
    for box in (c for c in root if isinstance(c.tag, str) and local(c) == "Units"):
        for u in (c for c in box if isinstance(c.tag, str) and local(c) == "Unit"):
            b = doc.child(u, SSC, "BaseUnit")
            try:
                out[doc.attr(u, "name", required=True)] = base_unit(
                    (lambda n: None) if b is None else b.get)
            except ValueError as err:
                raise doc.error(b if b is not None else u, str(err)) from None
    return out


def _value(doc: Doc, el, kind: str) -> object:
    """The value of a typed parameter element (``<ssv:Real value="2"/>``)."""
    text = el.get("value")
    if text is None:
        values = [v.get("value") for v in el if isinstance(v.tag, str) and local(v) == "Value"]
        if len(values) != 1 or values[0] is None:
            raise doc.error(el, "has no value attribute (or more than one Value)")
        text = values[0]
    return parse_value(doc, el, kind, text)


def parse_value(doc: Doc, el, kind: str, text: str) -> object:
    """``text`` as a value of ``kind`` (xs:double, xs:int, xs:boolean, ...), or an error at
    ``el``."""
    t = text.strip()
    try:
        if kind == "real":
            return float(t)
        if kind == "integer":
            return int(t)
        if kind == "boolean":
            if t in ("true", "1"):
                return True
            if t in ("false", "0"):
                return False
            raise ValueError
    except ValueError:
        raise doc.error(el, f"value={text!r} is not a {kind} value") from None
    return text            # string, enumeration (item name), binary (hex)


def read_paramset(doc: Doc, root) -> ParamSet:
    """A ``ssv:ParameterSet`` element (the root of an .ssv, or inline in a binding)."""
    if root.tag != f"{{{SSV}}}ParameterSet":
        raise doc.error(root, f"is not an ssv:ParameterSet (namespace {SSV})")
    units = _units(doc, root)
    out = ParamSet(root.get("name") or "")
    box = doc.child(root, SSV, "Parameters")
    for p in doc.children(box, SSV, "Parameter") if box is not None else ():
        name = doc.attr(p, "name", required=True)
        typed = [c for c in p if isinstance(c.tag, str) and c.tag.startswith(f"{{{SSV}}}")
                 and local(c) in VALUE_TYPES]
        if any(local(c) == "Dimension" for c in p if isinstance(c.tag, str)):
            raise doc.error(p, "is an array parameter (Dimension), which fmuloop does not "
                               "import")
        if len(typed) != 1:
            raise doc.error(p, "needs exactly one value element (Real, Integer, Boolean, "
                               "String, Enumeration, ...)")
        kind = VALUE_TYPES[local(typed[0])]
        out.params.append(Param(name, kind, _value(doc, typed[0], kind),
                                typed[0].get("unit") if kind == "real" else None, units,
                                doc.at(p)))
    return out


def _table(doc: Doc, el, kind: str) -> dict:
    table = {}
    for m in (c for c in el if isinstance(c.tag, str) and local(c) == "MapEntry"):
        src = parse_value(doc, m, kind, doc.attr(m, "source", required=True))
        if src in table:
            raise doc.error(m, f"maps the source value {src!r} twice")
        table[src] = parse_value(doc, m, kind, doc.attr(m, "target", required=True))
    return table


def read_mapping(doc: Doc, root) -> list[Entry]:
    """A ``ssm:ParameterMapping`` element (an .ssm's root, or inline); a target mapped twice
    is an error (SSP: "must not map multiple parameters to the same name")."""
    if root.tag != f"{{{SSM}}}ParameterMapping":
        raise doc.error(root, f"is not an ssm:ParameterMapping (namespace {SSM})")
    out, targets = [], {}
    for e in doc.children(root, SSM, "MappingEntry"):
        entry = Entry(doc.attr(e, "source", required=True), doc.attr(e, "target", required=True),
                      suppress_units=(e.get("suppressUnitConversion") or "").strip()
                      in ("true", "1"), where=doc.at(e))
        if entry.target in targets:
            raise doc.error(e, f"maps a second parameter to {entry.target!r} (the first at "
                               f"{targets[entry.target]}); SSP forbids it")
        targets[entry.target] = entry.where
        for t in (c for c in e if isinstance(c.tag, str)):
            name = local(t)
            if name == "LinearTransformation":
                entry.transform = Affine(doc.number(t, "factor", 1.0),
                                         doc.number(t, "offset", 0.0))
            elif name == "BooleanMappingTransformation":
                entry.transform = _table(doc, t, "boolean")
            elif name == "IntegerMappingTransformation":
                entry.transform = _table(doc, t, "integer")
            elif name == "EnumerationMappingTransformation":
                entry.transform = _table(doc, t, "enumeration")
        out.append(entry)
    return out


def transformed(value: object, kind: str, transform) -> object:
    """``value`` after a mapping entry's transform; a ``ValueError`` if it does not apply."""
    if transform is None:
        return value
    if isinstance(transform, Affine):
        if kind != "real":
            raise ValueError(f"a LinearTransformation applies to Real values, not to a {kind} "
                             "value")
        return transform(value)
    return transform.get(value, value)
