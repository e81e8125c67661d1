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
        self.tmp = np.empty(n)
        self._rows = [[(j, a) for j, a in enumerate(row) if a != 0.0] for row in self.A]
        self._b = [(j, b) for j, b in enumerate(self.B) if b != 0.0]

    def _step_impl(self, t, h, outputs_valid):
        X, DX, K, x0, tmp = self.X, self.DX, self.K, self.x0, self.tmp
        if X.size == 0:
            return
        x0[:] = X
        if outputs_valid:
            self.eval_derivs(t)
        else:
            self.eval_stage(t)
        K[0] = DX
        for i in range(1, len(self.B)):
            X[:] = x0
            for j, a in self._rows[i]:
                np.multiply(K[j], a * h, out=tmp)
                X += tmp
            self.eval_stage(t + self.C[i] * h)
            K[i] = DX
        X[:] = x0
        for j, b in self._b:
            np.multiply(K[j], b * h, out=tmp)
            X += tmp
