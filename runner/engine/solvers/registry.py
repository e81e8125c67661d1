"""The solvers by their YAML ``simulation.solver`` name: the one list the schema, the master
and the docs read. A new solver is a module in this package and one entry here."""
from __future__ import annotations

from dataclasses import dataclass, field

from .base import Solver
from .euler import Euler
from .rk4 import RK4
from .scipy_ivp import METHODS, ScipySolver


@dataclass(frozen=True)
class SolverEntry:
    """A solver class, the keyword arguments that select it, and whether it takes the
    variable-step options (``rtol``, ``atol``, ``max_step``; ``step`` is then the
    communication grid)."""

    cls: type[Solver]
    doc: str
    variable_step: bool = False
    kwargs: dict = field(default_factory=dict)


SOLVERS: dict[str, SolverEntry] = {
    "euler": SolverEntry(Euler, "forward Euler, fixed step"),
    "rk4": SolverEntry(RK4, "classical Runge-Kutta of order 4, fixed step"),
    **{m: SolverEntry(ScipySolver, f"scipy solve_ivp {m}, variable step", True,
                      {"method": m}) for m in METHODS},
}


def make_solver(name: str, X, DX, eval_derivs, eval_stage, **options) -> Solver:
    """The solver ``name`` on the state ``X``; ``options`` go to variable-step solvers only."""
    entry = SOLVERS.get(name)
    if entry is None:
        raise ValueError(f"unknown solver {name!r}; choose one of {', '.join(SOLVERS)}")
    if not entry.variable_step:
        options = {}
    return entry.cls(X, DX, eval_derivs, eval_stage, **entry.kwargs, **options)


#: the fixed-step solvers by name (their classes carry the Butcher tableau ``A``, ``B``, ``C``
#: the compiled backend reads)
FIXED: dict[str, type[Solver]] = {n: e.cls for n, e in SOLVERS.items() if not e.variable_step}
