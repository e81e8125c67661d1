"""The compile step: a diagram turned into a checked, runnable plan.

:func:`compile_diagram` constructs the blocks, resolves the wires into a ``Plan``, resolves the
``log:`` columns, the metrics, the tables and the plots against it, and builds the ``Master``.
Everything a run refuses before it simulates is refused here, so ``fmuloop validate``,
``graph``, ``run``, ``sweep`` (and ``tune``) all go through it::

    with compile_diagram(d) as c:        # the blocks are stopped on every exit path
        c.start()                        # start the blocks (FMUs instantiated, histories ...)
        c.master.on_record = ...
        c.master.run()

:func:`check_diagram` is what ``validate`` runs: compile, start, stop. A run that draws no plots
(``--no-plots``, no output folder) does not check ``plots:``. Refusals do not depend on the
simulated time span beyond the ``simulation`` section itself (a metric or plot window
past ``stop_time`` is clipped with a note), so ``--set simulation.stop_time=...`` never turns
a valid diagram into an invalid one.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fmuloop.blocks.base import Block
from fmuloop.errors import BlockError, DiagramError, FMUError, FmuloopError
from fmuloop.runner.app.backends import make_master
from fmuloop.runner.app.construct import make_block
from fmuloop.runner.app.locate import WarningsAtLines, plan_error
from fmuloop.runner.engine.graph import Plan, Wire, build_plan, check_sample_periods
from fmuloop.runner.engine.master import Master, stop_blocks
from fmuloop.runner.engine.memory import (budget_mb, budget_text, mb, memory_ceiling,
                                          plan_estimate)
from fmuloop.runner.engine.places import PlanError
from fmuloop.runner.frontend.diagram import Diagram
from fmuloop.runner.frontend.ports import PortRef, parse_connection, parse_ref
from fmuloop.runner.results.metric_tables import check_tables
from fmuloop.runner.results.metrics import MetricSpec, window_notes, window_pair
from fmuloop.runner.results.plots import check_plots

__all__ = ["Compiled", "build", "check_diagram", "compile_diagram", "parse_wires",
           "resolve_ref"]


@dataclass
class Compiled:
    """A checked, runnable diagram: its blocks, wires, plan and master, the logged columns
    (names and one-element views into the signal buffer), the metric specs, the checked plot
    specs, and notes for the user (clipped windows). ``stop()`` stops the blocks (once)."""

    diagram: Diagram
    blocks: dict[str, Block]
    wires: list[Wire]
    plan: Plan
    master: Master
    columns: list[str]
    views: list[np.ndarray]
    metric_specs: list[MetricSpec]
    plots: list[dict]
    notes: list[str] = field(default_factory=list)
    stopped: bool = False

    def start(self) -> None:
        """Start every block (initial states into the plan) within the memory budget; a
        failure names the block."""
        sim, lm = self.diagram.spec.simulation, self.diagram.lines
        try:
            with memory_ceiling(budget_mb(sim.max_memory_mb) * 1e6):
                self.master.start()
        except BlockError as err:
            if not isinstance(err.__cause__, MemoryError):
                raise
            raise lm.error(("blocks", err.block), f"starting it needs more memory than "
                           f"{budget_text(sim.max_memory_mb)} allows "
                           f"({str(err.__cause__) or 'an allocation failed'})",
                           f"block {err.block!r}") from err
        except FMUError as err:         # instantiate, setup, start values: at the block's line
            path = ("blocks", err.fmu)
            if err.fmu in self.diagram.spec.blocks and lm.line(path):
                err.args = (f"{lm.file_of(path)}:{lm.line(path)}: {err}",)
            raise

    def stop(self) -> None:
        """Stop every block (FMU instances freed); later calls do nothing. Raises the first
        error a block's ``stop`` raised, after stopping all."""
        if not self.stopped:
            self.stopped = True
            stop_blocks(self.blocks.values())

    def __enter__(self) -> "Compiled":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            self.stop()
        except Exception:
            if exc_type is None:        # report a failed stop only when nothing else failed
                raise


# ------------------------------------------------------------------ blocks and plan
def parse_wires(d: Diagram) -> list[Wire]:
    wires = []
    for i, text in enumerate(d.spec.connections):
        path = ("connections", i)
        try:
            src, dst = parse_connection(text)
        except ValueError as err:
            raise d.lines.error(path, str(err)) from err
        wires.append(Wire(src, dst, text, path))
    return wires


def _build(d: Diagram) -> tuple[dict[str, Block], list[Wire], Plan]:
    blocks: dict[str, Block] = {}
    sim, lm = d.spec.simulation, d.lines
    budget = budget_mb(sim.max_memory_mb) * 1e6
    try:
        with memory_ceiling(budget):             # all blocks together within the budget
            for name in d.spec.blocks:
                try:
                    blocks[name] = make_block(d, name)
                except MemoryError as err:
                    raise lm.error(("blocks", name), "its parameters need more memory than "
                                   f"{budget_text(sim.max_memory_mb)} allows "
                                   f"({str(err) or 'an allocation failed'})",
                                   f"block {name!r}") from err
        wires = parse_wires(d)
        need, top = plan_estimate(blocks)
        if need > budget:
            raise DiagramError(f"the signals and states need about {mb(need)}, more than "
                               f"{budget_text(sim.max_memory_mb)} allows; largest: "
                               + ", ".join(f"{what} {mb(b)}" for b, what in top
                                           if b >= 0.01 * need), d.file)
        try:
            with WarningsAtLines(lm):
                plan = build_plan(blocks, wires, _tears(d))
                check_sample_periods(plan, sim.step)
        except PlanError as err:
            raise plan_error(lm, d.file, err) from err
    except BaseException:
        _stop_quietly(blocks)
        raise
    return blocks, wires, plan


def _tears(d: Diagram) -> list[tuple[PortRef, tuple]]:
    """The tear variables ``simulation.algebraic_loops.tear`` names, with their paths."""
    out = []
    for i, text in enumerate(d.spec.simulation.algebraic_loops.tear):
        path = ("simulation", "algebraic_loops", "tear", i)
        try:
            ref = parse_ref(text)
        except ValueError as err:
            raise d.lines.error(path, str(err)) from err
        if not ref.whole:
            raise d.lines.error(path, f"tear variable {text!r}: name a whole output port "
                                      "(block.port), not a slice")
        if ref.block not in d.spec.blocks:
            raise d.lines.error(path, f"tear variable {text!r}: unknown block {ref.block!r}")
        out.append((ref, path))
    return out


def build(d: Diagram) -> tuple[dict[str, Block], Plan]:
    """Construct all blocks and compile the plan (no log, metrics or plots: see
    ``compile_diagram``). On failure the blocks already constructed are stopped; on success
    stopping them is the caller's job."""
    blocks, _, plan = _build(d)
    return blocks, plan


def _stop_quietly(blocks: dict[str, Block]) -> None:
    try:
        stop_blocks(blocks.values())
    except Exception:       # the error being raised is the one to report
        pass


def resolve_ref(d: Diagram, plan: Plan, text: str, path: tuple) -> PortRef:
    """Parse a signal reference and check it names an existing port (slice)."""
    try:
        ref = parse_ref(text)
        if ref.block not in d.spec.blocks:
            raise ValueError(f"unknown block {ref.block!r}")
        plan.signal_view(ref)
    except ValueError as err:
        raise d.lines.error(path, f"{text!r}: {err}") from err
    return ref


# ------------------------------------------------------------------ what is recorded
def _log_columns(d: Diagram, plan: Plan) -> tuple[list[str], list[np.ndarray]]:
    """The ``log:`` entries as column names and one-element views (each column once)."""
    cols, views, seen = [], [], set()
    for i, text in enumerate(d.spec.log):
        ref = resolve_ref(d, plan, text, ("log", i))
        view = plan.signal_view(ref)
        for k, c in enumerate(plan.signal_columns(ref)):
            if c not in seen:
                seen.add(c)
                cols.append(c)
                views.append(view[k:k + 1])
    return cols, views


def _metric_specs(d: Diagram, plan: Plan, notes: list[str]) -> list[MetricSpec]:
    sim, lm = d.spec.simulation, d.lines
    specs = []
    for name, m in d.spec.metrics.items():
        path, where = ("metrics", name), f"metric {name!r}"
        sig = plan.signal_view(resolve_ref(d, plan, m.signal, path + ("signal",)))
        ref = None
        if m.reference is not None:
            ref = plan.signal_view(resolve_ref(d, plan, m.reference, path + ("reference",)))
            if ref.size != sig.size:
                raise lm.error(path + ("reference",), f"reference {m.reference!r} has "
                               f"{ref.size} elements, signal {m.signal!r} has {sig.size}", where)
        window = None
        if m.window is not None:
            try:
                window = window_pair(m.window)
            except DiagramError as err:
                raise lm.error(path + ("window",), err.msg, where) from err
            notes += window_notes(window, sim.start_time, sim.stop_time, where)
        specs.append(MetricSpec(name=name, kind=m.kind, window=window, scale=m.scale,
                                signal=sig, reference=ref, signal_name=m.signal,
                                reference_name=m.reference or ""))
    return specs


def _tables(d: Diagram) -> None:
    try:
        check_tables([t.model_dump() for t in d.spec.tables], list(d.spec.metrics))
    except DiagramError as err:
        m = re.match(r"tables\[([0-9]+)\]", err.where or "")
        raise d.lines.error(("tables", int(m.group(1)) if m else 0), err.msg, err.where) from err


def checked_plots(d: Diagram, columns: list[str], notes: list[str]) -> list[dict]:
    """``d``'s ``plots:`` entries checked against the logged ``columns`` (notes of clipped
    windows appended to ``notes``)."""
    plots = [p.model_dump(exclude_none=True) for p in d.spec.plots]
    sim, lm = d.spec.simulation, d.lines

    def error(path: tuple, msg: str, where: str) -> DiagramError:
        return lm.error(("plots",) + path, msg, where)
    check_plots(plots, columns, error=error)
    for i, fig in enumerate(plots):
        for j, panel in enumerate(fig["panels"]):
            if "window" in panel:
                notes += window_notes(window_pair(panel["window"]), sim.start_time,
                                      sim.stop_time, f"plot {fig['file']!r} panel {j}")
    return plots


# ------------------------------------------------------------------ the compile step
def compile_diagram(d: Diagram, plots: bool = True, profile: bool = False) -> Compiled:
    """Turn ``d`` into a checked, runnable ``Compiled`` (see the module docstring); use it as
    a context manager, or call its ``stop()``. On failure nothing is left running.
    ``plots=False`` (a run that draws none) leaves ``plots:`` unchecked and ``c.plots`` empty,
    so a run may log less than its plots would need. The master is the one
    ``simulation.backend`` asks for (``backends.make_master``; ``profile``: the profiling
    one)."""
    blocks, wires, plan = _build(d)
    try:
        # checks that need the whole plan (e.g. coupled parameters) go here
        notes: list[str] = []
        columns, views = _log_columns(d, plan)
        specs = _metric_specs(d, plan, notes)
        _tables(d)
        plots = checked_plots(d, columns, notes) if plots else []
        sim = d.spec.simulation
        read = [*views, *(v for m in specs for v in (m.signal, m.reference) if v is not None)]
        try:
            master, more = make_master(plan, sim, read, profile)
            notes += more
        except FmuloopError as err:
            raise DiagramError(str(err), d.file) from err
    except BaseException:
        _stop_quietly(blocks)
        raise
    return Compiled(d, blocks, wires, plan, master, columns, views, specs, plots, notes)


def check_diagram(d: Diagram, plots: bool = True) -> Compiled:
    """What ``fmuloop validate`` does: compile ``d``, start its blocks and run the passes at
    t0 that initialize them (FMUs leave initialization mode), then stop them. Returns the
    (stopped) ``Compiled`` for its summary; raises whatever a run (drawing its plots, unless
    ``plots=False``) would refuse before its first step."""
    with compile_diagram(d, plots) as c:
        c.start()
        c.master.initialize_only()
    return c


def _order(plan: Plan) -> str:
    """The visits in order, an algebraic loop's span as ``[loop 1: a -> b]``."""
    names, starts, i = [], {lp.start: lp for lp in plan.loops}, 0
    while i < len(plan.visits):
        lp = starts.get(i)
        if lp is None:
            names.append(plan.visits[i].name)
            i += 1
            continue
        names.append(f"[loop {lp.index}: "
                     + " -> ".join(s.name for s in plan.visits[lp.start:lp.stop]) + "]")
        i = lp.stop
    return " -> ".join(names)


def describe(c: Compiled) -> dict[str, Any]:
    """Sizes for ``validate``'s summary line."""
    return {"blocks": len(c.blocks), "connections": len(c.wires),
            "states": c.plan.X.size, "signals": c.plan.sig.size,
            "order": _order(c.plan),
            "loops": [lp.describe() for lp in c.plan.loops]}
