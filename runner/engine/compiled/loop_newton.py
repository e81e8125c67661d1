"""Newton on an algebraic loop's tear variables inside the compiled step loop.

The generated loop (``codegen.py``) solves a loop where its visits are: ``loop_start(lp)``,
then, repeatedly, the loop's kernels and ``loop_step(values, lp)``, a state machine that reads
the tear ports' values, writes the next guesses into ``values`` and returns ``AGAIN``
(evaluate at the new guesses), ``SOLVED`` or ``FAILED`` (``max_iterations`` reached: the
Python side raises the ``AlgebraicLoopError``). Each iteration is a Newton step
``(dF/dz) dz = -F``, ``F = g(z) - z``: with the loop's exact ``(I - dg/dz)^-1`` when every
block is linear (one evaluation), else with dF/dz by forward differences (one evaluation per
unknown) and Gaussian elimination with partial pivoting, a damped fixed-point step where it
is singular. The convergence test is the interpreted solver's (``loop_solver.py``):
``|F_i| <= tol * max(1, |z_i|)``, a linear loop taking its exact step even within it.

``lp`` is the loop's data tuple (``loop_data``): tear outputs' indices into ``values``, the
first guess's index, work arrays, the int64 state, the float64 statistics and the parameters.
Nothing allocates (the step loop runs without reference counting).
"""
from __future__ import annotations

import math

import numpy as np

AGAIN, SOLVED, FAILED = 1, 0, 2
#: state: the mode (0: evaluated at the guesses; j >= 1: at difference column j - 1) and the
#: iterations of this solve
MODE, ITER = 0, 1
#: statistics: solves, iterations, most iterations of a solve, evaluations, Jacobians, largest
#: final residual, the residual a failed solve ended with
SOLVES, ITERS, MAXIT, EVALS, JACS, MAXRES, LASTRES = range(7)
_SQRT_EPS = math.sqrt(np.finfo(np.float64).eps)


def loop_data(ty: np.ndarray, g0: int, m: int, minv: np.ndarray | None, tol: float,
              max_iterations: int) -> tuple:
    """The data tuple of one loop: tear outputs ``ty`` (int64 indices), guesses at
    ``values[g0:g0 + m]``, the exact Newton matrix ``minv`` (linear loops) or None."""
    exact = minv is not None
    return (np.asarray(ty, dtype=np.int64), int(g0), np.zeros(m), np.zeros(m), np.zeros(m),
            np.zeros((m, m)), np.zeros(m), np.zeros(2, dtype=np.int64), np.zeros(7),
            np.ascontiguousarray(minv if exact else np.zeros((m, m)), dtype=np.float64),
            np.array([tol, float(max_iterations), 1.0 if exact else 0.0]))


def loop_start(lp) -> None:
    """A new solve: evaluate at the guesses kept from the last one."""
    state, stats = lp[7], lp[8]
    state[MODE] = 0
    state[ITER] = 0
    stats[SOLVES] += 1.0


def loop_step(values, lp) -> int:
    """After an evaluation of the loop's kernels: the next guesses (``AGAIN``), ``SOLVED`` or
    ``FAILED`` (module docstring)."""
    ty, g0, F, F0, z0, J, dz, state, stats, minv, par = lp
    m = ty.size
    stats[EVALS] += 1.0
    mode = state[MODE]
    if mode == 0:
        r = 0.0
        for i in range(m):
            z = values[g0 + i]
            f = values[ty[i]] - z
            F[i] = f
            s = abs(f) / max(1.0, abs(z))
            if s > r or s != s:
                r = s
        exact = par[2] != 0.0
        if r <= par[0] and not (exact and state[ITER] == 0 and r > 0.0):
            it = float(state[ITER])
            stats[ITERS] += it
            if it > stats[MAXIT]:
                stats[MAXIT] = it
            if r > stats[MAXRES]:
                stats[MAXRES] = r
            return SOLVED
        if state[ITER] >= par[1]:
            stats[LASTRES] = r
            return FAILED
        state[ITER] += 1
        for i in range(m):
            z0[i] = values[g0 + i]
            F0[i] = F[i]
        if exact:
            for i in range(m):
                acc = 0.0
                for j in range(m):
                    acc += minv[i, j] * F0[j]
                values[g0 + i] = z0[i] + acc
            return AGAIN
        values[g0] = z0[0] + _SQRT_EPS * max(1.0, abs(z0[0]))
        state[MODE] = 1
        return AGAIN
    j = mode - 1                              # difference column j of dF/dz
    hj = values[g0 + j] - z0[j]
    for i in range(m):
        J[i, j] = (values[ty[i]] - values[g0 + i] - F0[i]) / hj
    values[g0 + j] = z0[j]
    if j + 1 < m:
        values[g0 + j + 1] = z0[j + 1] + _SQRT_EPS * max(1.0, abs(z0[j + 1]))
        state[MODE] = mode + 1
        return AGAIN
    stats[JACS] += 1.0
    state[MODE] = 0
    for i in range(m):
        dz[i] = -F0[i]
    if _solve_in_place(J, dz):
        for i in range(m):
            values[g0 + i] = z0[i] + dz[i]
    else:                                     # singular: a damped fixed-point step
        for i in range(m):
            values[g0 + i] = z0[i] + 0.5 * F0[i]
    return AGAIN


def _solve_in_place(A, b) -> bool:
    """b := A^-1 b by Gaussian elimination with partial pivoting (A is overwritten); False if
    A is singular to working precision."""
    m = b.size
    scale = 0.0
    for i in range(m):
        for j in range(m):
            if abs(A[i, j]) > scale:
                scale = abs(A[i, j])
    if not scale > 0.0:
        return False
    for k in range(m):
        p = k
        for i in range(k + 1, m):
            if abs(A[i, k]) > abs(A[p, k]):
                p = i
        if abs(A[p, k]) <= 1e-13 * scale:
            return False
        if p != k:
            for j in range(m):
                A[k, j], A[p, j] = A[p, j], A[k, j]
            b[k], b[p] = b[p], b[k]
        for i in range(k + 1, m):
            f = A[i, k] / A[k, k]
            for j in range(k, m):
                A[i, j] -= f * A[k, j]
            b[i] -= f * b[k]
    for k in range(m - 1, -1, -1):
        acc = b[k]
        for j in range(k + 1, m):
            acc -= A[k, j] * b[j]
        b[k] = acc / A[k, k]
    return True
