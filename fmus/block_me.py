"""The per-step methods of a model-exchange ``fmu`` block (its states join the master's ODE).

The master sets time, states and continuous inputs before every ``output``/``derivative``; FMU
events (state events from the event indicators, time events from ``next_event_time``, step
events from ``completedIntegratorStep``) are handled by ``handle_event``. ``start`` leaves the
FMU in initialization mode; ``initialize`` sends all inputs at t0 there and leaves it (the FMI
calling sequence, ``adapter.py``). Discrete inputs (variability discrete: every Integer, Boolean
and Enumeration input, and discrete Reals) may change only in event mode after that, so they
are sent at events: when their value changed, at the end of the step where it changed
(``step_completed`` asks for the event). With no continuous states the FMU is never asked for
states or derivatives, with no event indicators never for those (``model_exchange.py``). An
FMU that asks to terminate raises ``TerminationRequested`` from ``handle_event``.
"""
from __future__ import annotations

import numpy as np

from fmuloop.errors import FMUError

from .description import state_order
from .port_map import FMUPortBlock


class ModelExchangeFMU(FMUPortBlock, abstract=True):
    """Model exchange: see ``FMUBlock`` for the documentation of the block type."""

    has_events = True

    def _setup_kind(self, step) -> None:
        if step is not None:
            raise self.param_error("step", "is the communication step of a co-simulation FMU; "
                                           "it does not apply to kind me")
        md = self.md
        self.nx, self.n_event_indicators = int(md.numberOfContinuousStates), \
            int(md.numberOfEventIndicators)
        self.states = {"x": self.nx} if self.nx else {}
        self.inherit_sample_period, self.sample_period = False, None
        discrete = {p: [self._vars[n].variability != "continuous" for n in names]
                    for p, names in self._in_names.items()}
        for p, flags in discrete.items():
            if any(flags) and not all(flags):
                raise self.param_error("inputs", f"port {p!r} mixes continuous and discrete "
                                                 "variables (discrete inputs change only at "
                                                 "events); map them to separate ports")
        self._event_ports = frozenset(p for p, flags in discrete.items() if all(flags))
        # outputs that are all scalar states are copied from x: no FMU call in output()
        order = state_order(md)
        vrs = [self._vars[n].valueReference for names in self._out_names.values() for n in names]
        idx = [order.get(vr, -1) for vr in vrs]
        scalar_states = len(order) == self.nx and all(i >= 0 for i in order.values())
        self._y_from_x = (np.array(idx, dtype=np.intp) if vrs and scalar_states
                          and min(idx) >= 0 else None)
        self._y_is_x = (self._y_from_x is not None and len(self.out_ports) == 1
                        and idx == list(range(self.nx)))

    def _started(self, fmu) -> None:
        super()._started(fmu)
        # fmpy sets needsCompletedIntegratorStep from FMI 2's completedIntegratorStepNotNeeded
        self._need_cis = bool(fmu.md.modelExchange.needsCompletedIntegratorStep)
        self._d_cmp = tuple((i, dst, np.empty(dst.shape, dtype=bool)) for dst, i in self._d_pairs)
        # in initialization mode the states are not known yet: outputs come from the FMU
        self._shortcuts = (self._y_from_x, self._y_is_x)
        self._y_from_x, self._y_is_x = None, False

    # ------------------------------------------------------------------ per step
    def _set_txu(self, fmu, t, x, u, inputs=True):
        fmu.set_time(t)
        if self.nx:
            fmu.x[:] = x[0]
            fmu.set_states(t)
        if inputs and self._u_pairs:
            self._inputs(u)
            fmu.set_inputs(t)

    def _at(self, fmu, t, x, u, call):
        """Set time, states and inputs, then return ``call(t)`` (a bound ``FMUInstance``
        method); an ``FMUError`` frees the FMU at once."""
        try:
            self._set_txu(fmu, t, x, u)
            return call(t)
        except FMUError:
            self._fail()
            raise

    def output(self, t, x, u, y):
        fmu = self._running()
        if self._y_is_x:
            y[0][...] = x[0].reshape(y[0].shape)
            return
        if self._y_from_x is not None:
            np.take(x[0], self._y_from_x, out=fmu.y)
            self._outputs(y)
            return
        try:
            self._set_txu(fmu, t, x, u, self._ft)
            fmu.get_outputs(t)
        except FMUError:
            self._fail()
            raise
        self._outputs(y)

    def derivative(self, t, x, u, dx):
        if not self.nx:
            return
        fmu = self._running()
        try:
            self._set_txu(fmu, t, x, u)
            fmu.get_derivatives(t)
        except FMUError:
            self._fail()
            raise
        dx[0][:] = fmu.dx

    # ------------------------------------------------------------------ events
    def event_indicators(self, t, x, u, z):
        if not self.n_event_indicators:
            return
        fmu = self._running()
        self._at(fmu, t, x, u, fmu.get_event_indicators)
        z[:] = fmu.z

    def handle_event(self, t, x, u) -> bool:
        fmu = self._running()
        te = fmu.next_event     # a time event the master reaches within rounding of te
        if t < te <= t + 1e-9 * max(1.0, abs(t)):
            t = te
        for dst, i in self._d_pairs:
            dst[...] = u[i]
        changed = self._at(fmu, t, x, u, fmu.handle_event)
        if changed and self.nx:
            x[0][:] = fmu.x
        return changed

    def initialize(self, t0, x, u) -> None:
        """Send every input at t0 (continuous and discrete) in initialization mode, then
        exitInitializationMode, the first event iteration and continuous-time mode (the FMI
        calling sequence); the initial states go into ``x``."""
        fmu = self._running()
        try:
            if self._u_pairs:
                self._inputs(u)
                fmu.set_inputs(t0)
            if self._d_pairs:
                for dst, i in self._d_pairs:
                    dst[...] = u[i]
                fmu.set_discrete_inputs(t0)
            fmu.exit_initialization(t0)
        except FMUError:
            self._fail()
            raise
        if self.nx:
            x[0][:] = fmu.x
        if fmu.terminated is None:   # asked to stop at t0: let output() reach the FMU
            self._y_from_x, self._y_is_x = self._shortcuts

    def next_event_time(self) -> float:
        fmu = self._fmu
        return fmu.next_event if fmu is not None else np.inf

    def step_completed(self, t, x, u) -> bool:
        fmu = self._fmu
        if fmu is None:
            return False
        changed = False
        for i, dst, scratch in self._d_cmp:     # a discrete input changed: ask for an event
            np.not_equal(u[i], dst, out=scratch)
            if scratch.any():
                changed = True
                break
        if self._need_cis and self._at(fmu, t, x, u, fmu.completed_integrator_step):
            changed = True
        return changed
