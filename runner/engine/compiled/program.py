"""What the compiled loop of a plan runs, split into structure and data.

``build(plan, events)`` sorts the blocks into *groups*: blocks whose calls have the same
kernels and arguments of the same structure (layout.py), whatever their numbers, addresses and
wiring. The generated code (codegen.py) has one call site per group and phase and depends only
on the groups (``Program.structure``); everything else is data of the loop:

* ``I``, ``F``: one row per block (layout.py: slot, period, views, parameters, work);
* the *phases* (the visits of ``step.py``'s selectors: outputs at a grid point, the outputs
  and the derivatives of a solver stage, accept, updates, and for blocks with events their
  indicators and ``step_completed``) as *runs*: consecutive visits of one group, ``RUN`` rows
  ``(group, first, end)`` over ``VIS`` rows ``(int row, float row)``; ``PH[k]:PH[k + 1]`` are
  the runs of phase k.

A method a block has no kernel for but runs in Python (it overrides the method, or the block
has no kernels at all) is a *Python call*: the loop calls the service callback (service.py),
which runs the block's method on its views. ``site(slot, method)`` names a call for the
callback.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fmuloop.blocks.base import has_method, kernel_functions, overrides
from fmuloop.runner.engine import step
from fmuloop.runner.engine.compiled.layout import PERIOD, SLOT, Row, encode, import_name

#: the methods a call site calls (their ids name a site: ``site``)
METHODS = ("output", "derivative", "update", "accept", "indicators", "indicators_new",
           "step_completed")
OUTPUT, DERIVATIVE, UPDATE, ACCEPT, INDICATORS, INDICATORS_NEW, STEP_COMPLETED = range(7)
#: the block method each runs (both indicator calls run ``event_indicators``, into Z or ZN)
BLOCK_METHOD = ("output", "derivative", "update", "accept", "event_indicators",
                "event_indicators", "step_completed")
#: the views a kernel of each method takes after ``t`` (row names, layout.py)
VIEWS = {OUTPUT: ("x", "u", "y"), DERIVATIVE: ("x", "u", "dx"), UPDATE: ("x", "u"),
         ACCEPT: ("x", "u"), INDICATORS: ("x", "u", "z"), INDICATORS_NEW: ("x", "u", "zn"),
         STEP_COMPLETED: ("x", "u")}

#: the phases, in the order of their runs in ``PH``, and the method each calls
PHASES = ("grid", "stage", "derivatives", "accept", "updates", "indicators", "completed")
PHASE_METHOD = {"grid": OUTPUT, "stage": OUTPUT, "derivatives": DERIVATIVE, "accept": ACCEPT,
                "updates": UPDATE, "indicators": INDICATORS, "completed": STEP_COMPLETED}
#: methods a kernel entry exists for (blocks.kernels.Kernels), by method id
_KERNEL_ENTRY = {OUTPUT: "output", DERIVATIVE: "derivative", UPDATE: "update", ACCEPT: "accept",
                 INDICATORS: "event_indicators", INDICATORS_NEW: "event_indicators",
                 STEP_COMPLETED: "step_completed"}


def site(slot: int, method: int) -> int:
    """The number the loop hands the service callback for a call of ``method`` of ``slot``."""
    return slot * 8 + method


def split_site(s: int) -> tuple[int, int]:
    return divmod(s, 8)


@dataclass
class Call:
    """How a group calls one method: its kernel functions, or (``fns`` empty) the block's
    Python method through the service callback."""

    fns: tuple

    @property
    def python(self) -> bool:
        return not self.fns


@dataclass
class Group:
    """Blocks sharing one call site per phase: the calls by method id, the expressions of the
    arguments over a row (layout.py), whether they are sampled, and the members' slots."""

    index: int
    key: tuple
    sampled: bool
    calls: dict
    exprs: dict
    members: list = field(default_factory=list)


@dataclass
class Program:
    groups: list
    classes: dict                   # NamedTuple class -> its name in the generated module
    phases: dict                    # phase -> [slot indices in visit order]
    runs: dict                      # phase -> [(group, first visit, end visit)]
    rows: dict                      # slot -> (int row offset, float row offset, Row)
    keys: dict                      # slot -> key (a refreshed row must keep it)
    ext: list
    event_slots: list               # slot indices of the blocks with events (TE order)
    zero_cross: list                # slot indices with event indicators (Z order)
    group_of: dict = field(default_factory=dict)     # slot -> group index
    tables: dict = field(default_factory=dict)
    vis_base: dict = field(default_factory=dict)     # phase -> its first row in VIS
    #: phase -> [(loop k, first run, end run)]: the runs each algebraic loop solves over
    loop_runs: dict = field(default_factory=dict)

    @property
    def structure(self) -> tuple:
        """What the generated code depends on (for tests and messages)."""
        return tuple((g.key, g.sampled) for g in self.groups), tuple(
            sorted(self.loop_runs.items()))


def _kernel_identity(fn):
    src = getattr(fn, "__fmuloop_source__", None)
    return ("src", src) if src is not None else ("fn", id(fn))


def compilable(fn) -> bool:
    """Whether the generated loop can call kernel ``fn`` (imported, or pasted from its
    source); a kernel it cannot is run in Python from the loop."""
    return getattr(fn, "__fmuloop_source__", None) is not None or import_name(fn) is not None


def calls_of(blk, methods) -> dict:
    """{method id: Call} for the methods a block needs: its kernels; else a Python call where
    the interpreted master would run a method that does something (the class overrides it, or
    the base method runs kernels the class inherited but does not own); else nothing."""
    out = {}
    inherited = blk.kernels is not None and not getattr(type(blk), "_kernels_own", True)
    for m in methods:
        fns = kernel_functions(blk, _KERNEL_ENTRY[m])
        if fns and all(compilable(f) for f in fns):
            out[m] = Call(tuple(fns))
        elif fns or overrides(blk, BLOCK_METHOD[m]) or (inherited and m in _RUNS_KERNELS):
            out[m] = Call(())
    return out


#: the methods whose base implementation runs the block's kernels
_RUNS_KERNELS = (OUTPUT, DERIVATIVE, UPDATE, ACCEPT, INDICATORS, INDICATORS_NEW, STEP_COMPLETED)


def python_names(prog: "Program", plan) -> list[str]:
    """``name (type)`` of the blocks of ``prog`` with a method run in Python."""
    return [f"{plan.slots[i].name!r} ({plan.slots[i].blk.type_name})"
            for g in prog.groups if any(c.python for c in g.calls.values())
            for i in g.members]


def python_slots(plan) -> list:
    """The slots with a method the compiled loop calls in Python (``build`` makes the same
    choice)."""
    prog = build_calls(plan)
    return [s for i, s in enumerate(plan.slots)
            if any(c.python for c in prog.get(i, {}).values())]


def build_calls(plan) -> dict:
    """{slot index: {method id: Call}} of every slot (what ``build`` calls)."""
    return {i: calls_of(plan.slots[i].blk, sorted(ms)) for i, ms in _wanted(plan)[0].items()}


def event_slots(plan) -> list:
    """The blocks with events, as the interpreted master finds them (``Master._events``)."""
    from fmuloop.runner.engine.master import _base_next_event, _base_step_completed
    return [s for s in plan.slots if getattr(s.blk, "has_events", True) and (
        s.blk.n_event_indicators > 0
        or type(s.blk).next_event_time is not _base_next_event
        or type(s.blk).step_completed is not _base_step_completed)]


def _accepts(blk) -> bool:
    return has_method(blk, "accept")


def _wanted(plan):
    """(methods wanted per slot, the phases' visits, slot index, event slots, zero-cross
    slot ids)."""
    index = {id(s): i for i, s in enumerate(plan.slots)}
    events = event_slots(plan)
    ev_ids = {id(s) for s in events}
    zc_ids = {id(s) for s in events if s.z is not None}
    phases = {
        "grid": [index[id(s)] for s in step.output_visits(plan)],
        "stage": [index[id(s)] for s in step.stage_visits(plan)],
        "derivatives": [index[id(s)] for s in step.derivative_slots(plan)],
        "accept": [index[id(s)] for s in step.accepting_slots(plan, _accepts)],
        "updates": [index[id(s)] for s in step.sampled_slots(plan)],
        "indicators": [index[id(s)] for s in plan.slots if id(s) in zc_ids],
        "completed": [index[id(s)] for s in plan.slots if id(s) in ev_ids
                      and has_method(s.blk, "step_completed")
                      and getattr(s.blk, "step_events", True)],
    }
    wanted: dict[int, set] = {}
    for ph, slots in phases.items():
        for i in slots:
            wanted.setdefault(i, set()).add(PHASE_METHOD[ph])
            if ph == "indicators":
                wanted[i].add(INDICATORS_NEW)
    return wanted, phases, index, events, zc_ids


def build(plan, zn: dict | None = None) -> Program:
    """The program of ``plan`` (see the module docstring); ``zn`` maps a slot with event
    indicators to its view of the scratch indicators ZN."""
    wanted, phases, index, events, zc_ids = _wanted(plan)
    groups: list[Group] = []
    by_key: dict = {}
    classes: dict = {}
    rows, keys, ext = {}, {}, []
    slot_group = {}
    for i, s in enumerate(plan.slots):
        calls = calls_of(s.blk, sorted(wanted.get(i, ())))
        row, key, exprs = encode_slot(i, s, calls, classes, zn, len(ext))
        ext += row.opaque
        gkey = (tuple((m, tuple(_kernel_identity(f) for f in c.fns)) for m, c in
                      sorted(calls.items())), s.sampled, key)
        if row.opaque:                       # its own call site: ext[k] names its values
            gkey += (("own", i),)
        g = by_key.get(gkey)
        if g is None:
            g = by_key[gkey] = Group(len(groups), gkey, s.sampled, calls, exprs)
            groups.append(g)
        g.members.append(i)
        slot_group[i] = g.index
        rows[i], keys[i] = row, key
    runs, loop_runs = {}, {}
    for ph, slots in phases.items():
        spans = _loop_spans(plan, ph)
        cuts = {p for _, a, b in spans for p in (a, b)}
        rs = []
        for pos, i in enumerate(slots):
            g = slot_group[i]
            if PHASE_METHOD[ph] not in groups[g].calls:
                continue
            if rs and rs[-1][0] == g and rs[-1][2] == pos and pos not in cuts:
                rs[-1][2] = pos + 1
            else:
                rs.append([g, pos, pos + 1])
        runs[ph] = [tuple(r) for r in rs]
        if spans:
            loop_runs[ph] = [(k, sum(r[1] < a for r in rs), sum(r[1] < b for r in rs))
                             for k, a, b in spans]
    prog = Program(groups, classes, phases, runs, {}, keys, ext,
                   [index[id(s)] for s in events], [index[id(s)] for s in plan.slots
                                                    if id(s) in zc_ids], slot_group,
                   loop_runs=loop_runs)
    _tables(prog, rows)
    return prog


def _loop_spans(plan, phase: str) -> list:
    """[(k, first, end)]: algebraic loop k's visits as positions in ``phase``'s visits (the
    outputs at a grid point and in a stage; a loop's blocks are all continuous)."""
    if phase not in ("grid", "stage") or not plan.loops:
        return []
    visits = list(range(len(step.output_visits(plan))))
    if phase == "stage":
        visits = [v for v, s in enumerate(step.output_visits(plan)) if not s.sampled]
    return [(k, sum(v < lp.start for v in visits), sum(v < lp.stop for v in visits))
            for k, lp in enumerate(plan.loops)]


def encode_slot(i: int, s, calls: dict, classes: dict, zn, ext_base: int):
    """(row, key, expressions) of slot ``i`` (layout.py): the views, parameters and work its
    kernels take; a block without kernel calls has the leading columns only."""
    row = Row(ext_base=ext_base)
    row.int_col(i)
    row.int_col(max(1, s.period_steps) if s.sampled else 1)
    exprs, keys = {}, []
    if any(c.fns for c in calls.values()):
        values = {"x": s.x, "u": s.u, "y": s.y, "dx": s.dx}
        if getattr(s.blk, "kernel_flat_views", False):
            values = {k: tuple(a.reshape(-1) for a in v) for k, v in values.items()}
        if s.z is not None:
            values["z"] = s.z
            values["zn"] = (zn or {}).get(id(s), s.z)
        p, w = s.blk.kernel_args()
        values["p"], values["w"] = p, w
        for name, v in values.items():
            k, e = encode(v, row, classes)
            keys.append((name, k))
            exprs[name] = e
    return row, tuple(keys), exprs


def _tables(prog: Program, rows: dict) -> None:
    """Lay the rows out group by group (members in order) and the phases' runs and visits."""
    ints, floats = [], []
    at = {}
    for g in prog.groups:
        for i in g.members:
            r = rows[i]
            at[i] = (len(ints), len(floats), r)
            ints += r.ints
            floats += r.floats
    prog.rows = at
    vis, run, ph = [], [], [0]
    for name in PHASES:
        slots = [i for i in prog.phases[name]]
        base = prog.vis_base[name] = len(vis)
        for i in slots:
            vis.append(at[i][:2])
        for g, a, b in prog.runs[name]:
            run.append((g, base + a, base + b))
        ph.append(len(run))
    prog.tables = {
        "I": np.array(ints or [0], dtype=np.int64),
        "F": np.array(floats or [0.0], dtype=np.float64),
        "VIS": np.array(vis or [(0, 0)], dtype=np.int64).reshape(-1, 2),
        "RUN": np.array(run or [(0, 0, 0)], dtype=np.int64).reshape(-1, 3),
        "PH": np.array(ph, dtype=np.int64),
    }
    prog.keep = [a for r in rows.values() for a in r.keep]


def refresh(prog: Program, plan, i: int, zn=None) -> bool:
    """Write slot ``i``'s current views, parameters and work into its rows (after Python ran
    one of its methods: an array it replaced gets its new address); True if they changed.
    The structure must not change (a different type or rank would need other machine
    code)."""
    s = plan.slots[i]
    oi, of, old = prog.rows[i]
    g = prog.groups[prog.group_of[i]]
    row, key, _ = encode_slot(i, s, g.calls, {}, zn, old.ext_base)
    if key != prog.keys[i] or len(row.ints) != len(old.ints):
        from fmuloop.errors import SolverError
        raise SolverError(f"block {s.name!r} changed the types of its kernel arguments during "
                          "the run (the compiled loop was built for the others)")
    changed = row.ints != old.ints or row.floats != old.floats
    if changed:
        prog.tables["I"][oi:oi + len(row.ints)] = row.ints
        prog.tables["F"][of:of + len(row.floats)] = row.floats
        prog.keep += row.keep
    prog.rows[i] = (oi, of, row)
    return changed


__all__ = ["PERIOD", "SLOT", "METHODS", "PHASES", "Program", "Group", "build", "refresh",
           "site", "split_site", "event_slots"]
