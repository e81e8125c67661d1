"""The memory budget of a diagram (``simulation.max_memory_mb``, at most the command line's
``memory_mb`` ceiling: an untrusted diagram cannot raise its own budget).

Two checks keep a size typo (a hidden layer of 10^8 neurons, a gain of width 10^9, a delay of
10^12 ms) from ending in a ``MemoryError`` traceback or a machine swapping to death:

* an estimate before the plan is allocated: the signal buffer, the state vector with its
  derivative and solver stages, from the declared port and state shapes (``plan_estimate``);
* a ceiling while blocks are constructed and started, when they allocate what their
  parameters ask for (weights, histories): on Linux the data segment may grow by at most the
  budget (``RLIMIT_DATA``), so an allocation past it fails at once instead of being
  overcommitted; every ``MemoryError`` then becomes one error naming the block
  (``memory_ceiling``).
"""
from __future__ import annotations

import math
from contextlib import contextmanager

from fmuloop.limits import current, limit_hint, memory_budget_mb

try:
    import resource
except ImportError:          # pragma: no cover - not on Windows
    resource = None

#: float64 copies of the state vector: X, DX, and up to six solver stages and a saved state
STATE_COPIES = 9
_active = False


def _data_bytes() -> int | None:
    """The current size of the process's data segment (Linux ``VmData``), or None."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmData:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError):
        pass
    return None


@contextmanager
def memory_ceiling(budget_bytes: float):
    """Let the process's data segment grow by at most ``budget_bytes`` inside the block (Linux;
    elsewhere nothing is limited). Nested uses keep the outer ceiling."""
    global _active
    data = _data_bytes()
    if _active or resource is None or data is None or not hasattr(resource, "RLIMIT_DATA"):
        yield
        return
    soft, hard = resource.getrlimit(resource.RLIMIT_DATA)
    limit = data + int(budget_bytes)
    if soft != resource.RLIM_INFINITY:
        limit = min(limit, soft)
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)
    try:
        resource.setrlimit(resource.RLIMIT_DATA, (limit, hard))
    except (ValueError, OSError):
        yield
        return
    _active = True
    try:
        yield
    finally:
        _active = False
        resource.setrlimit(resource.RLIMIT_DATA, (soft, hard))


def plan_estimate(blocks) -> tuple[int, list[tuple[int, str]]]:
    """Bytes the plan will allocate for ``blocks`` (signals and states with their copies) and
    the largest items ``(bytes, "block 'b' output 'y' (n elements)")``, from the declared
    shapes alone."""
    items = []
    for name, blk in blocks.items():
        for port, shp in blk.out_shapes().items():
            n = math.prod(shp)
            items.append((8 * n, f"block {name!r} output {port!r} ({n} elements)"))
        for st, shp in blk.state_shapes().items():
            n = math.prod(shp)
            items.append((8 * STATE_COPIES * n, f"block {name!r} state {st!r} ({n} elements)"))
    items.sort(reverse=True)
    return sum(b for b, _ in items), items[:3]


def mb(nbytes: float) -> str:
    """``nbytes`` in MB, GB or TB as text."""
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if nbytes >= scale or unit == "MB":
            return f"{nbytes / scale:.3g} {unit}"
    return ""  # pragma: no cover


def budget_mb(diagram_mb: float) -> float:
    """The budget of a diagram whose ``simulation.max_memory_mb`` is ``diagram_mb``: at most
    the command line's ``memory_mb`` ceiling (``fmuloop.limits``; the diagram may only lower
    it)."""
    return memory_budget_mb(diagram_mb)


def budget_text(diagram_mb: float) -> str:
    """The budget in force, for a message: the diagram's, or the ceiling that capped it."""
    ceiling = current().memory_mb
    if diagram_mb <= ceiling:
        return f"simulation.max_memory_mb = {diagram_mb:g} MB"
    return (f"the memory ceiling of {ceiling:g} MB (simulation.max_memory_mb = {diagram_mb:g} "
            f"MB asks for more; {limit_hint('memory_mb')})")


__all__ = ["memory_ceiling", "plan_estimate", "mb", "budget_mb", "budget_text", "STATE_COPIES"]
