"""The algebraic loops in the master's passes: each loop's span of visits becomes one call.

A pass (the outputs at a grid point, or the continuous outputs of a solver stage) keeps some of
the plan's visits in order. Where the kept visits include members of an algebraic loop (its span
``visits[start:stop]``, ``loops.py``), the pass calls one ``LoopSolver`` instead, which
evaluates those member visits until the loop is solved (``loop_solver.py``). Passes that keep
the same members share one solver, so each starts from the solution of the previous
evaluation point. A plan without loops gets exactly the calls it had before.
"""
from __future__ import annotations

from typing import Callable

from fmuloop.runner.engine.loop_solver import LoopSolver, LoopStats, exact_jacobian


class LoopSolvers:
    """The solvers of ``plan``'s loops with the settings ``tolerance``, ``max_iterations``."""

    def __init__(self, plan, tolerance: float = 1e-10, max_iterations: int = 50):
        self.plan = plan
        self.tolerance, self.max_iterations = float(tolerance), int(max_iterations)
        self.stats = {lp.index: LoopStats() for lp in plan.loops}
        self._exact: dict[int, bool] = {}
        self._solvers: dict[tuple, LoopSolver] = {}
        self._starts = {lp.start: lp for lp in plan.loops}

    def spans(self, visits, calls: dict, compile_calls: Callable):
        """``(first, stop, solver)`` over ``visits`` (every visit kept): a visit on its own
        (``solver`` None, ``stop = first + 1``) or a loop's span with its solver."""
        i = 0
        while i < len(visits):
            lp = self._starts.get(i)
            if lp is None:
                yield i, i + 1, None
                i += 1
                continue
            yield lp.start, lp.stop, self._solver(lp, visits[lp.start:lp.stop], calls,
                                                  compile_calls)
            i = lp.stop

    def output_calls(self, visits, calls: dict, keep: Callable, compile_calls: Callable
                     ) -> tuple:
        """The calls of a pass over the ``visits`` that ``keep(slot)`` selects (``calls``:
        each visit's output calls by ``id``), a loop's kept visits as one solver call.
        ``compile_calls`` turns a call list into one function of ``t``."""
        if not self._starts:
            return tuple(c for s in visits if keep(s) for c in calls[id(s)])
        out, i = [], 0
        while i < len(visits):
            lp = self._starts.get(i)
            if lp is None:
                if keep(visits[i]):
                    out += calls[id(visits[i])]
                i += 1
                continue
            members = [s for s in visits[lp.start:lp.stop] if keep(s)]
            if members:
                out.append((self._solver(lp, members, calls, compile_calls),))
            i = lp.stop
        return tuple(out)

    def _solver(self, lp, members, calls: dict, compile_calls: Callable) -> LoopSolver:
        key = (lp.index, tuple(id(s) for s in members))
        solver = self._solvers.get(key)
        if solver is None:
            evaluated = {s.name for s in members}
            active = [t for t in lp.tears if t.block in evaluated]
            blocks = {s.name: s.blk for s in self.plan.slots}
            J = exact_jacobian(lp, blocks, evaluated, active)
            self._exact[lp.index] = J is not None
            solver = LoopSolver(lp, compile_calls([c for s in members for c in calls[id(s)]]),
                                active, self.tolerance, self.max_iterations,
                                self.stats[lp.index], J)
            self._solvers[key] = solver
        return solver

    def report(self) -> list[dict]:
        """Per loop: its tear variables and what solving it cost (run.json)."""
        return [self.stats[lp.index].as_dict(lp, self._exact.get(lp.index, False))
                for lp in self.plan.loops]
