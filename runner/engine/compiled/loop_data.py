"""The algebraic loops' data for the compiled step loop, and what it reports back.

``loops_data`` builds one ``loop_newton.loop_data`` tuple per loop of the plan (where its tear
variables' outputs and guesses are in the value buffer; its exact Newton matrix when every
block of the loop is linear); ``fold_loop_stats`` adds the compiled solves' statistics to the
interpreted master's (``LoopSolvers.stats``, which the passes at t0 already counted), so
run.json reports a compiled run as an interpreted one; ``loop_failure`` is the error of a loop
the compiled code could not solve.
"""
from __future__ import annotations

import numpy as np

from fmuloop.errors import AlgebraicLoopError
from fmuloop.runner.engine.compiled import loop_newton as ln
from fmuloop.runner.engine.compiled.support import value_offset
from fmuloop.runner.engine.loop_solver import exact_jacobian, not_converged


def loops_data(plan, solvers) -> tuple:
    """One data tuple per loop of ``plan`` (``solvers``: the master's ``LoopSolvers``)."""
    blocks = {s.name: s.blk for s in plan.slots}
    out = []
    for lp in plan.loops:
        ty = np.concatenate([value_offset(plan.values, t.y) + np.arange(t.size)
                             for t in lp.tears])
        J = exact_jacobian(lp, blocks, set(lp.blocks), list(lp.tears))
        minv = None
        if J is not None and np.linalg.cond(J - np.eye(lp.size)) <= 1e12:
            minv = -np.linalg.inv(J - np.eye(lp.size))
        out.append(ln.loop_data(ty, value_offset(plan.values, lp.tears[0].z), lp.size, minv,
                                solvers.tolerance, solvers.max_iterations))
    return tuple(out)


def fold_loop_stats(data: tuple, solvers) -> None:
    """Add the compiled statistics to ``solvers.stats`` (once: they are reset)."""
    for lp, d in zip(solvers.plan.loops, data):
        st, acc = d[8], solvers.stats[lp.index]
        acc.solves += int(st[ln.SOLVES])
        acc.iterations += int(st[ln.ITERS])
        acc.max_iterations = max(acc.max_iterations, int(st[ln.MAXIT]))
        acc.evaluations += int(st[ln.EVALS])
        acc.jacobians += int(st[ln.JACS])
        acc.max_residual = max(acc.max_residual, float(st[ln.MAXRES]))
        solvers._exact.setdefault(lp.index, d[10][2] != 0.0)
        st[:ln.LASTRES] = 0.0


def loop_failure(lp, d: tuple, t: float, tol: float) -> AlgebraicLoopError:
    """The error of loop ``lp`` (data ``d``) not solved at ``t``."""
    return not_converged(lp, t, float(d[8][ln.LASTRES]), int(d[10][1]), tol)
