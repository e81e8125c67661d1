"""The caps on what fmuloop reads and allocates, and the one place that sets them.

Every file fmuloop opens is a regular file under a size cap (``input_files.py``), every
archive is read with caps on its members (``archives.py``) and every XML document with caps
on its size and depth (``xml_check.py``); a sweep is capped in runs and a diagram's memory in
megabytes. The values are those of ``current()``: the defaults below, or what the command
line's ``--limit NAME=VALUE`` gave (``parse_limit``). A diagram cannot raise them: its own
``simulation.max_memory_mb`` may only lower the ``memory_mb`` ceiling (``memory_budget_mb``).

=============  =========  ========================================================
name           default    what it caps
=============  =========  ========================================================
file_mb        1024       an FMU, SSP, LTI data or results file read back (MB)
members        10000      files in one archive (FMU, SSP, .npz)
member_mb      1024       one member of an archive, uncompressed (MB)
total_mb       2048       the members read or extracted from one archive (MB)
ratio          200        uncompressed / compressed size of a member above 1 MB
xml_mb         64         an XML document (modelDescription.xml, an SSD), in MB
xml_depth      100        nesting of elements in an XML document
variables      200000     model variables an FMU declares
variants       10000      runs of one sweep (its grid times its variants)
memory_mb      2048       the ceiling of a diagram's simulation.max_memory_mb (MB)
=============  =========  ========================================================

The YAML files (diagrams, sweep and tune files) keep their own fixed limits
(``runner/frontend/safe_yaml.py``: 1 MB, nesting 64, 10 000 values).
"""
from __future__ import annotations

import dataclasses
from contextlib import contextmanager
from dataclasses import dataclass

from fmuloop.errors import FmuloopError

__all__ = ["Limits", "current", "use", "set_limits", "parse_limit", "limit_hint",
           "memory_budget_mb", "RATIO_FLOOR_BYTES"]

#: members smaller than this (uncompressed) are not held to the compression ratio
RATIO_FLOOR_BYTES = 1 << 20


@dataclass(frozen=True)
class Limits:
    """The caps (module docstring); megabytes are 10^6 bytes."""
    file_mb: float = 1024.0
    members: int = 10_000
    member_mb: float = 1024.0
    total_mb: float = 2048.0
    ratio: float = 200.0
    xml_mb: float = 64.0
    xml_depth: int = 100
    variables: int = 200_000
    variants: int = 10_000
    memory_mb: float = 2048.0

    def bytes(self, name: str) -> int:
        """A cap in MB as bytes."""
        return int(getattr(self, name) * 1e6)


_current = Limits()


def current() -> Limits:
    """The limits in force in this process."""
    return _current


def set_limits(limits: Limits) -> None:
    """Make ``limits`` the limits of this process (and of the processes it forks)."""
    global _current
    _current = limits


@contextmanager
def use(limits: Limits | None = None, **changes):
    """``limits`` (default: the current ones), with ``changes`` (``variables=10**6``), in
    force inside the block."""
    old = current()
    new = dataclasses.replace(limits or old, **changes) if changes else (limits or old)
    set_limits(new)
    try:
        yield new
    finally:
        set_limits(old)


def parse_limit(text: str, base: Limits | None = None) -> Limits:
    """``base`` (default ``current()``) with one ``NAME=VALUE`` of ``--limit`` applied; a bad
    one is a ``FmuloopError`` naming the limits."""
    base = current() if base is None else base
    names = [f.name for f in dataclasses.fields(Limits)]
    name, sep, value = str(text).partition("=")
    name = name.strip()
    if not sep or name not in names:
        raise FmuloopError(f"--limit {text!r}: expected NAME=VALUE with NAME one of "
                           f"{', '.join(names)}")
    kind = type(getattr(base, name))
    try:
        number = float(value)
        if not (number > 0 and number < float("inf")):
            raise ValueError
        v = kind(number)
        if kind is int and v != number:
            raise ValueError
    except ValueError:
        raise FmuloopError(f"--limit {name}: expected a positive "
                           f"{'whole ' if kind is int else ''}number, got {value!r}") from None
    return dataclasses.replace(base, **{name: v})


def limit_hint(name: str) -> str:
    """How to raise a limit, for the end of a message."""
    return f"--limit {name}=N raises it"


def memory_budget_mb(diagram_mb: float) -> float:
    """The memory budget of a run: the diagram's ``simulation.max_memory_mb``, at most the
    ``memory_mb`` ceiling of the command line (a diagram may lower it, never raise it)."""
    return min(float(diagram_mb), float(current().memory_mb))
