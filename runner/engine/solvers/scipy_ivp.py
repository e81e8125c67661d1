"""Variable-step integration with scipy's ``solve_ivp`` methods (RK45, DOP853, Radau, BDF, ...).

The scipy solver object is kept across communication steps and its dense output gives the state
at each grid point; after ``made_jump()`` (a sample hit or an event changed the right-hand side)
it is restarted from the current state, so no step straddles a discontinuity.
"""
from __future__ import annotations

import numpy as np

from fmuloop.errors import SolverError
from .base import Solver, Status

#: the solve_ivp methods by name (scipy.integrate, slow to import, is imported by the first
#: solver made: every run of a fixed-step diagram goes without it)
METHODS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")


class ScipySolver(Solver):
    def __init__(self, X, DX, eval_derivs, eval_stage, *, method="RK45", rtol=1e-6, atol=1e-9,
                 max_step=None, t_final=np.inf, **options):
        super().__init__(X, DX, eval_derivs, eval_stage)
        self.name = method
        from scipy.integrate import _ivp
        self.cls = getattr(_ivp, method)
        self.opts = {"rtol": rtol, "atol": atol}
        if max_step is not None:
            self.opts["max_step"] = max_step
        self.t_final = t_final
        self.ode = None
        self.nfev = 0

    def _fun(self, t, y):
        self.X[:] = y
        self.eval_stage(t)
        self.nfev += 1
        return self.DX.copy()

    def made_jump(self):
        self.ode = None

    def _step_impl(self, t, h, outputs_valid):
        if self.X.size == 0:
            return
        target = t + h
        ode = self.ode
        if ode is None or ode.t_bound < target:
            y0 = self.X.copy()
            ode = self.ode = self.cls(self._fun, t, y0, max(self.t_final, target), **self.opts)
        while ode.t < target:
            msg = ode.step()
            if ode.status == "failed":
                self.status = Status.FAILED
                raise SolverError(f"{self.name} failed at t = {ode.t:.6g} s: {msg}")
        if ode.t == target:
            self.X[:] = ode.y
        else:
            self.X[:] = ode.dense_output()(target)
