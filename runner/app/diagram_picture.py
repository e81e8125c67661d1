"""What a diagram picture shows: ``{block: (type, in_ports, out_ports)}`` and the wires
``(src_block, src_port, dst_block, dst_port, slice label)``, from a compiled diagram
(``fmuloop graph``: every port of every constructed block) or from a diagram's YAML tree alone
(the report of a results folder: its ``diagram.resolved.yaml``, whose relative paths and FMUs
may be gone; ports are those the block class declares and those the wires and ``log:`` name).
"""
from __future__ import annotations

from typing import Any

from fmuloop.runner.frontend.ports import parse_connection, parse_ref

__all__ = ["compiled_structure", "tree_structure"]

Structure = tuple[dict[str, tuple[str, list[str], list[str]]],
                  list[tuple[str, str, str, str, str]]]


def _label(ref) -> str:
    return "" if ref.whole else str(ref).split(".", 1)[1][len(ref.port):]


def compiled_structure(d, c) -> Structure:
    """The picture of ``d`` (a Diagram) compiled as ``c`` (``compile_diagram(d)``)."""
    blocks = {n: (d.spec.blocks[n].type, list(b.in_ports), list(b.out_ports))
              for n, b in c.blocks.items()}
    wires = [(w.src.block, w.src.port, w.dst.block, w.dst.port, _label(w.src))
             for w in c.wires]
    return blocks, wires


def tree_structure(tree: dict[str, Any]) -> Structure:
    """The picture of a diagram tree (a resolved diagram's data), without constructing any
    block: class-declared ports first, then those that wires or ``log:`` name. Unreadable
    entries are left out (the tree was checked when it ran)."""
    from fmuloop.blocks.registry import all_block_types

    types = all_block_types()
    blocks: dict[str, tuple[str, list[str], list[str]]] = {}
    for name, spec in (tree.get("blocks") or {}).items():
        typ = str(spec.get("type", "?")) if isinstance(spec, dict) else "?"
        cls = types.get(typ)
        ins = list(getattr(cls, "in_ports", {}) or {}) if cls else []
        outs = list(getattr(cls, "out_ports", {}) or {}) if cls else []
        if isinstance(spec, dict):          # ports named by the block's own YAML (fmu)
            for key, side in (("inputs", ins), ("outputs", outs)):
                if isinstance(spec.get(key), dict):
                    side.extend(p for p in spec[key] if p not in side)
        blocks[str(name)] = (typ, ins, outs)
    wires = []
    for text in tree.get("connections") or []:
        try:
            src, dst = parse_connection(text)
        except ValueError:
            continue
        if src.block in blocks and dst.block in blocks:
            wires.append((src.block, src.port, dst.block, dst.port, _label(src)))
            for blk, port, side in ((src.block, src.port, 2), (dst.block, dst.port, 1)):
                if port not in blocks[blk][side]:
                    blocks[blk][side].append(port)
    for text in tree.get("log") or []:
        try:
            ref = parse_ref(text)
        except ValueError:
            continue
        if ref.block in blocks and ref.port not in blocks[ref.block][1] + blocks[ref.block][2]:
            blocks[ref.block][2].append(ref.port)
    return blocks, wires
