"""Parameters that must agree across blocks, checked when the plan is compiled.

A block class declares ``couplings = {input port: (param, ...)}`` (a name may be a pair
``(mine, theirs)``) and, for the message, ``coupling_reasons = {input port: "why"}``. For every
wire into such a port, ``check_couplings`` compares each named attribute of the two block
instances (the values after the blocks normalised them: ``k: 7`` and ``k: [7, 7]`` are the same
gain) and refuses a mismatch with a ``PlanError`` (the compile step writes it at the
parameter's file:line) that names both blocks, the parameter, both values and the reason.

Rules (docs/guide.md, "Writing a diagram"):

* Only direct wires are followed. A slice of the driving block's output counts as that block
  (the whole parameter is compared). A port fed through another block (mux, gain, ...) is driven
  by that block.
* The driving block must have every coupled name of the port, or it is not the partner the
  coupling is about (a ``gain`` has a ``k`` but no ``alpha``): the wire is then not checked and a
  ``PlanWarning`` says so at the wire's line. An unconnected (optional) port has nothing to
  compare and is skipped silently.
* Values are equal when both are strings and equal, or both numeric with the same shape (a
  scalar stands for an array all of whose entries equal it) and every pair of entries agrees to
  a relative 1e-12 (so ``0.1*3`` equals ``0.3``; zeros must be exact).
"""
from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from fmuloop.blocks.base import Block, coupling_pairs, format_value
from fmuloop.runner.engine.places import PlanError, PlanWarning, SetAt

#: relative tolerance of the comparison (values parsed from text differ by round-off at most)
RTOL = 1e-12


def same_value(a: Any, b: Any) -> bool:
    """Whether two normalised parameter values are the same (see the module docstring)."""
    if isinstance(a, str) or isinstance(b, str) or a is None or b is None:
        return a == b
    try:
        x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    except (TypeError, ValueError):
        return bool(a == b)
    if x.shape != y.shape and x.ndim and y.ndim:
        return False
    x, y = np.broadcast_arrays(x, y)
    return bool(np.all(np.abs(x - y) <= RTOL * np.maximum(np.abs(x), np.abs(y))))


def check_couplings(blocks: dict[str, Block], drivers: dict) -> None:
    """Check every wire into a port with ``couplings`` (``drivers``: ``{(block, input):
    Wire}``, as built by ``graph.build_plan``); raise ``PlanError`` on the first mismatch."""
    for name, blk in blocks.items():
        for port, names in blk.couplings.items():
            w = drivers.get((name, port))
            if w is None or w.src.block == name:
                continue
            src_name = w.src.block
            src = blocks[src_name]
            pairs = coupling_pairs(names)
            reason = blk.coupling_reasons.get(port) or \
                f"declared in {type(blk).__name__}.couplings"
            missing = [theirs for _, theirs in pairs if not hasattr(src, theirs)]
            if missing:
                warnings.warn(PlanWarning(
                    w.path,
                    f"{name}.{port} is driven by block {src_name!r} ({src.type_name}), which has "
                    f"no parameter {', '.join(map(repr, missing))}: the coupling of "
                    f"{', '.join(m for m, _ in pairs)} ({reason}) is not checked (only direct "
                    "wires from the partner block are)"), stacklevel=2)
                continue
            for mine, theirs in pairs:
                if not hasattr(blk, mine):
                    raise TypeError(f"{type(blk).__name__}.couplings[{port!r}] names {mine!r}, "
                                    "which is not an attribute of the block")
                a, b = getattr(blk, mine), getattr(src, theirs)
                if same_value(a, b):
                    continue
                mine_at = ("blocks", name, "params", mine)
                theirs_at = ("blocks", src_name, "params", theirs)
                raise PlanError(
                    mine_at, f"block {name!r} parameter {mine!r} = {format_value(a)} must "
                    f"equal parameter {theirs!r} = {format_value(b)} of block {src_name!r}, "
                    f"which drives {name}.{port} ({reason}); {name}.{mine} is set at ",
                    SetAt(mine_at), f", {src_name}.{theirs} at ", SetAt(theirs_at),
                    f"; one value under 'parameters:', used as ${mine} by both blocks, keeps "
                    "them equal", fallback=w.path)
