"""Generate the source of one diagram's compiled step loop (numba) from its plan.

The generated ``chunk`` function runs grid steps ``n .. n_end`` exactly as the interpreted
master does, both following the one description of a step (``runner/engine/step.py``): at
``t_n`` the outputs in visit order (a sampled block only when
``n % period == 0``, else held), one finiteness check of ``values`` = [signals, states], one
row of logged values into ``buf``, the ``accept`` kernels, the sampled ``update`` kernels at
their hits, then one step of the explicit Runge-Kutta tableau (stage 0 reuses the outputs at
``t_n``; each later stage evaluates the continuous outputs in visit order, then the
derivatives).

The loop is one function, ``chunk``: every kernel is called from it directly, so numba builds,
optimises and emits the loop's machine code once (a call function per block, or a wrapper
around the loop, is one more library that numba optimises and emits again with everything it
calls, which doubled the compile of a large diagram). The view tuples of each (block, method) are carved out of the buffers
(``values``, ``DX``, and ``zeros`` for unconnected inputs) once, before the loop (views never
move); a block's ``(p, w)`` is taken from ``data`` at the call, where numba keeps it in
registers (a variable that lives across the loop's blocks is a stack slot that LLVM's SROA
pass must split, seconds on a diagram this size).

What the source contains is the diagram's *structure*: which kernels are called on which views
in which order. Everything else is data passed in: the blocks' parameter and work tuples,
``t0``, ``h``, the sample periods in steps, the tableau ``A, B, C`` (so euler and rk4 share one
compiled loop), the logged indices. The code is generated from the plan's own objects (kernel
functions, their import names and, for generated time functions, their checked source), never
from user text.

An algebraic loop (``plan.loops``, all its blocks continuous) is solved where its span of
visits is, in the outputs at t_n and in every stage: ``loop_start``, then its kernels and
``loop_step`` (``loop_newton.py``) until the loop is solved; ``loops[k]`` is its data.

``chunk`` returns ``(n, rows, status, which, t)``: DONE (the last grid point was recorded),
MORE (``n_end`` reached), NONFINITE (at grid point ``n``, nothing of it recorded), SERVICE
(accepting block ``which`` returned a status at ``n``: Python runs its method, then resumes
with ``resume = which + 1``), FAILED (call site ``which`` returned a status at time ``t``),
LOOPFAIL (algebraic loop ``which`` did not converge at time ``t``).
"""
from __future__ import annotations

import sys
from dataclasses import dataclass, field

import numpy as np

from fmuloop.blocks.kernels import KERNEL_VIEWS, kernel_functions
from fmuloop.runner.engine import step
from fmuloop.runner.engine.compiled.numba_internals import LOOP_DECORATOR

DONE, NONFINITE, MORE, SERVICE, FAILED, LOOPFAIL = 0, 1, 2, 3, 4, 5

#: the generated loop function's name (numba names its library after it,
#: numba_internals.light_passes)
FUNCTION = "chunk"
_SIG = ("n, n_end, resume, t0, h, N, data, values, DX, zeros, X, x0, K, idx, buf, periods, A, B, "
        "C, loops")


@dataclass
class Site:
    """One call of the generated loop: block ``slot`` (index into ``plan.slots``), ``method``,
    at the grid time (``stage`` None) or in a solver stage (0: the first, 1: a later one)."""

    slot: int
    method: str
    stage: int | None = None


@dataclass
class LoopSource:
    """The generated module: ``text``, the call ``sites`` (for FAILED), the accepting slots
    (for SERVICE), the kernel functions it calls (for the cache key) and the size of the zeros
    buffer it reads unconnected inputs from."""

    text: str
    sites: list[Site] = field(default_factory=list)
    accepting: list[int] = field(default_factory=list)
    kernels: list = field(default_factory=list)
    nzeros: int = 0


def import_name(fn) -> tuple[str, str] | None:
    """(module, name) under which ``fn`` can be imported, or None."""
    mod, name = getattr(fn, "__module__", None), getattr(fn, "__qualname__", "")
    if not mod or "." in name or "<" in name:
        return None
    m = sys.modules.get(mod)
    return (mod, name) if m is not None and getattr(m, name, None) is fn else None


def value_offset(base: np.ndarray, v: np.ndarray) -> int | None:
    """Element offset of the C-contiguous float64 view ``v`` (any shape) in the float64 buffer
    ``base``, or None when ``v`` is not such a view of it."""
    if v.dtype != np.float64 or not v.flags.c_contiguous:
        return None
    off, rem = divmod(v.__array_interface__["data"][0] - base.__array_interface__["data"][0],
                      8)
    if rem or off < 0 or off + v.size > base.size:
        return None
    return off


class _Source:
    """The generated module, written line by line."""

    def __init__(self, plan):
        self.plan = plan
        self.out = LoopSource("")
        self.names: dict[int, str] = {}
        self.head = ['"""Generated by fmuloop: the compiled step loop of one diagram '
                     'structure."""', "import math", "", "import numpy as np",
                     "from numba import njit", "",
                     "from fmuloop.runner.engine.compiled.jit import failed, jitable", ""]
        self.defs: list[str] = []
        if plan.loops:
            self.head[-1:] = ["from fmuloop.runner.engine.compiled.loop_newton import "
                              "loop_start, loop_step", ""]
            self.defs += ["jitable(loop_start)", "jitable(loop_step)", ""]
        self.lines: list[str] = []
        self.depth = 0
        self.view_names: dict[str, str] = {}            # "values[a:b], ..." -> its name
        self.arguments: dict[tuple[int, str], str] = {}  # (slot, method) -> kernel arguments
        self.prologue: list[str] = []                     # name = (views, ...) before the loop

    def __call__(self, line: str) -> None:
        self.lines.append("    " * self.depth + line)

    # ------------------------------------------------------------------ kernels and views
    def kernel(self, fn) -> str:
        """The module's name for kernel ``fn`` (imported, or pasted from its source)."""
        if id(fn) in self.names:
            return self.names[id(fn)]
        src = getattr(fn, "__fmuloop_source__", None)
        if src is not None:
            nm = f"g{len(self.names)}"
            first, rest = src.split("\n", 1)
            self.defs += [first.replace(f"def {fn.__name__}(", f"def {nm}(", 1) + "\n" + rest,
                          f"jitable({nm})", "", ""]
        else:
            mod, qual = import_name(fn)
            nm = f"f{len(self.names)}"
            self.head.append(f"from {mod} import {qual} as {nm}")
            self.defs.append(f"jitable({nm})")
        self.names[id(fn)] = nm
        self.out.kernels.append(fn)
        return nm

    def view(self, v: np.ndarray, is_input: bool) -> str:
        """The expression of view ``v`` carved out of values, DX or (inputs) zeros."""
        plan = self.plan
        for base, name in ((plan.values, "values"), (plan.DX, "DX")):
            off = value_offset(base, v)
            if off is not None:
                break
        else:
            if not (is_input and not np.any(v)):
                raise ValueError(f"a view of shape {v.shape} is not in the plan's buffers")
            name, off = "zeros", 0
            self.out.nzeros = max(self.out.nzeros, v.size)
        e = f"{name}[{off}:{off + v.size}]"
        return e if v.ndim == 1 else f"{e}.reshape({tuple(v.shape)})"

    def args(self, i: int, method: str) -> str:
        """The arguments after ``t`` of slot i's ``method`` kernels: its view tuples (named,
        carved out in the prologue) and its ``(p, w)``."""
        key = (i, method)
        if key not in self.arguments:
            s = self.plan.slots[i]
            names = []
            for a in KERNEL_VIEWS[method]:
                views = "".join(self.view(v, a == "u") + ", " for v in getattr(s, a))
                if views not in self.view_names:
                    self.view_names[views] = f"v{len(self.view_names)}"
                    self.prologue.append(f"{self.view_names[views]} = ({views})")
                names.append(self.view_names[views])
            self.arguments[key] = ", ".join([*names, f"data[{i}][0]", f"data[{i}][1]"])
        return self.arguments[key]

    def call(self, i: int, method: str, t: str, stage: int | None, ret: str = "") -> None:
        """Call slot i's method (a sampled block only at its hits); on a failing status return
        FAILED with its site, or ``ret``."""
        fns = kernel_functions(self.plan.slots[i].blk, method)
        if not fns:
            return
        sampled = self.plan.slots[i].sampled
        if sampled:
            self(f"if n % periods[{i}] == 0:")
            self.depth += 1
        site = len(self.out.sites)
        self.out.sites += [Site(i, method, stage)] * len(fns)
        args = self.args(i, method)
        for k, fn in enumerate(fns):
            self(f"if failed({self.kernel(fn)}({t}, {args})):")
            self(f"    return {ret or f'n, r, FAILED, {site + k}, {t}'}")
        if sampled:
            self.depth -= 1


def generate(plan) -> LoopSource:
    """The loop of ``plan`` (see the module docstring): the phases of ``step.GRID_STEP`` in
    order, one emitter each (``_PHASES``); the phases before ``accept`` run only when the loop
    is not resuming after an accepting block's Python method."""
    slots = plan.slots
    index = {id(s): i for i, s in enumerate(slots)}
    w = _Source(plan)
    w.out.accepting = [index[id(s)] for s in step.accepting_slots(
        plan, lambda blk: bool(kernel_functions(blk, "accept")))]
    phases = {step.OUTPUTS: lambda: _outputs(w, _visit_items(plan, index,
                                                             step.output_visits(plan))),
              step.CHECK: lambda: _check(w),
              step.RECORD: lambda: _record(w),
              step.ACCEPT: lambda: _accept(w),
              step.UPDATES: lambda: _updates(w, [index[id(s)] for s in step.sampled_slots(plan)]),
              step.SOLVE: lambda: _solve(w, _visit_items(plan, index, step.stage_visits(plan)),
                                         [index[id(s)] for s in step.derivative_slots(plan)])}
    resumable = step.GRID_STEP.index(step.ACCEPT)

    w("# no reference counting in the loop (see numba_internals.py): the caller owns the")
    w("# arguments")
    w(LOOP_DECORATOR)
    w(f"def {FUNCTION}({_SIG}):")
    w.depth = 1
    w("nv, ni, nx, S = values.size, idx.size, X.size, B.size")
    w("bits = values.view(np.int64)")
    at = len(w.lines)                        # the view tuples go here (known at the end)
    w("r = 0")
    w("st = 0")
    w("t = t0")
    w("while n <= n_end:")
    w.depth = 2
    w("t = t0 + n * h")
    w("if resume < 0:")
    w.depth = 3
    for phase in step.GRID_STEP[:resumable]:
        phases[phase]()
    w("a = 0")
    w.depth = 2
    w("else:                                    # resume after accepting block resume - 1")
    w("    a = resume")
    w("    resume = -1")
    for phase in step.GRID_STEP[resumable:]:
        phases[phase]()
    w("n += 1")
    w.depth = 1
    w("return n, r, MORE, -1, t")
    consts = [f"{k} = {v}" for k, v in (("DONE", DONE), ("NONFINITE", NONFINITE),
                                         ("MORE", MORE), ("SERVICE", SERVICE),
                                         ("FAILED", FAILED), ("LOOPFAIL", LOOPFAIL),
                                         ("EXPONENT", "0x7FF0000000000000"))]
    w.lines[at:at] = ["    " + line for line in w.prologue]
    w.out.text = "\n".join(w.head + [""] + consts + ["", ""] + w.defs + w.lines) + "\n"
    return w.out


# ------------------------------------------------------------------ the phases (step.py)
def _outputs(w: _Source, items: list) -> None:
    w("# the outputs at t_n in visit order (sampled blocks at their hits, else held)")
    _output_items(w, items, "t", None)


def _visit_items(plan, index: dict, selected) -> list:
    """The ``selected`` visits (a selector of ``step.py``) as slot indices in visit order,
    each algebraic loop's span as ``(k, [slot indices])``."""
    keep = {id(s) for s in selected}
    starts = {lp.start: (k, lp) for k, lp in enumerate(plan.loops)}
    visits = list(plan.visits or plan.slots)
    items, pos = [], 0
    while pos < len(visits):
        if pos in starts:
            k, lp = starts[pos]
            items.append((k, [index[id(s)] for s in visits[lp.start:lp.stop] if id(s) in keep]))
            pos = lp.stop
            continue
        if id(visits[pos]) in keep:
            items.append(index[id(visits[pos])])
        pos += 1
    return items


def _output_items(w: _Source, items: list, t: str, stage: int | None) -> None:
    """The output calls of ``items`` (``_visit_items``); loop k solved (``loop_newton.py``)."""
    for item in items:
        if isinstance(item, int):
            w.call(item, "output", t, stage)
            continue
        k, members = item
        w(f"loop_start(loops[{k}])")
        w("while True:")
        w.depth += 1
        for i in members:
            w.call(i, "output", t, stage)
        w(f"ls = loop_step(values, loops[{k}])")
        w("if ls == 0:")
        w("    break")
        w("if ls == 2:")
        w(f"    return n, r, LOOPFAIL, {k}, {t}")
        w.depth -= 1


def _check(w: _Source) -> None:
    w("# finite unless the exponent bits are all set (Inf, NaN): an integer reduction that")
    w("# LLVM vectorises (a floating-point sum is one long dependency chain)")
    w("bad = 0")
    w("for i in range(nv):")
    w("    bad |= (bits[i] & EXPONENT) == EXPONENT")
    w("if bad:")
    w("    return n, r, NONFINITE, -1, t")


def _record(w: _Source) -> None:
    w("buf[r, 0] = t")
    w("for i in range(ni):")
    w("    buf[r, i + 1] = values[idx[i]]")
    w("r += 1")
    w("if n == N:")
    w("    return n + 1, r, DONE, -1, t")


def _accept(w: _Source) -> None:
    for j, i in enumerate(w.out.accepting):
        w(f"if a <= {j}:")
        w.depth += 1
        w.call(i, "accept", "t", None, f"n, r, SERVICE, {j}, t")
        w.depth -= 1


def _updates(w: _Source, sampled: list[int]) -> None:
    for i in sampled:
        w.call(i, "update", "t", None)


def _solve(w: _Source, cont: list, derivs: list[int]) -> None:
    if w.plan.X.size:
        _solver_step(w, cont, derivs)


def _solver_step(w: _Source, cont: list, derivs: list[int]) -> None:
    """One step of the explicit RK tableau (A, B, C) in place on X, as ExplicitRK does it:
    stage 0 reuses the outputs at t, stage s evaluates the continuous outputs at
    t + C[s] h on X = x0 + h sum_j A[s, j] K[j]."""
    w("for i in range(nx):")
    w("    x0[i] = X[i]")
    for i in derivs:
        w.call(i, "derivative", "t", 0)
    w("for i in range(nx):")
    w("    K[0, i] = DX[i]")
    w("for s in range(1, S):")
    w.depth += 1
    w("ts = t + C[s] * h")
    _combine(w, "A[s, j] * h", "s", skip_zero=True)
    _output_items(w, cont, "ts", 1)
    for i in derivs:
        w.call(i, "derivative", "ts", 1)
    w("for i in range(nx):")
    w("    K[s, i] = DX[i]")
    w.depth -= 1
    _combine(w, "B[j] * h", "S")


def _combine(w: _Source, coef: str, stages: str, skip_zero: bool = False) -> None:
    """X = (sum_j K[j] * coef_j) + x0 over j < ``stages``, the sum in stage order, as
    whole-row passes over contiguous rows (which LLVM vectorises; per element with a loop
    over the stages inside it does not)."""
    w("for i in range(nx):")
    w("    X[i] = 0.0")
    w("for j in range(%s):" % stages)
    w(f"    c = {coef}")
    if skip_zero:
        w("    if c == 0.0:")
        w("        continue")
    w("    Kj = K[j]")
    w("    for i in range(nx):")
    w("        X[i] += Kj[i] * c")
    w("for i in range(nx):")
    w("    X[i] += x0[i]")