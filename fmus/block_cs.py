"""The per-step methods of a co-simulation ``fmu`` block (a sampled block stepped by doStep).

At each hit t_k the output is the FMU's output at t_k; ``update`` sends u(t_k) and calls
doStep(t_k, step); ``initialize`` sends u(t0) in initialization mode and leaves it (FMI 2:
setupExperiment, start values, enterInitializationMode happened in ``start``). When doStep
reports that the FMU asks to end the simulation, the block holds the outputs the FMU had then
and the request reaches the master in the next pass (the row of the next communication point
is the last one).

The communication step is constant: doStep(t_k, step) at t_k = t0 + k*step, never a shorter
one, and no step that would end past the run's stop time (a run that does not end on a
communication point holds the outputs of the last one, as every sampled block does). An FMU
that declares ``canHandleVariableCommunicationStepSize="false"`` could not take the short last
step that would reach such a stop time, so a diagram whose run is not a whole number of its
steps is refused (``set_grid``), as fmpy stops such an FMU at its last whole step.
"""
from __future__ import annotations

import math

from fmuloop.errors import FMUError, TerminationRequested

from .port_map import FMUPortBlock


class CoSimulationFMU(FMUPortBlock, abstract=True):
    """Co-simulation: see ``FMUBlock`` for the documentation of the block type."""

    nx = 0
    n_event_indicators = 0
    has_events = False

    def _setup_kind(self, step) -> None:
        self.states = {}
        self.inherit_sample_period, self.sample_period = False, None
        if step is not None:
            step = float(step)
            if not (step > 0 and math.isfinite(step)):
                raise self.param_error("step", f"must be a positive number of seconds, got {step}")
            self.sample_period = step
        else:
            self.inherit_sample_period = True

    #: the runner calls ``set_grid`` with the simulation's step and times at construction
    uses_grid_step = True

    def set_grid(self, step: float, t0: float, t1: float) -> None:
        """Refuse a run that does not end on a communication point for an FMU that cannot
        vary its communication step (``canHandleVariableCommunicationStepSize="false"``)."""
        h = float(self.sample_period or step)
        if self.md.coSimulation.canHandleVariableCommunicationStepSize:
            return
        n = (t1 - t0) / h
        if abs(n - round(n)) > 1e-9 * max(1.0, n):
            k = math.floor(n + 1e-9)
            raise self.param_error("step", f"= {h:g} s: the run from {t0:g} s to {t1:g} s is not "
                                           f"a whole number of communication steps, and "
                                           f"{self.path.name} declares canHandleVariable"
                                           "CommunicationStepSize=\"false\" (it cannot take a "
                                           f"last step of {t1 - t0 - k * h:.6g} s); make "
                                           f"stop_time {t0 + k * h:g} or {t0 + (k + 1) * h:g} s")

    def start(self, t0, rng):
        if self.sample_period is None:
            raise self.param_error("step", "is not set and was not inherited from simulation.step")
        self._h = self.sample_period
        # no doStep past the stop time (a step ending there is within rounding of it)
        self._t_last = (math.inf if self.stop_time is None
                        else self.stop_time + 1e-9 * max(1.0, abs(self.stop_time)))
        return super().start(t0, rng)

    def output(self, t, x, u, y):
        fmu = self._running()
        try:
            if self._ft:
                self._inputs(u)
                fmu.set_inputs(t)
            fmu.get_outputs(t)
        except FMUError:
            self._fail()
            raise
        self._outputs(y)

    def initialize(self, t0, x, u) -> None:
        """Send the inputs at t0 in initialization mode, then exitInitializationMode (the
        FMI calling sequence); the outputs at t0 are read after it."""
        fmu = self._running()
        try:
            if self._u_pairs:
                self._inputs(u)
                fmu.set_inputs(t0)
            fmu.exit_initialization(t0)
        except FMUError:
            self._fail()
            raise

    def update(self, t, x, u):
        fmu = self._running()
        if t + self._h > self._t_last:    # it would end past the stop time: nothing to see
            return
        try:
            if self._u_pairs:
                self._inputs(u)
                fmu.set_inputs(t)
            fmu.do_step(t, self._h)
        except TerminationRequested as req:
            fmu.defer(req)
        except FMUError:
            self._fail()
            raise
