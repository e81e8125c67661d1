"""Fixed-step explicit Runge-Kutta methods given by their Butcher tableau.

Stages are preallocated once; each stage combination touches only the non-zero tableau entries.
The first stage reuses the outputs the master already evaluated at ``t`` (``outputs_valid``).
A combination sum_j c_j K_j is added up in stage order, the products first (``_combine``), as
the compiled loop does (runner/engine/compiled/phases.py ``_combine``): ``np.dot`` hands it
to BLAS, whose order and fused multiply-adds differ from it by an ulp, which grew to 3.6e-10
deg in the Chapter 5 study's max_error over 20 s.
"""
from __future__ import annotations

import numpy as np

from .base import Solver


class ExplicitRK(Solver):
    """Explicit RK with tableau class data ``A`` (lower triangular), ``B``, ``C``."""

    A: tuple = ()
    B: tuple = ()
    C: tuple = ()

    def __init__(self, X, DX, eval_derivs, eval_stage, **options):
        super().__init__(X, DX, eval_derivs, eval_stage, **options)
        n, s = X.size, len(self.B)
        self.x0 = np.empty(n)
        self.K = np.empty((s, n))
        self._Krows = [self.K[i] for i in range(s)]       # views made once
        self._coef = np.empty(s)
        self._h = None
        # per stage: (single (row, a) | None, coefficient row); single-entry rows (RK4) cost
        # two numpy calls, others a product and a sum over the stages (``_combine``)
        self._rows = [[(j, a) for j, a in enumerate(row) if a != 0.0] for row in self.A]
        self._B = np.asarray(self.B, dtype=float)
        self._A = [np.asarray(row, dtype=float) for row in self.A]
        self._prod = np.empty((s, n))                      # the products c_j K_j

    def _set_step(self, h: float) -> None:
        """Precompute the step-scaled tableau (re-done only when h changes)."""
        self._h = h
        self._stages = []
        for i in range(1, len(self.B)):
            row = self._rows[i]
            if len(row) == 1:
                self._stages.append((self._Krows[row[0][0]], row[0][1] * h, None,
                                     self.C[i] * h))
            else:
                self._stages.append((None, 0.0, (self._A[i] * h)[:, None], self.C[i] * h))
        self._bh = (self._B * h)[:, None]

    def _step_impl(self, t, h, outputs_valid):
        X, DX, x0, K = self.X, self.DX, self.x0, self.K
        if X.size == 0:
            return
        if h != self._h:
            self._set_step(h)
        copyto, multiply = np.copyto, np.multiply
        eval_stage = self.eval_stage
        Krows = self._Krows
        copyto(x0, X)
        if outputs_valid:
            self.eval_derivs(t)
        else:
            eval_stage(t)
        copyto(Krows[0], DX)
        i = 1
        for krow, a, coef, ch in self._stages:
            if krow is not None:
                multiply(krow, a, out=X)
            else:
                self._combine(coef, X)
            X += x0
            eval_stage(t + ch)
            copyto(Krows[i], DX)
            i += 1
        if i == 1:
            multiply(Krows[0], h, out=X)
        else:
            self._combine(self._bh, X)
        X += x0

    def _combine(self, coef, X) -> None:
        """X = sum_j coef[j] K[j] over the first len(coef) stages, in stage order (numpy
        reduces over the leading axis of a C-contiguous (s, n) array row after row; fewer
        than 8 rows are added in order even for n = 1)."""
        k = coef.shape[0]
        prod = self._prod[:k]
        np.multiply(coef, self.K[:k], out=prod)
        if k < 8:
            np.add.reduce(prod, axis=0, out=X)
            return
        np.copyto(X, prod[0])                   # numpy may add 8 or more in pairs
        for j in range(1, k):
            X += prod[j]
