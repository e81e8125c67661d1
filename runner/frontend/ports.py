"""The signal-reference grammar: ``block.port``, ``block.port[i]``, ``block.port[i:j]``
(zero-based, half-open, on the flattened port) and connections ``src -> dst``.

This is the only module that parses reference strings; everything else uses ``PortRef``
(``runner/engine/refs.py``: the engine owns it).
"""
from __future__ import annotations

import re

from fmuloop.runner.engine.refs import PortRef

NAME = r"[A-Za-z_][A-Za-z0-9_]*"
#: ASCII only: a slice index is written with the digits 0-9 (never other scripts' digits)
_INDEX = r"\s*(-?[0-9]*)\s*"
_REF = re.compile(rf"^\s*({NAME})\.({NAME})\s*(?:\[{_INDEX}(?:(:){_INDEX})?\])?\s*$", re.ASCII)


def parse_ref(text: str) -> PortRef:
    """Parse ``block.port[i:j]``; raises ``ValueError`` saying what form is expected."""
    if not isinstance(text, str):
        raise ValueError(f"expected a signal reference 'block.port', got {text!r}")
    m = _REF.match(text)
    if not m:
        raise ValueError(f"{text!r} is not a signal reference; expected 'block.port', "
                         "'block.port[i]' or 'block.port[i:j]'")
    blk, port, a, colon, b = m.groups()
    if colon is None:
        if a is None:
            return PortRef(blk, port)
        if a == "":
            raise ValueError(f"{text!r}: empty index")
        return PortRef(blk, port, int(a), None, index=True)
    return PortRef(blk, port, int(a) if a else None, int(b) if b else None)


def parse_connection(text: str) -> tuple[PortRef, PortRef]:
    """Parse ``src -> dst``."""
    if not isinstance(text, str) or text.count("->") != 1:
        raise ValueError(f"{text!r} is not a connection; expected 'block.port -> block.port'")
    a, b = text.split("->")
    return parse_ref(a), parse_ref(b)


__all__ = ["NAME", "PortRef", "parse_connection", "parse_ref"]
