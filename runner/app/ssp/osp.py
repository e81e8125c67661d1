"""OSP system structure files (``OspSystemStructure.xml``, libcosim's own format, schema
0.1) as a ``FlatSystem``, read as libcosim's ``load_osp_config`` reads them:

* ``Simulators``: one FMU each (``source`` relative to the file), its ``stepSize`` and
  ``InitialValues`` (Real, Integer, Boolean, String) as the block's ``step:`` and ``start:``;
* ``StartTime``, ``EndTime``, ``BaseStepSize`` (libcosim's default: 0.1 s), ``Algorithm``
  (``fixedStep``; libcosim's ``ecco`` adaptive algorithm is refused);
* ``Functions``: ``LinearTransformation`` (signals ``in``, ``out``) as gain and offset,
  ``Sum`` (``in[0]`` .. ``in[n-1]``, ``out``) and ``VectorSum`` (groups ``in[i]``, ``out``)
  as sum blocks;
* ``Connections``: ``VariableConnection`` (the end that is an output drives the other, as in
  libcosim), ``SignalConnection`` (a variable and a function's signal),
  ``VariableGroupConnection`` and ``SignalGroupConnection`` (variable groups of the
  ``<modelName>_OspModelDescription.xml`` beside the FMU or the file, matched in order,
  nested groups first).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import PurePosixPath

from .bindings import coerce
from .container import Container
from .experiment import component_steps, settings
from .flat import FlatSystem, FMUComponent, Feed, Port, Term, block_name
from .paramsets import parse_value
from .units import Affine
from .xmlsafe import Doc, SSPError, local, parse_xml

_OUTPUTS = ("output", "calculatedParameter")
_KINDS = {"Real": "real", "Integer": "integer", "Boolean": "boolean", "String": "string"}


def _kids(el, name: str | None = None) -> list:
    return [c for c in el if isinstance(c.tag, str) and (name is None or local(c) == name)]


def _one(el, name: str):
    found = _kids(el, name)
    return found[0] if found else None


@dataclass
class OspFile:
    doc: Doc
    member: str
    simulators: list = field(default_factory=list)      # (element, FMUComponent)
    functions: dict = field(default_factory=dict)       # name -> element


def is_osp(root) -> bool:
    return local(root) == "OspSystemStructure"


def plan(container: Container, member: str) -> tuple[OspFile, list[FMUComponent]]:
    doc = parse_xml(container.read(member, "OSP system structure"),
                    f"{container.label}: {member}" if member else container.label)
    if not is_osp(doc.root):
        raise doc.error(doc.root, "is not an OSP system structure (OspSystemStructure)")
    osp = OspFile(doc, member)
    for bad in ("PlugSocketConnections", "BondConnections", "VariableConnections"):
        el = _one(doc.root, bad)
        if el is not None and _kids(el):
            raise doc.error(el, "is the early MSMI connection format, which libcosim no longer "
                                "reads and fmuloop does not import (use Connections)")
    algo = _one(doc.root, "Algorithm")
    if algo is not None and (algo.text or "").strip() not in ("", "fixedStep"):
        raise doc.error(algo, f"{(algo.text or '').strip()!r}: fmuloop imports the fixedStep "
                              "algorithm only")
    box = _one(doc.root, "Simulators")
    comps, names = [], {}
    for s in _kids(box, "Simulator") if box is not None else ():
        name = doc.attr(s, "name", required=True)
        if name in names:
            raise doc.error(s, f"a second simulator named {name!r}")
        names[name] = s
        src = container.resolve(member, doc.attr(s, "source", required=True),
                                f"{doc.at(s)} simulator {name!r} source")
        comps.append(FMUComponent(block_name(name), name, src, PurePosixPath(src).name,
                                  doc.at(s)))
        osp.simulators.append((s, comps[-1]))
    fbox = _one(doc.root, "Functions")
    for f in _kids(fbox) if fbox is not None else ():
        if local(f) not in ("LinearTransformation", "Sum", "VectorSum"):
            raise doc.error(f, "is a function libcosim does not define")
        fname = doc.attr(f, "name", required=True)
        if fname in osp.functions or fname in names:
            raise doc.error(f, f"the name {fname!r} is taken by another simulator or function")
        osp.functions[fname] = f
    if not comps:
        raise doc.error(doc.root, "has no Simulator; there is nothing to simulate")
    return osp, comps


def _text_number(doc: Doc, root, name: str) -> float | None:
    el = _one(root, name)
    if el is None:
        return None
    text = (el.text or "").strip()
    try:
        value = float(text)
    except ValueError:
        raise doc.error(el, f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise doc.error(el, f"{text!r} is not a finite number")
    return value


class _Resolver:
    def __init__(self, osp: OspFile, container: Container, comps: list[FMUComponent]):
        self.doc, self.container, self.osp = osp.doc, container, osp
        self.comps = {c.label: c for c in comps}
        self.vars = {c.label: {v.name: v for v in c.md.modelVariables} for c in comps}
        self.groups: dict[str, dict] = {}

    def var(self, el, sim_attr="simulator"):
        sim = self.doc.attr(el, sim_attr, required=True)
        name = self.doc.attr(el, "name", required=True)
        if sim not in self.comps:
            raise self.doc.error(el, f"names the simulator {sim!r}, which the file does not "
                                     "have")
        v = self.vars[sim].get(name)
        if v is None:
            raise self.doc.error(el, f"names {name!r}, which is not a variable of "
                                     f"{self.comps[sim].file}")
        return sim, v

    def port(self, sim: str, v) -> Port:
        return Port(self.comps[sim].name, v.name)

    def model_groups(self, sim: str) -> dict:
        """The variable groups of ``sim``'s OspModelDescription: {name: (variables, [nested
        group names])} over all levels."""
        if sim in self.groups:
            return self.groups[sim]
        comp = self.comps[sim]
        fname = f"{comp.md.modelName}_OspModelDescription.xml"
        found = None
        for base in (comp.source, self.osp.member):
            try:
                found = self.container.resolve(base, fname, fname)
                break
            except SSPError:
                continue
        if found is None:
            raise SSPError(f"{self.doc.file}: simulator {sim!r} is connected by variable "
                           f"groups, but there is no {fname} beside its FMU or the file")
        d = parse_xml(self.container.read(found, "OSP model description"),
                      f"{self.container.label}: {found}")
        out: dict = {}

        def walk(el):
            for g in _kids(el):
                if local(g) in ("Variable", "UnitDefinitions"):
                    continue
                gname = g.get("name")
                variables = [v.get("ref") or v.get("name") for v in _kids(g, "Variable")]
                if None in variables:
                    raise d.error(g, "has a Variable without a ref (or name) attribute")
                nested = [n.get("name") for n in _kids(g) if local(n) != "Variable"]
                if None in nested:
                    raise d.error(g, "holds a variable group without a name")
                if gname is not None:
                    out[gname] = (variables, nested, g, d)
                walk(g)
        box = _one(d.root, "VariableGroups")
        if box is not None:
            walk(box)
        self.groups[sim] = out
        return out

    def group(self, el) -> tuple[str, tuple]:
        sim = self.doc.attr(el, "simulator", required=True)
        name = self.doc.attr(el, "name", required=True)
        if sim not in self.comps:
            raise self.doc.error(el, f"names the simulator {sim!r}, which the file does not "
                                     "have")
        g = self.model_groups(sim).get(name)
        if g is None:
            raise self.doc.error(el, f"names the variable group {name!r}, which {sim}'s "
                                     "OspModelDescription does not define")
        return sim, g

    def pairs(self, el, a: tuple, b: tuple) -> list[tuple]:
        """Variable pairs of two groups: nested groups in order, then the variables."""
        (sa, ga), (sb, gb) = a, b
        if len(ga[1]) != len(gb[1]) or len(ga[0]) != len(gb[0]):
            raise self.doc.error(el, f"connects variable groups of different sizes "
                                     f"({sa}: {len(ga[0])} variables, {len(ga[1])} groups; "
                                     f"{sb}: {len(gb[0])}, {len(gb[1])})")
        out = []
        for na, nb in zip(ga[1], gb[1]):
            out += self.pairs(el, (sa, self.model_groups(sa)[na]),
                              (sb, self.model_groups(sb)[nb]))
        for va, vb in zip(ga[0], gb[0]):
            out.append(((sa, va), (sb, vb)))
        return out

    def named(self, el, sim: str, name: str):
        v = self.vars[sim].get(name)
        if v is None:
            raise self.doc.error(el, f"its group holds {name!r}, which is not a variable of "
                                     f"{self.comps[sim].file}")
        return v


def complete(osp: OspFile, container: Container, comps: list[FMUComponent],
             step: float | None, stop_time: float | None) -> FlatSystem:
    """The flat system of ``osp`` (the components' ``md`` filled in by the caller)."""
    doc, r = osp.doc, _Resolver(osp, container, comps)
    feeds: list[Feed] = []
    for s, comp in osp.simulators:
        if comp.md.coSimulation is None:
            raise doc.error(s, f"{comp.file} offers no co-simulation, which OSP runs")
        ivs = _one(s, "InitialValues")
        for iv in _kids(ivs, "InitialValue") if ivs is not None else ():
            vname = doc.attr(iv, "variable", required=True)
            typed = _kids(iv)
            var = r.vars[comp.label].get(vname)
            if var is None:
                raise doc.error(iv, f"names {vname!r}, which is not a variable of {comp.file}")
            if len(typed) != 1 or local(typed[0]) not in _KINDS:
                raise doc.error(iv, "needs one value element: Real, Integer, Boolean or String")
            kind = _KINDS[local(typed[0])]
            value = parse_value(doc, typed[0], kind, doc.attr(typed[0], "value", required=True))
            try:
                comp.start[vname] = coerce(value, kind, var)
            except ValueError as err:
                raise doc.error(iv, str(err)) from None

    def connect(el, a: tuple, b: tuple, affine: Affine = Affine()):
        (sa, va), (sb, vb) = a, b
        if va.causality not in _OUTPUTS:
            (sa, va), (sb, vb) = (sb, vb), (sa, va)
        if va.causality not in _OUTPUTS or vb.causality != "input":
            raise doc.error(el, f"connects {sa}.{va.name} ({va.causality}) and {sb}.{vb.name} "
                                f"({vb.causality}); one must be an output, the other an input")
        feeds.append(Feed(r.port(sb, vb), [Term(r.port(sa, va), affine)],
                          f"{r.comps[sb].name}__{block_name(vb.name)}", f"{sb}.{vb.name}"))

    signals: dict[tuple[str, str], list] = {}
    box = _one(doc.root, "Connections")
    for c in _kids(box) if box is not None else ():
        kind = local(c)
        if kind == "VariableConnection":
            a, b = _two(doc, c, "Variable")
            connect(c, r.var(a), r.var(b))
        elif kind == "VariableGroupConnection":
            a, b = _two(doc, c, "VariableGroup")
            for (sa, na), (sb, nb) in r.pairs(c, r.group(a), r.group(b)):
                connect(c, (sa, r.named(c, sa, na)), (sb, r.named(c, sb, nb)))
        elif kind in ("SignalConnection", "SignalGroupConnection"):
            sig = _one(c, "Signal" if kind == "SignalConnection" else "SignalGroup")
            end = _one(c, "Variable" if kind == "SignalConnection" else "VariableGroup")
            if sig is None or end is None:
                raise doc.error(c, "needs a signal and a variable (or their groups)")
            fname = doc.attr(sig, "function", required=True)
            if fname not in osp.functions:
                raise doc.error(sig, f"names the function {fname!r}, which the file does not "
                                     "define")
            key = (fname, doc.attr(sig, "name", required=True))
            if key in signals:
                raise doc.error(c, f"connects {fname}:{key[1]} a second time")
            signals[key] = [c, end, kind == "SignalGroupConnection"]
        else:
            raise doc.error(c, "is not a connection libcosim defines")
    feeds += _functions(osp, r, signals)
    flat = FlatSystem(f"OSP system structure {osp.member or container.label!r} of "
                      f"{container.label}", comps, feeds, [], [])
    for c in comps:                 # OSP declares no connectors: log every output (as
        c.log_all = True            # libcosim's file observer records every variable)
    base = _text_number(doc, doc.root, "BaseStepSize")
    file_step = (base, "the file's BaseStepSize") if base is not None else \
        (0.1, "libcosim's default base step, as the file has no BaseStepSize")
    settings(flat, doc.file, _text_number(doc, doc.root, "StartTime"),
             _text_number(doc, doc.root, "EndTime"), file_step, step, stop_time,
             "the file's EndTime", "the file gives no EndTime")
    hints = {}
    for s, comp in osp.simulators:
        h = doc.number(s, "stepSize")
        if h is not None:
            if not h > 0:
                raise doc.error(s, f"stepSize={s.get('stepSize')!r} must be positive")
            hints[comp.name] = h
    component_steps(flat, hints)
    return flat


def _two(doc: Doc, el, name: str) -> list:
    found = _kids(el, name)
    if len(found) != 2:
        raise doc.error(el, f"needs two {name} elements, it has {len(found)}")
    return found


def _count(doc: Doc, el, name: str) -> int:
    """A positive whole-number attribute (xs:positiveInteger), at most 10000."""
    value = doc.number(el, name, required=True)
    if not (value.is_integer() and 1 <= value <= 10_000):
        raise doc.error(el, f"{name}={el.get(name)!r} must be a whole number from 1 to 10000")
    return int(value)


def _functions(osp: OspFile, r: _Resolver, signals: dict) -> list[Feed]:
    doc, feeds = osp.doc, []

    def need(fname, sig, group=False):
        found = signals.get((fname, sig))
        if found is None or found[2] != group:
            kind = "SignalGroupConnection" if group else "SignalConnection"
            raise doc.error(osp.functions[fname], f"has no {kind} to its signal {sig!r} "
                                                  "(libcosim: 'Missing expected connection')")
        return found

    def output_dst(fname, found):
        sim, v = r.var(found[1])
        if v.causality != "input":
            raise doc.error(found[0], f"{fname}:out drives {sim}.{v.name}, which is not an input")
        return sim, v

    for fname, f in osp.functions.items():
        kind = local(f)
        if kind in ("LinearTransformation", "Sum"):
            n = 1 if kind == "LinearTransformation" else _count(doc, f, "inputCount")
            ins = ["in"] if kind == "LinearTransformation" else [f"in[{i}]" for i in range(n)]
            terms = []
            for sig in ins:
                sim, v = r.var(need(fname, sig)[1])
                if v.causality not in _OUTPUTS:
                    raise doc.error(need(fname, sig)[0], f"{sim}.{v.name} feeds {fname}:{sig} "
                                                         "but is not an output")
                affine = Affine(doc.number(f, "factor", 1.0), doc.number(f, "offset", 0.0)) \
                    if kind == "LinearTransformation" else Affine()
                terms.append(Term(r.port(sim, v), affine))
            sim, v = output_dst(fname, need(fname, "out"))
            feeds.append(Feed(r.port(sim, v), terms, block_name(fname), f"function {fname!r}"))
        else:
            n, dim = _count(doc, f, "inputCount"), _count(doc, f, "dimension")
            ins = [r.group(need(fname, f"in[{i}]", True)[1]) for i in range(n)]
            out_el = need(fname, "out", True)
            osim, og = r.group(out_el[1])
            for sim, g in ins + [(osim, og)]:
                if len(g[0]) != dim:
                    raise doc.error(f, f"has dimension {dim}, but the group of {sim} holds "
                                       f"{len(g[0])} variables")
            for j in range(dim):
                terms = [Term(r.port(sim, r.named(f, sim, g[0][j]))) for sim, g in ins]
                dst = r.named(f, osim, og[0][j])
                feeds.append(Feed(r.port(osim, dst), terms, f"{block_name(fname)}_{j}",
                                  f"function {fname!r} element {j}"))
    return feeds
