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

With ``interpolate_inputs`` the inputs move over the step, u(t_k) + du (t - t_k): ``update``
(the one-step scheme) extrapolates with the backward difference du = (u(t_k) - u(t_k-1)) / step
(zero at the first step); ``step_toward`` (iterative coupling, ``runner/engine/
iterative_coupling.py``) interpolates to the inputs at the end of the step that the master
iterates, or (``coupling_order`` 2, 3, FMUs that take their inputs at their own times: FMI 3
intermediate update) follows the polynomial through the past communication points too.
``save_state`` / ``restore_state`` let that master repeat a step.
"""
from __future__ import annotations

import math

import numpy as np

from fmuloop.blocks.base import Kernels
from fmuloop.errors import FMUError, TerminationRequested

from . import kernels as K
from .port_map import FMUPortBlock


class CoSimulationFMU(FMUPortBlock, abstract=True):
    """Co-simulation: see ``FMUBlock`` for the documentation of the block type."""

    nx = 0
    n_event_indicators = 0
    has_events = False
    #: the same calls from compiled code (kernels.py)
    kernels = Kernels(output=K.fmu_cs_output, update=K.fmu_cs_update)
    #: a co-simulation FMU: the iterative-coupling master repeats its steps
    co_simulation = True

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
        if self.interpolate_inputs:
            self._check_interpolation()
            # the interpolated doStep (input derivatives) runs in Python from the loop
            self.kernels = Kernels(output=K.fmu_cs_output)

    def _check_interpolation(self) -> None:
        cs, three = self.md.coSimulation, self.fmi_version == "3.0"
        able = cs.providesIntermediateUpdate if three else cs.canInterpolateInputs
        if not able:
            flag = "providesIntermediateUpdate" if three else "canInterpolateInputs"
            raise self.param_error("interpolate_inputs", f"{self.path.name} does not declare "
                                                         f"{flag}; it can only hold its inputs")
        bad = [v.name for v in self._in_vars if v.type not in ("Real", "Float64") or v.shape
               or v.variability != "continuous"]
        if bad:
            raise self.param_error("interpolate_inputs", f"interpolates continuous Real/Float64 "
                                                         f"scalar inputs only, not "
                                                         f"{', '.join(bad)}")

    def can_roll_back(self) -> bool:
        """Whether the FMU declares ``canGetAndSetFMUstate`` (a step can be repeated)."""
        return bool(self.md.coSimulation.canGetAndSetFMUstate)

    def _configure(self, fmu) -> None:
        if self.interpolate_inputs:
            fmu.interpolate = True
            fmu.interpolate_vrs = tuple(v.valueReference for v in self._in_vars)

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
        self._u_last = None
        out = super().start(t0, rng)
        if self.interpolate_inputs:
            self._fmu.prepare_interpolation()
        return out

    def _kernel_options(self) -> dict:
        return {"h": self._h, "t_last": self._t_last}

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
        u_end = None
        if self.interpolate_inputs:            # extrapolate: the slope of the last step
            u_last, self._u_last = self._u_last, tuple(v.copy() for v in u)
            if u_last is not None:
                u_end = tuple(2.0 * a - b for a, b in zip(u, u_last))
        self.step_toward(t, u, u_end)

    # ------------------------------------------------------------------ iterative coupling
    def input_degree(self, order: int) -> int:
        """The degree of the polynomial the interpolated inputs can follow over a step: any
        (FMI 3: set at the FMU's own times), else 1 (FMI 2: first input derivatives)."""
        return order if self.fmi_version == "3.0" else 1

    def step_toward(self, t, u, u_end, u_past=()) -> None:
        """doStep(t, step) from the inputs ``u`` (tuple per port, at t): held, or with
        ``interpolate_inputs`` moving linearly to ``u_end`` at t + step (None: held), or
        where the FMU takes it on the polynomial through ``u_past`` (the inputs at the
        communication points before t, oldest first), ``u`` and ``u_end``."""
        fmu = self._running()
        if t + self._h > self._t_last:    # it would end past the stop time: nothing to see
            return
        try:
            if self._u_pairs:
                if self.interpolate_inputs:
                    if u_end is None:
                        fmu.du[:] = 0.0
                    else:
                        self._inputs(u_end)
                        np.copyto(fmu.du, fmu.u)
                    nodes = None
                    if u_end is not None and u_past and self.input_degree(2) > 1:
                        nodes = np.empty((len(u_past) + 2, fmu.u.size))
                        nodes[-1] = fmu.u
                        for row, past in zip(nodes, u_past):
                            self._inputs(past)
                            row[:] = fmu.u
                    self._inputs(u)
                    if u_end is not None:
                        fmu.du -= fmu.u
                        fmu.du /= self._h
                    if nodes is not None:
                        nodes[-2] = fmu.u
                    fmu.input_polynomial = nodes
                else:
                    self._inputs(u)
                fmu.set_inputs(t)
            if self.interpolate_inputs:
                fmu.do_step_interpolated(t, self._h)
            else:
                fmu.do_step(t, self._h)
        except TerminationRequested as req:
            fmu.defer(req)
        except FMUError:
            self._fail()
            raise

    def peek_outputs(self, t, y) -> None:
        """The FMU's outputs now (after a step) into the views ``y`` (tuple per port)."""
        fmu = self._running()
        try:
            fmu.get_outputs(t)
        except FMUError:
            self._fail()
            raise
        self._outputs(y)

    def save_state(self, t) -> None:
        """Keep the FMU's state, to repeat the next step from it."""
        self._state_at = t
        try:
            self._running().save_state(t)
        except FMUError:
            self._fail()
            raise

    def restore_state(self, t) -> None:
        """Back to the state ``save_state`` kept."""
        try:
            self._running().restore_state(t)
        except FMUError:
            self._fail()
            raise
