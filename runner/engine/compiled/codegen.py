"""Generate the source of a diagram's compiled step loop (numba) from its program.

The generated ``chunk`` function runs grid steps ``n .. n_end`` exactly as the interpreted
master does, both following the one description of a step (``runner/engine/step.py``): at
``t_n`` the outputs in visit order (a sampled block only when ``n % period == 0``, else held),
one finiteness check of ``values`` = [signals, states], one row of logged values into ``buf``,
the ``accept`` kernels, the sampled ``update`` kernels at their hits, then one step of the
explicit Runge-Kutta tableau (stage 0 reuses the outputs at ``t_n``; each later stage
evaluates the continuous outputs in visit order, then the derivatives).

Each phase is a loop over its *runs* (program.py): for each run the group's one call site,
over the rows of the run's visits (layout.py rebuilds each argument from a row), so the code
has one call site per group and phase, whatever the number of blocks: compile time and
machine code grow with the number of distinct groups, the rows with the number of blocks.
What the source contains is the program's *structure* (which kernels, on arguments of which
structure, in which phases); parameters, addresses, wiring, the schedule, ``t0``, ``h``, the
tableau ``A, B, C`` and the logged indices are data. The code is generated from the plan's own
objects (kernel functions, their import names and, for generated time functions, their
checked source), never from user text.

A call that needs Python (a status a kernel returned, a method a block has no kernel for, an
event) calls the service callback ``svc`` (service.py) in place, with the call's site and the
status; the callback returns 0 to go on, 1 when it failed (the loop returns FAILED; the master
raises what the callback kept), 2 when ``step_completed`` asks for an event. Blocks with events
(model-exchange FMUs): before a step, a time event due within it (``TE``, the blocks'
next event times) hands the whole step to Python (the interpreted master's event step); after
a step without one, the indicators at its end (into ``ZN``) are compared with those at its
start (``Z``): a sign change restores the states and hands the step to Python; otherwise
``step_completed`` may ask for a step event, which Python handles.

An algebraic loop (``plan.loops``, all its blocks continuous) is solved where its span of
visits is, in the outputs at t_n and in every stage: ``loop_start``, then its kernels and
``loop_step`` (``loop_newton.py``) until the loop is solved; ``loops[k]`` is its data (the
loop's runs, ``Program.loop_runs``, are constants of the code).

``chunk`` returns ``(n, rows, status, which, t)``: DONE (the last grid point was recorded),
MORE (``n_end`` reached), NONFINITE (at grid point ``n``, nothing of it recorded), RESUME
(a Python accept at visit ``which`` replaced arrays: the loop resumes after it), FAILED (the
service callback failed at time ``t``, during grid step ``n``), LOOPFAIL (algebraic loop
``which`` did not converge at time ``t``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fmuloop.runner.engine import step
from fmuloop.runner.engine.compiled import program as P
from fmuloop.runner.engine.compiled.layout import PERIOD, SLOT, import_name  # noqa: F401
from fmuloop.runner.engine.compiled.numba_internals import LOOP_DECORATOR
from fmuloop.runner.engine.compiled.phases import PHASES

DONE, NONFINITE, MORE, RESUME, FAILED, LOOPFAIL = 0, 1, 2, 3, 4, 5
#: at most this many runs over all phases: the loop is written out run by run
UNROLL_RUNS = 96
#: the code of a Python call (a method without a kernel); the service sites of the event
#: steps (EVENT_STEP, STEP_EVENT) are the phases' (phases.py)
PYTHON = -1

#: the generated loop function's name (numba names its library after it,
#: numba_internals.light_passes)
FUNCTION = "chunk"
_SIG = ("n, n_end, resume, t0, h, N, values, X, x0, K, DX, Z, ZN, TE, idx, buf, A, B, C, I, F, "
        "VIS, RUN, PH, loops, ext, svc")
#: the data arguments of ``chunk`` after ``N``, in order (loop.py passes them)
ARGUMENTS = tuple(_SIG.split(", ")[6:])


@dataclass
class LoopSource:
    """The generated module: ``text`` and the kernel functions it calls (for the cache key)."""

    text: str
    kernels: list = field(default_factory=list)
    #: slots whose arguments the loop decodes once, before it (their rows change only at a
    #: RESUME: the service returns 3 after Python replaced an accepting one's arrays)
    statics: set = field(default_factory=set)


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

    def __init__(self, prog: P.Program, unrolled: bool):
        self.prog, self.unrolled, self.resumable = prog, unrolled, False
        self.statics: dict = {}
        self.prologue: list[str] = []
        self.out = LoopSource("")
        self.names: dict = {}
        self.head = ['"""Generated by fmuloop: the compiled step loop of one program '
                     'structure."""', "import math", "", "import numpy as np",
                     "from numba import njit", "",
                     "from fmuloop.runner.engine.compiled.jit import (f64m, f64v, failed, "
                     "i64m, i64v, jitable, service, status_of)", ""]
        for cls, name in prog.classes.items():
            mod, qual = import_name(cls)
            self.head.append(f"from {mod} import {qual} as {name}")
        self.defs: list[str] = []
        if prog.loop_runs:
            self.head.append("from fmuloop.runner.engine.compiled.loop_newton import "
                             "loop_start, loop_step")
            self.defs += ["jitable(loop_start)", "jitable(loop_step)", ""]
        self.lines: list[str] = []
        self.depth = 0
        self.calls = 0

    def __call__(self, line: str) -> None:
        self.lines.append("    " * self.depth + line)

    def kernel(self, fn) -> str:
        """The module's name for kernel ``fn`` (imported, or pasted from its source)."""
        src = getattr(fn, "__fmuloop_source__", None)
        ident = ("src", src) if src is not None else id(fn)
        if ident in self.names:
            return self.names[ident]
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
        self.names[ident] = nm
        self.out.kernels.append(fn)
        return nm

    # ------------------------------------------------------------------ calls
    def static(self, slot: int) -> dict:
        """The argument expressions of ``slot`` decoded once, before the loop (its rows are
        constants of the code): {name: local variable}."""
        if slot not in self.statics:
            oi, of, _ = self.prog.rows[slot]
            g = self.prog.groups[self.prog.group_of[slot]]
            names = {"period": f"s{slot}_period"}
            self.prologue.append(f"s{slot}_period = I[{oi + PERIOD}]")
            for k, e in g.exprs.items():
                names[k] = f"s{slot}_{k}"
                e = e.replace("[oi + ", f"[{oi} + ").replace("[of + ", f"[{of} + ")
                self.prologue.append(f"{names[k]} = {e}")
            self.statics[slot] = names
            self.out.statics.add(slot)
        return self.statics[slot]

    def member_call(self, g: P.Group, method: int, t: str, on_step: str | None = None,
                    slot: int | None = None, resume: int | None = None) -> None:
        """The call of ``method`` for one member: the member whose rows are ``oi``/``of``, or
        (``slot``) a member decoded before the loop; its kernels (a status goes to the
        service callback), or the Python call. ``on_step``: the variable that
        ``step_completed`` sets when it asks for an event. ``resume``: the accept visit
        this is, after which the loop resumes when Python replaced the member's arrays."""
        call = g.calls[method]
        if slot is None:
            here, exprs = f"I[oi + {SLOT}] * 8 + {method}", g.exprs
        else:
            here, exprs = str(P.site(slot, method)), self.static(slot)
        fail = "return n, r, FAILED, -1, " + t
        again = f"return n, r, RESUME, {resume}, {t}"

        def serve(code: str, pad: str = "") -> None:
            self(f"{pad}sv = service(svc, {here}, {code}, {t})")
            if on_step is not None:
                self(f"{pad}if sv == 2:")
                self(f"{pad}    {on_step} = 1")
                self(f"{pad}elif sv != 0:")
            elif resume is not None:
                self(f"{pad}if sv == 3:")
                self(f"{pad}    {again}")
                self(f"{pad}elif sv != 0:")
            else:
                self(f"{pad}if sv != 0:")
            self(f"{pad}    {fail}")

        if call.python:
            serve(str(PYTHON))
            return
        args = ", ".join([exprs[v] for v in P.VIEWS[method]] + [exprs["p"], exprs["w"]])
        for fn in call.fns:
            st = f"st{self.calls}"            # a variable per call: its type is the kernel's
            self.calls += 1
            self(f"{st} = {self.kernel(fn)}({t}, {args})")
            if on_step is None:
                self(f"if failed({st}):")
                serve(f"status_of({st})", "    ")
            else:
                self(f"sc = status_of({st})")
                self("if sc == 1:")
                self(f"    {on_step} = 1")
                self("elif sc != 0:")
                serve("sc", "    ")

    def phase(self, name: str, t: str, method: int | None = None, hits: bool = False,
              on_step: str | None = None, hit_flag: str | None = None) -> None:
        """The calls of phase ``name`` at time ``t``: per run its group's call site over the
        rows of its visits. ``hits``: a sampled member is called only at its hits (and sets
        ``hit_flag`` when it is)."""
        method = P.PHASE_METHOD[name] if method is None else method
        runs = self.prog.runs[name]
        if not runs:
            return
        at = 0
        for k, a, b in [*self.prog.loop_runs.get(name, ()), (None, len(runs), len(runs))]:
            self._runs(name, at, a, t, method, hits, on_step, hit_flag)
            if k is None:
                break
            self(f"loop_start(loops[{k}])")      # algebraic loop k: Newton over its runs
            self("while True:")
            self.depth += 1
            self._runs(name, a, b, t, method, hits, on_step, hit_flag)
            self(f"ls = loop_step(values, loops[{k}])")
            self("if ls == 0:")
            self("    break")
            self("if ls == 2:")
            self(f"    return n, r, LOOPFAIL, {k}, {t}")
            self.depth -= 1
            at = b

    def _runs(self, name, a, b, *how) -> None:
        """Runs ``a:b`` of phase ``name``."""
        if a < b:
            sub = self.prog.runs[name][a:b]
            if self.unrolled:
                self._unrolled(name, sub, *how)
            else:
                self._dispatched(name, sub, *how, first=a, end=b)

    def _hit(self, period: str, hit_flag: str | None) -> None:
        self(f"if n % {period} == 0:")
        self.depth += 1
        if hit_flag:
            self(f"{hit_flag} = 1")

    def _unrolled(self, name, runs, t, method, hits, on_step, hit_flag) -> None:
        """Each run written out: a run of one member decoded before the loop, a longer one
        a loop over its rows."""
        base = self.prog.vis_base[name]
        accept = name == "accept" and self.resumable
        for gi, lo, hi in runs:
            g = self.prog.groups[gi]
            sampled = hits and g.sampled
            if hi - lo == 1:
                slot = self.prog.phases[name][lo]
                if accept:
                    self(f"if a <= {lo}:")
                    self.depth += 1
                if sampled:
                    self._hit(self.static(slot)["period"], hit_flag)
                self.member_call(g, method, t, on_step, slot=slot,
                                 resume=lo if accept else None)
                self.depth -= int(sampled) + int(accept)
                continue
            self(f"for vi in range({base + lo}, {base + hi}):")
            self.depth += 1
            if accept:
                self(f"if vi - {base} < a:")
                self("    continue")
            self._member(g, method, t, sampled, on_step, hit_flag)
            self.depth -= 1

    def _member(self, g, method, t, sampled, on_step, hit_flag) -> None:
        self("oi = VIS[vi, 0]")
        self("of = VIS[vi, 1]")
        if sampled:
            self(f"if n % I[oi + {PERIOD}] != 0:")
            self("    continue")
            if hit_flag:
                self(f"{hit_flag} = 1")
        self.member_call(g, method, t, on_step)

    def _dispatched(self, name, runs, t, method, hits, on_step, hit_flag, first=0,
                    end=None) -> None:
        """A loop over runs ``first:end`` of the phase (data): per run the call site of its
        group."""
        k = P.PHASES.index(name)
        groups = sorted({g for g, _, _ in runs})
        hi = f"PH[{k + 1}]" if end is None or end == len(self.prog.runs[name]) \
            else f"PH[{k}] + {end}"
        self(f"for ri in range(PH[{k}] + {first}, {hi}):")
        self.depth += 1
        self("gi = RUN[ri, 0]")
        for j, gi in enumerate(groups):
            g = self.prog.groups[gi]
            self(f"{'if' if j == 0 else 'elif'} gi == {gi}:")
            self.depth += 1
            self("for vi in range(RUN[ri, 1], RUN[ri, 2]):")
            self.depth += 1
            self._member(g, method, t, hits and g.sampled, on_step, hit_flag)
            self.depth -= 2
        self.depth -= 1


def generate(prog: P.Program, plan, unroll: int | None = None) -> LoopSource:
    """The loop of ``prog`` (see the module docstring): the phases of ``step.GRID_STEP`` in
    order, one emitter each (``phases.PHASES``). With at most ``unroll`` (``UNROLL_RUNS``) runs in
    all, each run is written out and a run of one member has its arguments decoded before the
    loop (as fast as a loop written for the diagram); with more, each phase is a loop over its
    runs (the schedule is data, the code independent of the number of blocks)."""
    limit = UNROLL_RUNS if unroll is None else unroll
    w = _Source(prog, sum(len(r) for r in prog.runs.values()) <= limit)
    w.resumable = w.unrolled and any(b - a == 1 for _, a, b in prog.runs["accept"])
    resumable = step.GRID_STEP.index(step.ACCEPT)
    w("# no reference counting in the loop (see numba_internals.py): the caller owns the")
    w("# arguments")
    w(LOOP_DECORATOR)
    w(f"def {FUNCTION}({_SIG}):")
    w.depth = 1
    w("nv, ni, nx, S, nz, ne = values.size, idx.size, X.size, B.size, Z.size, TE.size")
    w("bits = values.view(np.int64)")
    at = len(w.lines)                        # the decoded members go here (known at the end)
    w("r = 0")
    w("t = t0")
    w("while n <= n_end:")
    w.depth = 2
    w("t = t0 + n * h")
    if w.resumable:
        w("if resume < 0:")
        w.depth = 3
        for phase in step.GRID_STEP[:resumable]:
            PHASES[phase](w, plan)
        w("a = 0")
        w.depth = 2
        w("else:                                    # after a Python accept: the next one")
        w("    a = resume")
        w("    resume = -1")
        for phase in step.GRID_STEP[resumable:]:
            PHASES[phase](w, plan)
    else:
        for phase in step.GRID_STEP:
            PHASES[phase](w, plan)
    w("n += 1")
    w.depth = 1
    w("return n, r, MORE, -1, t")
    consts = [f"{k} = {v}" for k, v in (("DONE", DONE), ("NONFINITE", NONFINITE),
                                         ("MORE", MORE), ("RESUME", RESUME),
                                         ("FAILED", FAILED), ("LOOPFAIL", LOOPFAIL),
                                         ("EXPONENT", "0x7FF0000000000000"))]
    w.lines[at:at] = ["    " + line for line in w.prologue]
    w.out.text = "\n".join(w.head + [""] + consts + ["", ""] + w.defs + w.lines) + "\n"
    return w.out
