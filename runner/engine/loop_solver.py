"""Solving an algebraic loop at one evaluation point: Newton on its tear variables.

A torn loop (``loops.py``) is the equation ``F(z) = g(z) - z = 0``: write the guesses ``z``,
evaluate the loop's visits (``evaluate(t)``), read the tear ports' values ``g(z)``. At every
evaluation point (each grid pass and solver stage) ``LoopSolver`` starts from the last solution
and iterates until ``|F_i| <= tol * max(1, |z_i|)`` for every element:

* Newton ``(J - I) dz = -F`` with a backtracking line search (halving the step until
  ``||F||`` falls, Armijo); ``J = dg/dz`` is exact and constant when every block of the loop
  gives ``linear_model()`` (the blocks' D matrices composed in signal-flow order), else by
  forward differences (one evaluation per unknown), then kept across iterations and
  evaluation points with Broyden's rank-one updates, and recomputed when a step with it does
  not halve ``||F||``;
* damped fixed-point ``z <- z + (g(z) - z) / 2`` when Newton cannot proceed (a singular
  ``J - I``, or no decrease even with a fresh ``J``).

It always ends on an evaluation at the accepted ``z``, so every signal of the loop (and of
blocks visited inside its span) is consistent with it. Not converging in ``max_iterations`` is
an ``AlgebraicLoopError`` naming the loop, t and the residual; a linear loop whose
``J - I`` is singular has no unique solution (none, or infinitely many) and fails at once.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from fmuloop.errors import AlgebraicLoopError
from fmuloop.runner.engine.loops import AlgebraicLoop

_EPS = float(np.finfo(float).eps)


@dataclass
class LoopStats:
    """What solving one loop cost over a run (for run.json)."""

    solves: int = 0
    iterations: int = 0
    max_iterations: int = 0
    evaluations: int = 0
    jacobians: int = 0
    fixed_point_steps: int = 0
    max_residual: float = 0.0

    def as_dict(self, loop: AlgebraicLoop, exact: bool) -> dict:
        return {"loop": loop.index, "cycle": " -> ".join(loop.cycle),
                "tear": [str(t) for t in loop.tears], "unknowns": loop.size,
                "jacobian": "exact (linear blocks)" if exact else "finite differences",
                "solves": self.solves, "iterations": self.iterations,
                "max_iterations_per_solve": self.max_iterations,
                "evaluations": self.evaluations, "jacobian_evaluations": self.jacobians,
                "fixed_point_steps": self.fixed_point_steps,
                "max_final_residual": self.max_residual}


class LoopSolver:
    """Solves ``loop`` in passes that evaluate it with ``evaluate(t)`` (its member visits that
    the pass makes). ``active``: the tears whose blocks the pass evaluates (the others hold
    their outputs: their guess is set to the held value). ``jacobian``: the constant exact
    dg/dz over the active tears (linear loops), or None."""

    def __init__(self, loop: AlgebraicLoop, evaluate: Callable[[float], None], active,
                 tolerance: float, max_iterations: int, stats: LoopStats,
                 jacobian: np.ndarray | None = None):
        self.loop, self.evaluate, self.stats = loop, evaluate, stats
        self.tol, self.max_iterations = float(tolerance), int(max_iterations)
        self.active = tuple(t for t in loop.tears if t in active)
        self.held = tuple(t for t in loop.tears if t not in active)
        m = sum(t.size for t in self.active)
        self.m = m
        self.z = np.zeros(m)
        self.F = np.zeros(m)
        self._I = np.eye(m)
        self._abs_z, self._abs_F = np.zeros(m), np.zeros(m)
        self.exact = jacobian is not None
        self.J = None if jacobian is None else np.asarray(jacobian, dtype=float)
        self._fresh = self.exact
        self._singular = False
        if self.exact and m:
            self._singular = bool(np.linalg.cond(self.J - self._I) > 1e12)
            if not self._singular:      # the Newton step of a linear loop: dz = -(J - I)^-1 F
                self._newton_matrix = -np.linalg.inv(self.J - self._I)

    # ------------------------------------------------------------------ buffers
    def _read_z(self) -> None:
        off = 0
        for t in self.active:
            self.z[off:off + t.size] = t.z
            off += t.size

    def _write_z(self, z: np.ndarray) -> None:
        off = 0
        for t in self.active:
            t.z[:] = z[off:off + t.size]
            off += t.size

    def _residual(self, t: float, out: np.ndarray) -> float:
        """Evaluate the loop at the guesses in the buffer; ``out`` = g(z) - z; the scaled
        residual max |F_i| / max(1, |z_i|)."""
        self.evaluate(t)
        self.stats.evaluations += 1
        off = 0
        for tr in self.active:
            np.subtract(tr.y, tr.z, out=out[off:off + tr.size])
            off += tr.size
        self._read_z()
        if not self.m:
            return 0.0
        az, af = self._abs_z, self._abs_F
        np.absolute(self.z, out=az)
        np.maximum(az, 1.0, out=az)
        np.absolute(out, out=af)
        np.divide(af, az, out=af)
        return float(af.max())

    # ------------------------------------------------------------------ solve
    def __call__(self, t: float) -> None:
        for tr in self.held:
            tr.z[:] = tr.y
        stats = self.stats
        stats.solves += 1
        F = self.F
        r = self._residual(t, F)
        if self._singular:
            raise AlgebraicLoopError(
                self.loop.name, self.loop.cycle, t, r, "has no unique solution",
                "the loop is linear and I - dg/dz (tear variables "
                f"{', '.join(map(str, self.loop.tears))}) is singular: its loop gain is 1")
        it, best = 0, r
        # a linear loop takes its exact Newton step even within the tolerance: the solution
        # then holds to rounding, not to the tolerance
        while not r <= self.tol or (self.exact and r > 0.0 and it == 0):    # NaN: not yet
            it += 1
            if it > self.max_iterations:
                raise self._failure(t, best, it - 1)
            r = self._newton(t, r) if self.m else r
            best = r if r < best or best != best else best
        stats.iterations += it
        stats.max_iterations = max(stats.max_iterations, it)
        stats.max_residual = max(stats.max_residual, r)

    def _newton(self, t: float, r: float) -> float:
        """One iteration: a Newton step with line search, else a damped fixed-point step."""
        if self.exact:                  # linear: the full step is the solution
            self._write_z(self.z + self._newton_matrix @ self.F)
            return self._residual(t, self.F)
        F, z0 = self.F.copy(), self.z.copy()
        norm0 = float(np.linalg.norm(F))
        for attempt in range(2):
            if self.J is None:
                self._jacobian(t, z0, F)
            try:
                dz = np.linalg.solve(self.J - self._I, -F)
            except np.linalg.LinAlgError:
                dz = None
            if dz is not None and np.all(np.isfinite(dz)):
                lam = 1.0
                for _ in range(8):
                    self._write_z(z0 + lam * dz)
                    r = self._residual(t, self.F)
                    norm = float(np.linalg.norm(self.F))
                    if norm <= (1.0 - 1e-4 * lam) * norm0 or r <= self.tol:
                        if not self.exact:
                            if norm > 0.5 * norm0:
                                self.J = None       # slow: a fresh Jacobian next time
                            else:                   # Broyden's update of dF/dz = J - I
                                step = lam * dz
                                dF = self.F - F
                                self.J += np.outer(dF - (self.J - self._I) @ step,
                                                   step) / float(step @ step)
                        self._fresh = False
                        return r
                    lam *= 0.5
            if self._fresh or self.exact:
                break
            self.J = None                           # stale: retry once with a fresh one
        self.stats.fixed_point_steps += 1
        self._write_z(z0 + 0.5 * F)
        return self._residual(t, self.F)

    def _jacobian(self, t: float, z0: np.ndarray, F0: np.ndarray) -> None:
        """dg/dz by forward differences about ``z0`` (``F0`` = F(z0))."""
        m = self.m
        J = np.empty((m, m))
        Fj = np.empty(m)
        for j in range(m):
            h = np.sqrt(_EPS) * max(1.0, abs(z0[j]))
            z = z0.copy()
            z[j] += h
            h = z[j] - z0[j]                       # the step as represented
            self._write_z(z)
            self._residual(t, Fj)
            J[:, j] = (Fj - F0) / h
            J[j, j] += 1.0                          # dF/dz = dg/dz - I
        self.stats.jacobians += 1
        self._write_z(z0)
        self.z[:] = z0
        self.J = J
        self._fresh = True

    def _failure(self, t: float, r: float, iterations: int) -> AlgebraicLoopError:
        return not_converged(self.loop, t, r, iterations, self.tol)


def not_converged(loop: AlgebraicLoop, t: float, r: float, iterations: int,
                  tol: float) -> AlgebraicLoopError:
    """The error of a loop that did not converge at ``t`` (``r``: its smallest residual)."""
    return AlgebraicLoopError(
        loop.name, loop.cycle, t, r, f"did not converge in {iterations} iterations",
        f"the smallest reached; tolerance {tol:g}; the loop may have no solution there, or "
        "raise simulation.algebraic_loops.max_iterations or name other tear variables "
        "(simulation.algebraic_loops.tear)")


def exact_jacobian(loop: AlgebraicLoop, blocks: dict, evaluated: set[str], active) -> \
        np.ndarray | None:
    """dg/dz of ``loop`` over the ``active`` tears from the blocks' ``linear_model()`` D
    matrices, when every block of the loop that the pass evaluates gives one (else None);
    blocks not evaluated hold their outputs (no sensitivity)."""
    cols: dict[tuple[str, str], tuple[int, int]] = {}
    off = 0
    for tr in loop.tears:
        if tr in active:
            cols[(tr.block, tr.port)] = (off, tr.size)
            off += tr.size
    m = off
    D_of, lay_in, lay_out = {}, {}, {}
    for b in loop.blocks:
        if b not in evaluated:
            continue
        lm = blocks[b].linear_model()
        if lm is None:
            return None
        blk = blocks[b]
        ins, outs = blk.in_shapes(), blk.out_shapes()
        D = np.asarray(lm[3], dtype=float).reshape(sum(map(_n, outs.values())),
                                                   sum(map(_n, ins.values())))
        D_of[b], lay_in[b], lay_out[b] = D, _layout(ins), _layout(outs)
    S: dict[tuple[str, str], np.ndarray] = {}
    for b, port in loop.order:
        if b not in evaluated:
            continue
        o0, no = lay_out[b][port]
        rows = np.zeros((no, m))
        for inp, (i0, ni) in lay_in[b].items():
            src = loop.sources.get((b, inp))
            if src is None:
                continue
            kind, node, a, e = src
            if kind == "guess":
                if node not in cols:
                    continue
                c0, _ = cols[node]
                sin = np.zeros((ni, m))
                sin[np.arange(ni), c0 + a + np.arange(ni)] = 1.0
            elif node in S:
                sin = S[node][a:e]
            else:
                continue
            rows += D_of[b][o0:o0 + no, i0:i0 + ni] @ sin
        S[(b, port)] = rows
    return np.vstack([S[(tr.block, tr.port)] for tr in loop.tears if tr in active]) if m \
        else np.zeros((0, 0))


def _n(shape) -> int:
    return int(np.prod(shape))


def _layout(shapes: dict) -> dict[str, tuple[int, int]]:
    out, off = {}, 0
    for k, s in shapes.items():
        out[k] = (off, _n(s))
        off += _n(s)
    return out
