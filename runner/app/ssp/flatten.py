"""Nested SSP systems flattened to FMU-to-FMU feeds.

Every connection of every system is an edge between two *nodes*: a variable of a component,
or a connector of a system (seen from inside the system that owns it, or from outside, in its
parent). Which end is the source follows the SSD's table of allowed connections: from
outside, an element's output (local, calculatedParameter, constant) is a source and its input
(parameter) a destination; from inside a system it is the other way round; for a component
the FMU variable's causality decides; ``inout``/``unspecified`` take the role the other end
leaves. Connectors of subsystems are pass-throughs: each FMU input is traced upstream,
through any number of system connectors, to the FMU output that drives it, composing on the
way the unit conversions (SSP: from the start connector's unit to the end connector's, unless
``suppressUnitConversion``; a connector without a unit passes the unit on) and the
LinearTransformations (applied after the conversion of their connection).

A system input (or parameter) connector that nothing drives is a constant: the value a
parameter binding gives it, else 0.0 (what fmpy's ``simulate_ssp`` and OMSimulator hold an
undriven system input at); a note says which. A constant reaching an FMU *parameter* is its
start value; an FMU output reaching one is refused (fmuloop sets parameters once, before
initialization). The root system's outputs are logged (a transformed one through a probe).
"""
from __future__ import annotations

from fmuloop.fmus.description import variable_unit

from .bindings import coerce
from .flat import Const, Feed, FMUComponent, Port, Term, block_name
from .ssd import Component, System, SystemDescription, systems
from .units import IDENTITY, conversion, fmu_units
from .xmlsafe import SSPError

_SOURCE_CAUSALITY = ("output", "local", "calculatedParameter")
_DEST_CAUSALITY = ("input", "parameter", "structuralParameter")
_REAL = ("Real", "Float64", "Float32")


class _Graph:
    def __init__(self, sd: SystemDescription, comps: dict[tuple, FMUComponent], won: dict,
                 notes: list[str]):
        self.sd, self.comps, self.won, self.notes = sd, comps, won, notes
        self.doc = sd.doc
        self.vars = {p: {v.name: v for v in c.md.modelVariables} for p, c in comps.items()}
        # a component's units: its FMU's definitions over the SSD's (a connector's declared
        # unit is one of the SSD's)
        self.units = {p: {**sd.units, **fmu_units(c.md)} for p, c in comps.items()}
        self.inbound: dict[tuple, tuple] = {}
        self.sources: set[tuple] = set()
        self.systems = {s.path: s for s in systems(sd.root)}

    # ------------------------------------------------------------------ the ends
    def end(self, system: System, conn, side: tuple) -> tuple[tuple, str | None, object]:
        """(node, role, info) of one end of ``conn``: role "src", "dst" or None (wild)."""
        elem, cname = side
        if elem is None:
            c = system.connectors.get(cname)
            if c is None:
                raise self.doc.error(conn.el, f"names the connector {cname!r}, which system "
                                              f"{system.name!r} does not have")
            return ("s", system.path, cname), _role(c.kind, inside=True), c
        e = system.elements[elem]
        if isinstance(e, System):
            c = e.connectors.get(cname)
            if c is None:
                raise self.doc.error(conn.el, f"names the connector {cname!r} of system "
                                              f"{elem!r}, which it does not have")
            return ("s", e.path, cname), _role(c.kind, inside=False), c
        var = self.vars[e.path].get(cname)
        if var is None:
            raise self.doc.error(conn.el, f"names {cname!r} of component {elem!r}, which is "
                                          f"not a variable of {self.comps[e.path].file}")
        declared = e.connectors.get(cname)
        vu = variable_unit(var)
        if declared is not None and declared.unit and vu and declared.unit != vu:
            raise self.doc.error(declared.el, f"of component {elem!r} is in {declared.unit!r}, "
                                              f"its FMU variable in {vu!r}; a component's "
                                              "connector has the unit of its variable")
        role = "src" if var.causality in _SOURCE_CAUSALITY or var.variability in ("constant",) \
            else "dst" if var.causality in _DEST_CAUSALITY else None
        if role is None:
            raise self.doc.error(conn.el, f"connects {elem}.{cname}, of causality "
                                          f"{var.causality!r}, which carries no signal")
        return ("c", e.path, cname), role, var

    def build(self) -> None:
        for system in self.systems.values():
            for conn in system.connections:
                a, ra, _ = self.end(system, conn, conn.start)
                b, rb, _ = self.end(system, conn, conn.end)
                if ra is None and rb is None:
                    raise self.doc.error(conn.el, "joins two connectors of kind inout/"
                                                  "unspecified; the direction is unknown")
                ra = ra or ("dst" if rb == "src" else "src")
                rb = rb or ("dst" if ra == "src" else "src")
                if ra == rb:
                    what = "inputs" if ra == "dst" else "outputs"
                    raise self.doc.error(conn.el, f"joins two {what} ({_text(conn.start)} and "
                                                  f"{_text(conn.end)}); one end must drive "
                                                  "the other")
                src, dst = (a, b) if ra == "src" else (b, a)
                if dst in self.inbound:
                    first = self.inbound[dst][1]
                    raise self.doc.error(conn.el, f"drives {_node(dst)} a second time (first "
                                                  f"at line {first.el.sourceline}); an input "
                                                  "has one source")
                self.inbound[dst] = (src, conn)
                self.sources.add(src)

    # ------------------------------------------------------------------ units
    def unit_of(self, node: tuple) -> tuple[str | None, dict]:
        kind, path, name = node
        if kind == "c":
            var = self.vars[path][name]
            declared = next((c for c in [self._element(path).connectors.get(name)] if c), None)
            return (variable_unit(var) or (declared.unit if declared else None) or None,
                    self.units[path])
        c = self.systems[path].connectors[name]
        return c.unit, self.sd.units

    def _element(self, path: tuple) -> Component:
        return self.systems[path[:-1]].elements[path[-1]]

    # ------------------------------------------------------------------ tracing
    def trace(self, dst: tuple):
        """The source node of ``dst`` and the affine map from it, or (None, None)."""
        hops, node, seen = [], dst, {dst}
        while node in self.inbound:
            src, conn = self.inbound[node]
            hops.append((conn, node))
            if src[0] == "c":
                node = src
                break
            if src in seen:
                raise self.doc.error(conn.el, "closes a loop of system connectors that no FMU "
                                              "drives")
            seen.add(src)
            node = src
        if node == dst:
            return None, None
        unit, table = self.source_unit(node)
        affine = IDENTITY
        for conn, end in reversed(hops):
            eu, etable = self.unit_of(end)
            if unit and eu and unit != eu and not conn.suppress_units:
                conv = conversion(unit, eu, table, etable)
                if isinstance(conv, str):
                    raise self.doc.error(conn.el, conv)
                affine = affine.then(conv)
            if conn.transform is not None:
                self._check_real(conn, node, end)
                affine = affine.then(conn.transform)
            if eu:
                unit, table = eu, etable
        return node, affine

    def source_unit(self, node: tuple) -> tuple[str | None, dict]:
        if node[0] == "c":
            return self.unit_of(node)
        a = self.won.get(node)
        if a is not None and a.param.unit:
            return a.param.unit, a.param.units
        return self.unit_of(node)

    def _check_real(self, conn, src: tuple, dst: tuple) -> None:
        for kind, path, name in (src, dst):
            typ = self.vars[path][name].type if kind == "c" else \
                self.systems[path].connectors[name].type
            if kind == "c" and typ not in _REAL or kind == "s" and typ not in (None, "real"):
                raise self.doc.error(conn.el, f"has a LinearTransformation, but "
                                              f"{_node((kind, path, name))} is of type {typ}; "
                                              "SSP allows it on Real connectors only")

    def constant(self, node: tuple) -> Const | None:
        kind, path, name = node
        c = self.systems[path].connectors[name]
        a = self.won.get(node)
        label = ".".join(path + (name,))
        if a is not None:
            if a.param.kind not in ("real", "integer", "boolean"):
                raise SSPError(f"{a.param.where}: parameter {a.param.name!r} gives the system "
                               f"connector {label!r} a {a.param.kind} value; it drives a "
                               "signal, which is a number")
            return Const(block_name("__".join(path + (name,))), float(a.value), label)
        if c.kind == "parameter":
            return None
        self.notes.append(f"system input {label!r} ({self.doc.at(c.el)}) is driven by nothing "
                          "and no parameter binding gives it a value: held at 0.0, as fmpy "
                          "and OMSimulator hold it")
        return Const(block_name("__".join(path + (name,))), 0.0, label)


def _role(kind: str, inside: bool) -> str | None:
    src_inside = kind in ("input", "parameter", "structuralParameter")
    dst_inside = kind in ("output", "calculatedParameter", "local", "constant")
    if not (src_inside or dst_inside):
        return None
    return ("src" if src_inside else "dst") if inside else ("dst" if src_inside else "src")


def _text(side: tuple) -> str:
    return f"{side[0]}.{side[1]}" if side[0] else side[1]


def _node(node: tuple) -> str:
    kind, path, name = node
    return ("variable " if kind == "c" else "connector ") + repr(".".join(path + (name,)))


def flatten(sd: SystemDescription, comps: dict[tuple, FMUComponent], won: dict,
            notes: list[str]) -> tuple[list[Feed], list[Port]]:
    """The feeds of every FMU input the connections reach and of every root output, and the
    ports to log; constants that reach FMU parameters become their start values."""
    g = _Graph(sd, comps, won, notes)
    g.build()
    feeds, log = [], []
    for dst in list(g.inbound):
        kind, path, name = dst
        is_root_out = kind == "s" and path == () and _role(
            g.systems[()].connectors[name].kind, inside=True) == "dst"
        if kind != "c" and not is_root_out:
            continue
        src, affine = g.trace(dst)
        if src is None:
            continue
        term_src = Port(comps[src[1]].name, src[2]) if src[0] == "c" else g.constant(src)
        if is_root_out:
            if term_src is not None:
                feeds.append(Feed(None, [Term(term_src, affine)], block_name(name),
                                  f"system output {name!r}"))
            continue
        comp, var = comps[path], g.vars[path][name]
        if var.causality in ("parameter", "structuralParameter"):
            _parameter(g, comp, var, term_src, affine, dst)
            continue
        if term_src is None:
            continue
        feeds.append(Feed(Port(comp.name, name), [Term(term_src, affine)],
                          f"{comp.name}__{block_name(name)}", f"{comp.label}.{name}"))
    for path, comp in comps.items():
        declared = g._element(path).connectors
        comp.log_all = not declared
        for cname, c in declared.items():
            var = g.vars[path].get(cname)
            if var is None:
                notes.append(f"connector {cname!r} of component {comp.label!r} "
                             f"({g.doc.at(c.el)}) is not a variable of {comp.file}; it is "
                             "connected to nothing and ignored")
            elif var.causality == "output" and c.kind in ("output", "local"):
                log.append(Port(comp.name, cname))
    for src in g.sources:
        if src[0] == "c" and Port(comps[src[1]].name, src[2]) not in log:
            log.append(Port(comps[src[1]].name, src[2]))
    return feeds, log


def _parameter(g: _Graph, comp: FMUComponent, var, src, affine, dst: tuple) -> None:
    """A value reaching an FMU parameter through connections: its start value."""
    conn = g.inbound[dst][1]
    if isinstance(src, Port):
        raise g.doc.error(conn.el, f"wires a signal to the parameter {comp.label}.{var.name}; "
                                   "fmuloop sets parameters once, before initialization, so "
                                   "only a value (a system parameter connector) can reach one")
    if src is None:
        return
    value = affine(src.value)
    if var.type == "Boolean" and value in (0.0, 1.0):
        value = bool(value)
    else:
        try:
            value = coerce(value, "real", var)
        except ValueError as err:
            raise g.doc.error(conn.el, f"gives {comp.label}.{var.name} the value {value!r}: "
                                       f"{err}") from None
    comp.start[var.name] = value
