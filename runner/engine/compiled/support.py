"""Which backend a diagram gets: the compiled one needs every block to give its math as
kernels (blocks.base) and a fixed-step solver; otherwise the run is interpreted and one line
says which block or setting prevents compilation. Checked without importing numba."""
from __future__ import annotations

import importlib.util

import numpy as np

from fmuloop.blocks.base import KERNEL_METHODS, Block, kernel_functions, overrides
from fmuloop.runner.engine.compiled.codegen import import_name, value_offset
from fmuloop.runner.engine.solvers.registry import FIXED

BACKENDS = ("interpreted", "compiled")

_EVENT_METHODS = ("next_event_time", "step_completed")


def block_obstacle(name: str, blk: Block) -> str | None:
    """Why block ``name`` cannot run in compiled code, or None."""
    what = f"block {name!r} ({blk.type_name})"
    if blk.kernels is None:
        return f"{what} has no compiled kernel"
    if getattr(blk, "has_events", True) and (
            blk.n_event_indicators > 0 or any(overrides(blk, m) for m in _EVENT_METHODS)):
        return f"{what} handles events"
    for m in KERNEL_METHODS:
        fns = kernel_functions(blk, m)
        if overrides(blk, m) and not fns:
            return f"{what} has no compiled kernel for its {m}"
        for fn in fns:
            if getattr(fn, "__fmuloop_source__", None) is None and import_name(fn) is None:
                return f"{what}: kernel {getattr(fn, '__qualname__', fn)!r} is not a " \
                       "module-level function"
    return None


def plan_obstacle(plan, solver: str, views: list[np.ndarray] = ()) -> str | None:
    """Why ``plan`` with ``solver`` cannot run compiled (the first reason found), or None.
    ``views`` are the logged and metric views, which must lie in the plan's signal buffer."""
    if solver not in FIXED:
        return (f"simulation.solver {solver!r} is a variable-step scipy solver (compiled: "
                f"{', '.join(FIXED)})")
    for s in plan.slots:
        why = block_obstacle(s.name, s.blk)
        if why:
            return why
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
