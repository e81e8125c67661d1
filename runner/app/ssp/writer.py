"""A flattened system written as a diagram: ``fmu`` blocks, wires, and the math blocks that
carry out the connections' transformations (``gain`` for a factor, ``constant`` + ``sum`` for
an offset or for OSP's Sum functions; a constant source reaching an input is one
``constant``).

The diagram is emitted by a YAML emitter (never assembled as text), so every name SSP allows
(``p_Crane.e[1]``, ``a: b``, quotes, unicode) comes out quoted where YAML needs it, and the
text is read back and compared with what was meant before it is used. The header comment
says what SSP left open and how it was chosen; its texts are ASCII with escapes, so no name
can end the comment line.
"""
from __future__ import annotations

from fmuloop.runner.frontend.loader import dump_text
from fmuloop.runner.frontend.safe_yaml import load_yaml

from .flat import Const, Feed, FlatSystem, Port, block_name
from .xmlsafe import SSPError


def comment_text(text: str) -> str:
    """``text`` safe inside a ``#`` comment line: ASCII, no line breaks (escapes instead)."""
    out = text.encode("ascii", "backslashreplace").decode("ascii")
    return "".join(c if 32 <= ord(c) < 127 else f"\\x{ord(c):02x}" for c in out)


class _Diagram:
    def __init__(self, flat: FlatSystem):
        self.flat = flat
        self.blocks: dict[str, dict] = {}
        self.origin: dict[str, str] = {}
        self.connections: list[str] = []
        self.log: list[str] = []
        self.consts: dict[tuple, str] = {}      # one block per constant and value
        for c in flat.components:
            b = {"type": "fmu", "path": c.file, "kind": c.kind}
            if c.step is not None:
                b["step"] = c.step
            if not c.validate:
                b["validate"] = False
            b.update({"inputs": {}, "outputs": {}})
            if c.start:
                b["start"] = dict(c.start)
            if c.kind == "cs":
                b["params"] = {"direct_feedthrough": False}
            self.add(c.name, b, f"component {c.label!r} ({c.where})", generated=False)

    def add(self, name: str, block: dict, origin: str, generated: bool = True) -> str:
        """Add a block; a generated (helper) name that is taken gets a number, a component's
        is an error naming both origins."""
        if name in self.blocks:
            if not generated:
                raise SSPError(f"block names collide after sanitising: {origin} and "
                               f"{self.origin[name]} both become {name!r}")
            k = 2
            while f"{name}_{k}" in self.blocks:
                k += 1
            name = f"{name}_{k}"
        self.blocks[name] = block
        self.origin[name] = origin
        return name

    def port(self, p: Port, key: str) -> str:
        """``block.port`` of FMU variable ``p`` on the ``inputs``/``outputs`` side."""
        ports = self.blocks[p.block][key]
        for name, var in ports.items():
            if var == p.var:
                return f"{p.block}.{name}"
        name = base = block_name(p.var)
        k = 1
        while name in ports:
            k += 1
            name = f"{base}_{k}"
        ports[name] = p.var
        return f"{p.block}.{name}"

    def constant(self, c: Const, value: float, origin: str) -> str:
        key = (c.name, value)
        if key not in self.consts:
            self.consts[key] = self.add(c.name, {"type": "constant", "params": {"value": value}},
                                        origin) + ".y"
        return self.consts[key]

    def feed(self, f: Feed) -> str:
        """The reference of the signal equal to ``f``'s sum of terms (blocks added)."""
        refs, offset = [], 0.0
        for i, t in enumerate(f.terms):
            if isinstance(t.src, Const):
                refs.append(self.constant(t.src, t.affine(t.src.value), t.src.label))
                continue
            ref = self.port(t.src, "outputs")
            if t.affine.factor != 1.0:
                g = self.add(f"{f.name}__gain" + (f"{i + 1}" if len(f.terms) > 1 else ""),
                             {"type": "gain", "params": {"k": t.affine.factor}},
                             f"the transformation of {f.label}")
                self.connections.append(f"{ref} -> {g}.u")
                ref = f"{g}.y"
            offset += t.affine.offset
            refs.append(ref)
        if offset != 0.0:
            refs.append(self.add(f"{f.name}__offset", {"type": "constant",
                                                      "params": {"value": offset}},
                                 f"the offset of {f.label}") + ".y")
        if len(refs) == 1:
            return refs[0]
        s = self.add(f"{f.name}__sum", {"type": "sum", "params": {"signs": "+" * len(refs)}},
                     f"the sum into {f.label}")
        for i, ref in enumerate(refs):
            self.connections.append(f"{ref} -> {s}.in{i + 1}")
        return f"{s}.y"

    def build(self) -> dict:
        for f in self.flat.feeds:
            ref = self.feed(f)
            if f.dst is None:
                if ref not in self.log:
                    self.log.append(ref)
            else:
                self.connections.append(f"{ref} -> {self.port(f.dst, 'inputs')}")
        for p in self.flat.log:
            ref = self.port(p, "outputs")
            if ref not in self.log:
                self.log.append(ref)
        for c in self.flat.components:
            if c.log_all:
                for v in c.md.modelVariables:
                    if v.causality == "output" and v.type not in ("String", "Binary", "Clock"):
                        ref = self.port(Port(c.name, v.name), "outputs")
                        if ref not in self.log:
                            self.log.append(ref)
        for name in [c.name for c in self.flat.components]:
            b = self.blocks[name]
            for key in ("inputs", "outputs"):
                if not b[key]:
                    del b[key]
        return {"description": self.flat.title,
                "simulation": {"start_time": self.flat.start_time,
                               "stop_time": self.flat.stop_time, "step": self.flat.step,
                               "solver": "rk4"},
                "blocks": self.blocks, "connections": self.connections, "log": self.log}


def header(flat: FlatSystem) -> list[str]:
    lines = [f"imported by `fmuloop ssp import` from {flat.title}; the FMUs were copied next "
             "to this file.",
             "What SSP leaves to the master was chosen so:",
             f"- the communication step: {flat.why_step}",
             f"- the stop time: {flat.why_stop}",
             "- kind cs unless a component's implementation is ModelExchange (or its FMU offers "
             "only model exchange)",
             "- the components step in parallel (Jacobi): each co-simulation block reads the "
             "others' outputs of the previous communication point (direct_feedthrough: false)"]
    lines += [f"- note: {n}" for n in flat.notes]
    return ["# " + comment_text(line) for line in lines]


def diagram_text(flat: FlatSystem) -> str:
    """The diagram of ``flat`` as YAML text, checked to read back as written."""
    body = _Diagram(flat).build()
    text = "\n".join(header(flat)) + "\n" + dump_text(body)
    back, _ = load_yaml(text, "the imported diagram")
    if dump_text(back) != dump_text(body):   # pragma: no cover - an emitter defect, not input
        raise RuntimeError("the imported diagram does not read back as written")
    return text
