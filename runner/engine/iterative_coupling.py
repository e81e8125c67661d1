"""Iterative coupling of co-simulation FMUs (``simulation.coupling: iterative``).

The default (one-step) scheme steps each co-simulation FMU once per communication step with
its inputs held at u(t_n), while the continuous blocks see its outputs held at y(t_n). Here
each grid step t_n -> t_n+1 is repeated until what is exchanged at t_n+1 agrees:

1. once: the ``accept`` hooks and the sampled updates of t_n (the FMUs iterated excepted);
   the value buffer (signals, tear guesses, states) and every iterated FMU's state are saved
   (``save_state``: fmi2GetFMUstate / fmi3GetFMUState);
2. iteration k: each iterated FMU steps from its inputs u(t_n), held, or with
   ``interpolate_inputs`` moving linearly to the guess u_k(t_n+1) (first guess: extrapolated
   from the last step); the continuous blocks and model-exchange FMUs are integrated over
   the step seeing the iterated FMUs' outputs interpolated linearly from y(t_n) to y_k(t_n+1):
   the outputs right after the step (for outputs with direct feedthrough, from the second
   iteration on, those of the previous iteration's t_n+1); then the outputs at t_n+1 (all
   blocks, loops solved). With ``coupling_order`` p = 2 or 3 (``simulation.coupling_order``)
   the line becomes the polynomial of degree p through the values at t_n+1-p, ..., t_n and
   the iterate at t_n+1 (``core/lagrange.py``), for the outputs and, where the FMU takes
   them at its own times (FMI 3 intermediate update), for the interpolated inputs; FMI 2
   FMUs get the line's slope (first input derivatives). The degree is lower while fewer
   past points exist (the first steps, and after a step with an event);
3. converged when the iterated FMUs' inputs (of those interpolating) and outputs at t_n+1
   equal the guesses to ``tolerance * max(1, |value|)``; else the guesses become those values,
   the buffer and the FMU states are restored, and k + 1. FMUs that hold their inputs and have
   no feedthrough converge at k = 1 (their step does not depend on the guesses).
4. stalled (3 iterations without a new smallest residual, a two-cycle, or
   ``max_iterations``): the map has no fixed point in reach, as where a discontinuous
   right-hand side (a sign term) switches between the guesses; the step is repeated with
   the guesses of the smallest residual and kept (counted in run.json, and noted after the
   run); only if even that residual is above 1 (the values change by more than their
   size: the iteration diverges) the run fails with a ``CouplingError`` naming t and the
   residual.

Iterated are the co-simulation FMUs whose communication step is the master's step; one with a
longer step is stepped once at its hits as in the one-step scheme (held outputs). Every
iterated FMU must declare ``canGetAndSetFMUstate`` (else the diagram is refused). After a
failure the rows up to t_n are kept. The iteration counts and final residuals go into
run.json.
"""
from __future__ import annotations

import numpy as np

from fmuloop.errors import CouplingError, FmuloopError
from fmuloop.lagrange import lagrange_weights
from fmuloop.runner.engine.master import Master, straight_line

#: iterations without a new smallest residual after which a step's iteration has stalled
_STALL = 3
#: a stalled step whose best residual is above this (a change of the exchanged values by more
#: than their size) diverged: the run fails
_DIVERGED = 1.0


class _Coupled:
    """One iterated FMU: its slot and the values exchanged at the ends of the step."""

    def __init__(self, slot):
        self.slot, self.blk = slot, slot.blk
        self.interpolates = bool(getattr(slot.blk, "interpolate_inputs", False))
        #: outputs that read the inputs: at t_n+1 known only from the pass (else after the step)
        self.feedthrough = any(slot.blk.feedthrough.values())
        self.u_now = tuple(np.empty_like(v) for v in slot.u)
        self.u_end = tuple(np.empty_like(v) for v in slot.u)
        #: the values at the communication points before t_n, oldest first
        self.u_past: list[tuple] = []
        self.y_past: list[tuple] = []
        self.y_now = tuple(np.empty_like(v) for v in slot.y)
        self.y_end = tuple(np.empty_like(v) for v in slot.y)

    def take_new_guesses(self) -> None:
        """The values at t_n+1 of this iteration are the next guesses."""
        for dst, src in zip(self.u_end + self.y_end, self.slot.u + self.slot.y):
            np.copyto(dst, src)

    def keep_guesses(self) -> None:
        self.kept = tuple(v.copy() for v in self.u_end + self.y_end)

    def use_kept_guesses(self) -> None:
        for dst, src in zip(self.u_end + self.y_end, self.kept):
            np.copyto(dst, src)

    def residual(self) -> float:
        """max |new - guess| / max(1, |new|) over the outputs (and interpolated inputs)."""
        pairs = list(zip(self.slot.y, self.y_end))
        if self.interpolates:
            pairs += list(zip(self.slot.u, self.u_end))
        r = 0.0
        for new, guess in pairs:
            if new.size:
                r = max(r, float(np.max(np.abs(new - guess) / np.maximum(1.0, np.abs(new)))))
        return r


class _Interpolator:
    """Writes the iterated FMUs' outputs at a stage time t: linear from y(t_n) to the guess
    at t_n+1, or the polynomial through the past points too (``start``, ``begin``); a call
    in every stage's output pass, idle outside a coupled step."""

    def __init__(self, coupled: list[_Coupled]):
        self.coupled = coupled
        self.triples = [(v, c.y_now[i], c.y_end[i]) for c in coupled for i, v in
                        enumerate(c.slot.y)]
        #: with past points: (output view, its values at the nodes as rows, the guess)
        self.nodes: list = []
        self.active, self.tn, self.h, self.k = False, 0.0, 1.0, 2

    def start(self, t: float, h: float) -> None:
        """A step from t: the values at the past points and t_n the coupled FMUs have."""
        self.tn, self.h = t, h
        past = min(len(c.y_past) for c in self.coupled)
        self.k, self.nodes = past + 2, []
        if past:
            for c in self.coupled:
                for i, v in enumerate(c.slot.y):
                    rows = np.empty((past + 2, v.size))
                    for row, p in zip(rows, c.y_past[-past:] + [c.y_now]):
                        row[:] = p[i].reshape(-1)
                    self.nodes.append((v, rows, c.y_end[i]))

    def begin(self) -> None:
        """An iteration: the guesses at t_n+1 into the last row."""
        for _, rows, end in self.nodes:
            rows[-1] = end.reshape(-1)

    def __call__(self, t: float) -> None:
        if not self.active:
            return
        s = (t - self.tn) / self.h
        if self.nodes:
            w = np.array(lagrange_weights(s, self.k))
            for view, rows, _ in self.nodes:
                view[...] = (w @ rows).reshape(view.shape)
            return
        for view, y0, y1 in self.triples:
            np.subtract(y1, y0, out=view)
            view *= s
            view += y0


class IterativeMaster(Master):
    """``Master`` whose steps are iterated over the co-simulation FMUs (module docstring)."""

    def __init__(self, plan, *, coupling_tolerance: float = 1e-8,
                 coupling_max_iterations: int = 20, coupling_order: int = 1, **kwargs):
        super().__init__(plan, **kwargs)
        self.tol, self.max_iterations = float(coupling_tolerance), int(coupling_max_iterations)
        #: degree of the polynomial through the step (module docstring, 2.)
        self.order = int(coupling_order)
        cs = [s for s in plan.slots if getattr(s.blk, "co_simulation", False)]
        # period_steps is set by check_sample_periods; the step of a FMU is its period
        self._iterated_slots = [s for s in cs if s.period_steps == 1]
        self._held = [s.name for s in cs if s.period_steps != 1]
        for s in self._iterated_slots:
            if not s.blk.can_roll_back():
                raise FmuloopError(f"block {s.name!r}: simulation.coupling: iterative repeats "
                                   f"each communication step from a saved FMU state, but "
                                   f"{s.blk.path.name} does not declare canGetAndSetFMUstate; "
                                   "use coupling: one_step for it")
        self.iterations: list[int] = []
        self.residuals: list[float] = []
        #: (t, residual) of the steps kept above the tolerance (stalled iterations)
        self.unconverged: list[tuple[float, float]] = []

    # ------------------------------------------------------------------ passes
    def _build_passes(self) -> None:
        super()._build_passes()
        self._coupled = [_Coupled(s) for s in self._iterated_slots]
        self._interp = _Interpolator(self._coupled)
        call = ((self._interp,),)
        self._eval_stage = straight_line(call + self._cont_out + self._derivs)
        self._eval_outputs = straight_line(call + self._cont_out)
        iterated = {id(s) for s in self._iterated_slots}
        native = []                         # the sampled updates without the iterated FMUs
        for k in range(self._L):
            calls = tuple(c for s in self.plan.slots if s.sampled and id(s) not in iterated
                          and k % s.period_steps == 0
                          for c in self._calls(s, "update", s.x, s.u))
            native.append(straight_line(calls) if calls else None)
        self._native_updates = tuple(native)
        self._saved = np.empty(self.plan.values.size)

    # ------------------------------------------------------------------ run
    def _run(self) -> None:
        if not self._coupled:
            return super()._run()
        t0, h, N, L = self.t0, self.h, self.N, self._L
        self._initialize(t0)
        if self._events:
            self._eval_outputs(t0)
            self._update_indicators(t0)
        self._run_pass[0](t0)
        self._check_finite(t0)
        self.on_record(0, t0)
        tick = max(1, N // 200)
        for n in range(N):
            t = t0 + n * h
            self.t, self.n = t, n
            self._coupled_step(n, t, h, L)
            self.t, self.n = t0 + (n + 1) * h, n + 1
            self.on_record(n + 1, self.t)
            if self.progress is not None and (n + 1) % tick == 0:
                self.progress(self.t)

    def _coupled_step(self, n: int, t: float, h: float, L: int) -> None:
        """One grid step iterated to convergence; ends with the outputs at t + h valid."""
        solver, values = self.solver, self.plan.values
        if self._run_accept is not None:
            self._run_accept(t)
        ups = self._native_updates[n % L]
        if ups is not None:
            ups(t)
            solver.made_jump()
            if self._events:
                self._eval_outputs(t)
                self._update_indicators(t)
        self._saved[:] = values
        n_events = len(self.events)
        for c in self._coupled:
            c.blk.save_state(t)
            for dst, src in zip(c.u_now + c.y_now, c.slot.u + c.slot.y):
                np.copyto(dst, src)
            prev = c.u_past[-1] if c.u_past else c.u_now
            for end, now, last in zip(c.u_end, c.u_now, prev):
                np.subtract(2.0 * now, last, out=end)          # extrapolated guess
        interp = self._interp
        interp.start(t, h)
        best, worse, seen = np.inf, 0, []
        k = 0
        while True:
            k += 1
            if k > 1:
                self._restore(t, n_events)
            r = self._iterate(n, t, h, L, k)
            if r <= self.tol:
                break
            seen.append(r)
            if r < best:
                best, worse = r, 0
                for c in self._coupled:
                    c.keep_guesses()
            else:
                worse += 1
            # a two-cycle (the residuals repeat every other iteration) cannot converge either
            cycle = k >= 4 and abs(seen[-1] - seen[-3]) <= 1e-6 * r and \
                abs(seen[-2] - seen[-4]) <= 1e-6 * r
            stalled = worse >= _STALL or cycle or k >= self.max_iterations
            if stalled:                     # no fixed point in reach: keep the best iterate
                if best > _DIVERGED:
                    raise CouplingError(
                        f"iterative coupling diverged at t = {t:.6g} s: after {k} "
                        f"iterations the exchanged values of "
                        f"{', '.join(c.slot.name for c in self._coupled)} still change by "
                        f"{best:.3g} at best (simulation.coupling_tolerance {self.tol:g}); "
                        "use a smaller step or coupling: one_step")
                self._restore(t, n_events)
                for c in self._coupled:
                    c.use_kept_guesses()
                r = self._iterate(n, t, h, L, 2)
                k += 1
                self.unconverged.append((t, r))
                break
            for c in self._coupled:
                c.take_new_guesses()
        self.iterations.append(k)
        self.residuals.append(r)
        keep = self.order - 1 if len(self.events) == n_events else 0   # no polynomial over an event
        for c in self._coupled:
            c.u_past = (c.u_past + [tuple(v.copy() for v in c.u_now)])[-max(keep, 1):]
            c.y_past = (c.y_past + [tuple(v.copy() for v in c.y_now)])[-keep:] if keep else []

    def _restore(self, t: float, n_events: int) -> None:
        """Back to t_n: the value buffer and the iterated FMUs' states."""
        self.plan.values[:] = self._saved
        if len(self.events) > n_events:
            raise CouplingError(f"simulation.coupling: iterative cannot repeat the step at "
                                f"t = {t:.6g} s: a model-exchange event was handled in it, "
                                "which cannot be rolled back")
        for c in self._coupled:
            c.blk.restore_state(t)
        self.solver.made_jump()

    def _iterate(self, n: int, t: float, h: float, L: int, k: int) -> float:
        """Iteration ``k`` of the step from t: the FMU steps, the continuous step, the
        outputs at t + h; the residual against the guesses."""
        for c in self._coupled:
            c.blk.step_toward(t, c.u_now, c.u_end if c.interpolates else None,
                              c.u_past[len(c.u_past) - len(c.y_past):] if c.y_past else ())
            if k == 1 or not c.feedthrough:     # outputs of the state reached: exact
                c.blk.peek_outputs(t + h, c.y_end)
        interp = self._interp
        interp.begin()
        interp.active = True
        try:
            if self._events:
                self._advance_with_events(t, h)
            else:
                self.solver.step(t, h, True)
        finally:
            interp.active = False
        self._run_pass[(n + 1) % L](t + h)
        self._check_finite(t + h)
        return max((c.residual() for c in self._coupled), default=0.0)

    # ------------------------------------------------------------------ report
    def solve_info(self) -> dict:
        info = super().solve_info()
        it = np.array(self.iterations or [0])
        info["coupling"] = {
            "scheme": "iterative", "tolerance": self.tol, "max_iterations": self.max_iterations,
            "iterated": [s.name for s in self._iterated_slots], "held": self._held,
            "interpolated": [s.name for s in self._iterated_slots
                             if getattr(s.blk, "interpolate_inputs", False)],
            "order": self.order,
            "input_orders": {c.slot.name: c.blk.input_degree(self.order)
                             for c in self._coupled if c.interpolates},
            "steps": len(self.iterations), "iterations_total": int(it.sum()),
            "iterations_mean": float(it.mean()), "iterations_max": int(it.max()),
            "iteration_counts": {str(k): int(v) for k, v in
                                 zip(*np.unique(it, return_counts=True))},
            "final_residual_max": float(max(self.residuals, default=0.0)),
            "final_residual_last": float(self.residuals[-1]) if self.residuals else 0.0,
            "unconverged_steps": len(self.unconverged),
            "unconverged_first_t": self.unconverged[0][0] if self.unconverged else None}
        return info

    def notes(self) -> list[str]:
        """Lines for the user: inputs kept linear under a higher ``coupling_order``, steps
        kept above the tolerance."""
        lines = [f"iterative coupling: coupling_order {self.order}, but the inputs of "
                 f"{c.slot.name!r} move linearly over a step (FMI 2 takes first input "
                 "derivatives here; FMI 3 intermediate update takes the polynomial)"
                 for c in self._coupled if c.interpolates
                 and c.blk.input_degree(self.order) < self.order]
        if not self.unconverged:
            return lines
        t, _ = self.unconverged[0]
        worst = max(r for _, r in self.unconverged)
        return lines + [
            f"iterative coupling: {len(self.unconverged)} of {len(self.iterations)} steps "
            f"(the first at t = {t:.6g} s) stalled above coupling_tolerance {self.tol:g} "
            f"(no fixed point in reach, as where a discontinuous right-hand side switches); "
            f"their best iterate was kept, largest residual {worst:.3g}"]
