"""The emitters of the compiled loop's phases, one per phase of ``step.GRID_STEP`` (the one
description of a grid step the interpreted master follows too): each writes its part of the
``chunk`` function through the source writer ``w`` of codegen.py (``w(line)``, ``w.depth``,
``w.phase(...)``, one call site per group and phase over the program's runs)."""
from __future__ import annotations

from fmuloop.runner.engine import step
from fmuloop.runner.engine.compiled import program as P

#: sites of the service callback that are no block's: a step handed to Python (an event in
#: it), a step event after a step
EVENT_STEP, STEP_EVENT = -1, -2


def _outputs(w, plan) -> None:
    w("# the outputs at t_n in visit order (sampled blocks at their hits, else held)")
    w.phase("grid", "t", hits=True)


def _check(w, plan) -> None:
    w("# finite unless the exponent bits are all set (Inf, NaN): an integer reduction that")
    w("# LLVM vectorises (a floating-point sum is one long dependency chain)")
    w("bad = 0")
    w("for i in range(nv):")
    w("    bad |= (bits[i] & EXPONENT) == EXPONENT")
    w("if bad:")
    w("    return n, r, NONFINITE, -1, t")


def _record(w, plan) -> None:
    w("for i in range(ni):")
    w("    buf[r, i + 1] = values[idx[i]]")
    w("buf[r, 0] = t                # last: the time commits the row (step_rows.py)")
    w("r += 1")
    w("if n == N:")
    w("    return n + 1, r, DONE, -1, t")


def _accept(w, plan) -> None:
    w.phase("accept", "t")


def _updates(w, plan) -> None:
    if not w.prog.runs["updates"]:
        return
    zc = bool(w.prog.zero_cross)
    if zc:
        w("hit = 0")
    w.phase("updates", "t", hits=True, hit_flag="hit" if zc else None)
    if zc:                  # the indicators after the updates (Master's UPDATES phase)
        w("if hit:")
        w.depth += 1
        w.phase("stage", "t")
        w.phase("indicators", "t", method=P.INDICATORS)
        w.depth -= 1


def _solve(w, plan) -> None:
    prog = w.prog
    if not prog.event_slots:
        if plan.X.size:
            _solver_step(w)
        return
    w("# a time event due in this step: Python takes the step (Master._advance_with_events)")
    w("te = math.inf")
    w("for e in range(ne):")
    w("    if TE[e] < te:")
    w("        te = TE[e]")
    w("t_end = t + h")
    w("eps = 1e-12 * max(1.0, abs(t_end))")
    w("if te < t_end + eps:")
    w(f"    if service(svc, {EVENT_STEP}, 0, t) != 0:")
    w("        return n, r, FAILED, -1, t")
    w("else:")
    w.depth += 1
    w("pass")
    if plan.X.size:
        _solver_step(w)
    if prog.zero_cross:
        w("# the indicators at the end of the step: a sign change hands the step to Python")
        w.phase("stage", "t_end")
        w.phase("indicators", "t_end", method=P.INDICATORS_NEW)
        w("crossed = False")
        w("for i in range(nz):")
        w("    z0 = Z[i]")
        w("    z1 = ZN[i]")
        w("    if z0 * z1 < 0.0 or (z0 != 0.0 and z1 == 0.0):")
        w("        crossed = True")
        w("if crossed:")
        w("    for i in range(nx):")
        w("        X[i] = x0[i]")
        w(f"    if service(svc, {EVENT_STEP}, 0, t) != 0:")
        w("        return n, r, FAILED, -1, t")
        w("else:")
        w.depth += 1
        w("for i in range(nz):")
        w("    Z[i] = ZN[i]")
        _completed(w, needs_outputs=False)
        w.depth -= 1
    else:
        _completed(w, needs_outputs=True)
    w.depth -= 1


def _completed(w, needs_outputs: bool) -> None:
    """``step_completed`` of the blocks with events (after the continuous outputs at the end
    of the step, as the interpreted master has them), then a step event if one asked."""
    if not w.prog.runs["completed"]:
        return
    if needs_outputs:
        w.phase("stage", "t_end")
    w("need = 0")
    w.phase("completed", "t_end", on_step="need")
    w("if need:")
    w(f"    if service(svc, {STEP_EVENT}, 0, t_end) != 0:")
    w("        return n, r, FAILED, -1, t_end")


def _solver_step(w) -> None:
    """One step of the explicit RK tableau (A, B, C) in place on X, as ExplicitRK does it:
    stage 0 reuses the outputs at t, stage s evaluates the continuous outputs at
    t + C[s] h on X = x0 + h sum_j A[s, j] K[j]."""
    w("for i in range(nx):")
    w("    x0[i] = X[i]")
    w.phase("derivatives", "t")
    w("for i in range(nx):")
    w("    K[0, i] = DX[i]")
    w("for s in range(1, S):")
    w.depth += 1
    w("ts = t + C[s] * h")
    _combine(w, "A[s, j] * h", "s", skip_zero=True)
    w.phase("stage", "ts")
    w.phase("derivatives", "ts")
    w("for i in range(nx):")
    w("    K[s, i] = DX[i]")
    w.depth -= 1
    _combine(w, "B[j] * h", "S")


def _combine(w, coef: str, stages: str, skip_zero: bool = False) -> None:
    """X = (sum_j K[j] * coef_j) + x0 over j < ``stages``, the sum in stage order, as
    whole-row passes over contiguous rows (which LLVM vectorises; per element with a loop
    over the stages inside it does not)."""
    w("for i in range(nx):")
    w("    X[i] = 0.0")
    w("for j in range(%s):" % stages)
    w(f"    c = {coef}")
    if skip_zero:
        w("    if c == 0.0:")
        w("        continue")
    w("    Kj = K[j]")
    w("    for i in range(nx):")
    w("        X[i] += Kj[i] * c")
    w("for i in range(nx):")
    w("    X[i] += x0[i]")


#: the emitter of each phase of ``step.GRID_STEP``
PHASES = {step.OUTPUTS: _outputs, step.CHECK: _check, step.RECORD: _record,
           step.ACCEPT: _accept, step.UPDATES: _updates, step.SOLVE: _solve}
