"""Co-simulation calls of an ``FMUInstance``: ``do_step`` and what it reports, saving and
restoring the FMU state, and inputs interpolated over a step.

The version classes implement ``do_step`` (FMI 2.0 and 3.0 report a refused or shortened step
differently); the shared part is here. A step the FMU discards raises ``FMUError`` with the
remedy; a step after which the FMU asks to end the simulation (FMI 2.0: ``fmi2Discard`` with
``fmi2Terminated``; FMI 3.0: ``terminateSimulation``) raises ``TerminationRequested`` at the FMU's
last successful time, after ``freeze`` (outputs read at that time, then held; no more steps).

``save_state`` / ``restore_state`` (FMI 2.0 ``fmi2GetFMUstate``/``fmi2SetFMUstate``, FMI 3.0
``fmi3GetFMUState``/``fmi3SetFMUState``, for FMUs with ``canGetAndSetFMUstate``) keep one state
buffer, overwritten at each save and freed with the instance. With ``interpolate`` set before
``open``, ``do_step_interpolated`` moves the inputs over the step as ``u + du (t - t_c)``: FMI
2.0 sends ``du`` with ``fmi2SetRealInputDerivatives`` (``canInterpolateInputs``); FMI 3.0 has
no input derivatives for co-simulation, so the FMU is instantiated with an intermediate-update
callback that sets the inputs at every time the FMU asks (``providesIntermediateUpdate``;
section 4.2.2 of the standard: the importer evaluates the polynomial).
"""
from __future__ import annotations

import ctypes

import numpy as np

from fmuloop.errors import FMUError, TerminationRequested

from .adapter import FMUInstance


class CoSimulation(FMUInstance):
    """The co-simulation half of an FMU instance (combined with a version class)."""

    kind = "cs"
    nx = nz = 0
    _HOT = FMUInstance._HOT + ("do_step",)
    #: the state functions without prefix: get, set, free (FMI 3 spells FMUState)
    _STATE = ("GetFMUstate", "SetFMUstate", "FreeFMUstate")
    #: set before ``open``: the inputs move over each step (``do_step_interpolated``)
    interpolate = False
    _state_fns: tuple | None = None       # bound at the first save_state
    #: FMI 3 (intermediate update): the inputs at the communication points t_c+2-k, ...,
    #: t_c + h (k rows, the order of ``u``): the step follows their polynomial instead of
    #: ``u + du (t - t_c)`` (``core/lagrange.py``); None: the line
    input_polynomial: np.ndarray | None = None

    def _bind(self) -> None:
        self._f_step = self._raw("DoStep")
        self._step_name = self._prefix + "DoStep"
        self._bind_step()
        self._fmu_state = ctypes.c_void_p()
        self._state_fns = None
        self._tc = 0.0
        self._callback_error: BaseException | None = None

    # ------------------------------------------------------------------ FMU state
    def save_state(self, t: float) -> None:
        """Keep the FMU's state (overwriting the one kept before)."""
        if self._state_fns is None:
            self._state_fns = tuple(self._raw(n) for n in self._STATE)
        st = self._state_fns[0](self.c, ctypes.byref(self._fmu_state))
        if st > 1:
            self._check(self._prefix + self._STATE[0], st, t)

    def restore_state(self, t: float) -> None:
        """Set the FMU back to the state ``save_state`` kept."""
        st = self._state_fns[1](self.c, self._fmu_state)
        if st > 1:
            self._check(self._prefix + self._STATE[1], st, t)

    def close(self) -> None:
        if self._state_fns is not None and self._fmu_state.value and self.fmu is not None \
                and self.instantiated and self.broken is None:
            try:
                self._state_fns[2](self.c, ctypes.byref(self._fmu_state))
            except Exception:  # noqa: BLE001 - still free the instance
                pass
        self._state_fns = None
        super().close()

    # ------------------------------------------------------------------ interpolated inputs
    def prepare_interpolation(self) -> None:
        """After ``prepare_io``: ``du``, the inputs' derivatives (float64, the order of
        ``u``), sent with every ``do_step_interpolated``."""
        self.du = np.zeros(self.u.size)
        self._bind_interpolation()

    def _bind_interpolation(self) -> None:
        """Version-specific: the calls that move the inputs."""

    def _send_derivatives(self, t: float) -> None:
        """Version-specific: hand ``du`` to the FMU before the step (FMI 2.0)."""

    def do_step_interpolated(self, t: float, h: float) -> None:
        """``do_step`` with the inputs ``u + du (s - t)`` (or ``input_polynomial``) at the
        FMU's times ``s``."""
        self._tc, self._hc = t, h
        self._send_derivatives(t)
        self.do_step(t, h)
        err, self._callback_error = self._callback_error, None
        if err is not None:
            raise self.error(f"setting the interpolated inputs failed: {err}",
                             function=self._step_name, t=t) from err

    def _bind_step(self) -> None:
        """Version-specific ctypes arguments of doStep."""

    def do_step(self, t: float, h: float) -> None:
        raise NotImplementedError

    def _discarded(self, t: float, h: float) -> FMUError:
        return self.error(f"the FMU discarded the communication step [{t:.9g}, {t + h:.9g}] "
                          "(it could not complete it); try a smaller `step`",
                          function=self._step_name, status="discard", t=t)

    def _terminate(self, t_last: float) -> TerminationRequested:
        req = self.termination(self._step_name, t_last)
        self.freeze(req)
        return req
