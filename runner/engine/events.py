"""Model-exchange events inside a step of the master (``EventHandling``, a mixin of
``Master``, master.py).

``_advance_with_events`` advances t -> t + h stopping at the events of the blocks that have
them (model-exchange FMUs): time events at ``next_event_time``, state events where an event
indicator changes sign (located by bisection on the step, the states reset from the saved
ones), step events that ``step_completed`` asks for; ``_handle_event`` evaluates the outputs,
lets every such block handle the event, tells the solver that the right-hand side jumped and
refreshes the indicators. Uses the master's ``plan``, ``solver``, ``_events``,
``_zero_cross``, ``_x_save``, ``_eval_outputs`` and ``events``.
"""
from __future__ import annotations

import numpy as np


class EventHandling:
    """Time, state and step events of the blocks with events (see the module docstring)."""

    def _update_indicators(self, t: float) -> None:
        for s in self._zero_cross:
            s.blk.event_indicators(t, s.x, s.u, s.z)

    def _indicators_now(self, t: float) -> list[np.ndarray]:
        self._eval_outputs(t)
        out = []
        for s in self._zero_cross:
            z = np.empty_like(s.z)
            s.blk.event_indicators(t, s.x, s.u, z)
            out.append(z)
        return out

    def _crossed(self, znew: list[np.ndarray]) -> bool:
        for s, z in zip(self._zero_cross, znew):
            z0 = s.z
            if np.any((z0 * z < 0) | ((z0 != 0) & (z == 0))):
                return True
        return False

    def _handle_event(self, t: float, kind: str) -> None:
        self.events.append((t, kind))
        self._eval_outputs(t)
        for s in self._events:
            s.blk.handle_event(t, s.x, s.u)
        self.solver.made_jump()
        self._eval_outputs(t)
        self._update_indicators(t)

    def _advance_with_events(self, t: float, h: float) -> None:
        """Advance from t to t + h, stopping at time, state and step events on the way."""
        X, xs, solver = self.plan.X, self._x_save, self.solver
        t_end, t_grid = t + h, t
        eps = 1e-12 * max(1.0, abs(t_end))
        valid = True
        while t < t_end - eps:
            te = min(s.blk.next_event_time() for s in self._events)
            timed = te < t_end + eps        # an event at t_end is handled before its pass
            t_to = min(te, t_end) if timed else t_end
            if t_to <= t + eps and timed:
                self._handle_event(t, "time")
                valid = True
                continue
            xs[:] = X
            # a step to t_end from the grid point is h itself, as the step without events and
            # the compiled loop take it: (t + h) - t differs from h by an ulp at most t
            solver.step(t, h if t_to == t_end and t == t_grid else t_to - t, valid)
            znew = self._indicators_now(t_to) if self._zero_cross else []
            if znew and self._crossed(znew):
                lo, hi = t, t_to
                for _ in range(200):
                    if hi - lo <= 1e-12 * max(1.0, abs(hi)):
                        break
                    mid = 0.5 * (lo + hi)
                    X[:] = xs
                    solver.made_jump()
                    solver.step(t, mid - t, False)
                    if self._crossed(self._indicators_now(mid)):
                        hi = mid
                    else:
                        lo = mid
                X[:] = xs
                solver.made_jump()
                solver.step(t, hi - t, False)
                t = hi
                self._handle_event(t, "state")
            else:
                t = t_to
                if timed:
                    self._handle_event(t, "time")
                else:
                    self._eval_outputs(t)
                    self._update_indicators(t)
            need = False
            for s in self._events:
                need |= bool(s.blk.step_completed(t, s.x, s.u))
            if need:
                self._handle_event(t, "step")
            valid = False
        # leave the outputs to the next grid pass
