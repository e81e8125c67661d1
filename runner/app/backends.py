"""Which master a run gets: the interpreted ``Master``, the ``CompiledMaster`` when
``simulation.backend: compiled`` asks for it and the plan can compile, or the
``ProfiledMaster`` for ``--profile`` (which times the interpreted loop). A compiled request
that cannot be honoured runs interpreted, with a note saying why; a compiled run with blocks
that run in Python from the compiled loop (no kernels) has a note naming them."""
from __future__ import annotations

import numpy as np

from fmuloop.runner.engine.graph import Plan
from fmuloop.runner.engine.master import Master


def make_master(plan: Plan, sim, views: list[np.ndarray], profile: bool = False
                ) -> tuple[Master, list[str]]:
    """The master for ``plan`` under the ``simulation`` settings ``sim`` and the notes for the
    user; ``views`` are the logged and metric views (the compiled loop reads them from the
    signal buffer)."""
    kw = dict(t0=sim.start_time, t1=sim.stop_time, h=sim.step, solver=sim.solver,
              seed=sim.seed, solver_options={"rtol": sim.rtol, "atol": sim.atol,
                                             "max_step": sim.max_step},
              algebraic_loops={"tolerance": sim.algebraic_loops.tolerance,
                               "max_iterations": sim.algebraic_loops.max_iterations})
    iterative = sim.coupling == "iterative" and any(
        getattr(s.blk, "co_simulation", False) for s in plan.slots)
    if iterative:
        kw.update(coupling_tolerance=sim.coupling_tolerance,
                  coupling_max_iterations=sim.coupling_max_iterations,
                  coupling_order=sim.coupling_order)
    if profile:
        from fmuloop.runner.engine.profile import ProfiledMaster
        notes = ["--profile times the interpreted backend (per block and stage); the "
                 "compiled loop is one machine-code function"] \
            if sim.backend == "compiled" else []
        if iterative:
            from fmuloop.runner.engine.iterative_coupling import IterativeMaster
            return type("ProfiledIterativeMaster", (ProfiledMaster, IterativeMaster), {})(
                plan, **kw), notes
        return ProfiledMaster(plan, **kw), notes
    if iterative:           # co-simulation FMUs have no kernels: the compiled loop is out
        from fmuloop.runner.engine.iterative_coupling import IterativeMaster
        notes = [] if sim.backend != "compiled" else [
            "backend compiled: co-simulation FMUs run interpreted; running interpreted"]
        return IterativeMaster(plan, **kw), notes
    if sim.backend != "compiled":
        return Master(plan, **kw), []
    from fmuloop.runner.engine.compiled.support import plan_obstacle, python_note
    why = plan_obstacle(plan, sim.solver, views)
    if why is None:
        from fmuloop.runner.engine.compiled.loop import CompiledMaster
        note = python_note(plan)
        return CompiledMaster(plan, **kw), [f"backend compiled: {note}"] if note else []
    master = Master(plan, **kw)
    master.info = {"backend": "interpreted", "reason": why}
    return master, [f"backend compiled: {why}; running interpreted"]


def backend_line(plan: Plan, sim) -> str:
    """The backend runs of this plan get and, when not compiled, why (also for the
    interpreted default, so a user sees whether ``--backend compiled`` would work)."""
    from fmuloop.runner.engine.compiled.support import describe, plan_obstacle

    why = plan_obstacle(plan, sim.solver)
    if sim.backend == "compiled":
        from fmuloop.runner.engine.compiled.support import python_note
        note = python_note(plan) if why is None else None
        return describe("compiled", why) + (f" ({note})" if note else "")
    return "interpreted (" + ("--backend compiled would compile it" if why is None
                              else f"compiled is not possible: {why}") + ")"
