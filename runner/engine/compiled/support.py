"""Which backend a diagram gets: the compiled one needs a fixed-step solver, logged views in
the signal buffer, numba, and at least one block that gives its math as kernels (blocks.base);
otherwise the run is interpreted and one line says why. A block without kernels (or a method
without one) runs in Python from the compiled loop (``python_blocks``: the service callback,
service.py, at its sample hits, or in every stage for a continuous one). Checked without
importing numba."""
from __future__ import annotations

import importlib.util

import numpy as np

from fmuloop.blocks.base import KERNEL_METHODS, Block, kernel_functions
from fmuloop.runner.engine.compiled.codegen import value_offset
from fmuloop.runner.engine.compiled.program import compilable, python_slots
from fmuloop.runner.engine.solvers.registry import FIXED

BACKENDS = ("interpreted", "compiled")


def has_kernels(blk: Block) -> bool:
    """Whether any method of ``blk`` runs compiled."""
    return any(fn for m in KERNEL_METHODS for fn in kernel_functions(blk, m) if compilable(fn))


def python_blocks(plan) -> list[str]:
    """``'name' (type)`` of the blocks with a method the compiled loop runs in Python."""
    return [f"{s.name!r} ({s.blk.type_name})" for s in python_slots(plan)]


def python_note(plan, most: int = 3) -> str | None:
    """One line naming the blocks that run in Python from the compiled loop, or None."""
    names = python_blocks(plan)
    if not names:
        return None
    shown = ", ".join(f"block {n}" for n in names[:most])
    more = f" and {len(names) - most} more" if len(names) > most else ""
    verb = "runs" if len(names) == 1 else "run"
    return f"{shown}{more} {verb} in Python from the compiled loop (no compiled kernel)"


def plan_obstacle(plan, solver: str, views: list[np.ndarray] = ()) -> str | None:
    """Why ``plan`` with ``solver`` cannot run compiled (the first reason found), or None.
    ``views`` are the logged and metric views, which must lie in the plan's signal buffer."""
    if solver not in FIXED:
        return (f"simulation.solver {solver!r} is a variable-step scipy solver (compiled: "
                f"{', '.join(FIXED)})")
    if plan.slots and not any(has_kernels(s.blk) for s in plan.slots):
        names = ", ".join(f"{s.name!r} ({s.blk.type_name})" for s in plan.slots[:3])
        return f"no block has a compiled kernel ({names}{', ...' if len(plan.slots) > 3 else ''})"
    for lp in plan.loops:
        sampled = [s.name for s in plan.visits[lp.start:lp.stop] if s.sampled]
        if sampled:
            return f"{lp.name} has sampled blocks ({', '.join(dict.fromkeys(sampled))}), " \
                   "solved by the interpreted master"
    for v in views:
        if value_offset(plan.values, v) is None:
            return "a logged signal or metric is not in the signal buffer"
    if importlib.util.find_spec("numba") is None:
        return "numba is not installed (pip install numba)"
    return None


def describe(requested: str, why: str | None) -> str:
    """One line: the backend a run will get and, on fallback, why."""
    if requested != "compiled":
        return "interpreted"
    return "compiled" if why is None else f"interpreted ({why})"
