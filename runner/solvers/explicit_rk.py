"""Fixed-step explicit Runge-Kutta methods given by their Butcher tableau.

Stages are preallocated once; each stage combination touches only the non-zero tableau entries.
The first stage reuses the outputs the master already evaluated at ``t`` (``outputs_valid``).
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
        self._coef = np.empty(s)
        # rows of A with their non-zero entries; single-entry rows (RK4) cost two numpy calls
        self._rows = [[(j, a) for j, a in enumerate(row) if a != 0.0] for row in self.A]
        self._B = np.asarray(self.B, dtype=float)
        self._A = [np.asarray(row + (0.0,) * (s - len(row)), dtype=float) for row in self.A]

    def _step_impl(self, t, h, outputs_valid):
        X, DX, K, x0 = self.X, self.DX, self.K, self.x0
        if X.size == 0:
            return
        x0[:] = X
        if outputs_valid:
            self.eval_derivs(t)
        else:
            self.eval_stage(t)
        K[0] = DX
        for i in range(1, len(self.B)):
            row = self._rows[i]
            if len(row) == 1:
                j, a = row[0]
                np.multiply(K[j], a * h, out=X)
            else:
                np.multiply(self._A[i], h, out=self._coef)
                np.dot(self._coef, K, out=X)
            X += x0
            self.eval_stage(t + self.C[i] * h)
            K[i] = DX
        if len(self.B) == 1:
            np.multiply(K[0], h, out=X)
        else:
            np.multiply(self._B, h, out=self._coef)
            np.dot(self._coef, K, out=X)
        X += x0
