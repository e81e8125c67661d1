"""Errors and warnings at a place of the diagram's tree.

The engine knows the tree paths of what it compiles (a wire is ``("connections", i)``, a block
``("blocks", name)``, a parameter ``("blocks", name, "params", p)``) but no files or lines: it
raises ``PlanError`` and warns ``PlanWarning`` with the path, and the compile step
(``runner/app/compile.py``) writes them as ``file:line: ...``. A message may mention other
places (``LineOf``, ``SetAt``), which the compile step writes out too.
"""
from __future__ import annotations

from dataclasses import dataclass

from fmuloop.errors import FmuloopError, FmuloopWarning


@dataclass(frozen=True)
class LineOf:
    """In a message: the line of ``path`` (or of its nearest recorded ancestor)."""

    path: tuple


@dataclass(frozen=True)
class SetAt:
    """In a message: where ``path`` is written (``line 57``, ``parent.yaml:12`` for a value
    inherited through ``extends:``), or ``its default`` if it is not written."""

    path: tuple


def _unlocated(parts) -> str:
    return "".join(p if isinstance(p, str) else "?" for p in parts)


class PlanError(FmuloopError, ValueError):
    """A problem at ``path`` of the diagram's tree, or at ``fallback`` when ``path`` is not
    written in the file (``path`` None: the file as a whole); ``parts`` are the message's text
    and places; ``where`` names the element (``'a.y -> b.u'``, ``block 'b'``)."""

    def __init__(self, path: tuple | None, *parts, where: str | None = None,
                 fallback: tuple | None = None):
        self.path, self.parts, self.where, self.fallback = path, parts, where, fallback
        super().__init__(_unlocated(parts))


class PlanWarning(FmuloopWarning):
    """Accepted input the user should know about, at ``path`` of the diagram's tree."""

    def __init__(self, path: tuple, *parts):
        self.path, self.parts = path, parts
        super().__init__(_unlocated(parts))
