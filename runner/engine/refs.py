"""``PortRef``: a reference to (a slice of) one port, the engine's name for a signal.

The text form ``block.port[i:j]`` is parsed only by ``runner/frontend/ports.py``.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PortRef:
    """A reference to (a slice of) one port. ``start``/``stop`` index the flattened port;
    ``None`` means the whole port; ``index`` marks the single-element form ``[i]``."""

    block: str
    port: str
    start: int | None = None
    stop: int | None = None
    index: bool = False

    def __str__(self) -> str:
        s = f"{self.block}.{self.port}"
        if self.index:
            return s + f"[{self.start}]"
        if self.start is not None or self.stop is not None:
            a = "" if self.start is None else str(self.start)
            b = "" if self.stop is None else str(self.stop)
            return s + f"[{a}:{b}]"
        return s

    @property
    def whole(self) -> bool:
        return self.start is None and self.stop is None

    def bounds(self, size: int) -> tuple[int, int]:
        """Resolve to ``(start, stop)`` inside a flattened port of ``size`` elements; raises
        ``ValueError`` with a message saying what is out of range."""
        if self.whole:
            return 0, size
        a = 0 if self.start is None else self.start
        if a < 0:
            a += size
        if self.index:
            if not 0 <= a < size:
                raise ValueError(f"{self.block}.{self.port} has {size} elements, index "
                                 f"{self.start} is out of range")
            return a, a + 1
        b = size if self.stop is None else self.stop
        if b < 0:
            b += size
        if not 0 <= a < b <= size:
            raise ValueError(f"{self.block}.{self.port} has {size} elements, slice "
                             f"[{self.start if self.start is not None else ''}:"
                             f"{self.stop if self.stop is not None else ''}] is out of range "
                             "or empty")
        return a, b
