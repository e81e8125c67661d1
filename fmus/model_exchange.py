"""Model-exchange calls of an ``FMUInstance``, the same for FMI 2.0 and 3.0.

The version classes (``fmi2.py``, ``fmi3.py``) give the derivatives function name, the C
boolean type and the event-update method; everything here is version-free. The master owns
time and states: ``set_time``/``set_states`` before ``get_derivatives``/``get_outputs``;
``handle_event`` runs the FMI event loop (``enterEventMode``, the discrete inputs, the event
iteration until converged, ``enterContinuousTimeMode``). A ``terminateSimulation`` from the event
update or from ``completedIntegratorStep`` raises ``TerminationRequested`` after ``freeze`` (the
derivatives then read zero and the outputs keep their last values). An FMU with no continuous
states is never asked for states, derivatives or nominals, one with no event indicators never
for them (``_no_state_calls``).
"""
from __future__ import annotations

import ctypes
import math

import numpy as np

from fmuloop.errors import TerminationRequested

from .adapter import FMUInstance, _nothing


class ModelExchange(FMUInstance):
    """The model-exchange half of an FMU instance (combined with a version class)."""

    kind = "me"
    #: role -> function name without the fmi2/fmi3 prefix (``der``: the version's name)
    _ME_NAMES = {"time": "SetTime", "setx": "SetContinuousStates", "getx": "GetContinuousStates",
                 "ind": "GetEventIndicators", "cis": "CompletedIntegratorStep"}
    _derivatives = ""                # fmi2GetDerivatives / fmi3GetContinuousStateDerivatives
    _bool = ctypes.c_int
    _event_update = ""               # fmpy's newDiscreteStates / updateDiscreteStates
    _HOT = FMUInstance._HOT + ("set_time", "set_states", "get_states", "get_derivatives",
                               "get_event_indicators", "completed_integrator_step",
                               "set_discrete_inputs")

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.nx = int(self.md.numberOfContinuousStates)
        self.nz = int(self.md.numberOfEventIndicators)
        self._t_set = math.nan

    def _bind(self) -> None:
        raw, n = self._raw, {**self._ME_NAMES, "der": self._derivatives}
        self._f_time, self._f_setx, self._f_getx = raw(n["time"]), raw(n["setx"]), raw(n["getx"])
        self._f_der, self._f_ind, self._f_cis = raw(n["der"]), raw(n["ind"]), raw(n["cis"])
        self._names = {k: self._prefix + v for k, v in n.items()}
        self._true = self._bool(True)
        self._b_enter, self._b_stop = self._bool(), self._bool()
        self._r_enter, self._r_stop = ctypes.byref(self._b_enter), ctypes.byref(self._b_stop)
        self.x, self._cx = _buffer(self.nx)
        self.dx, self._cdx = _buffer(self.nx)
        self.z, self._cz = _buffer(self.nz)
        self._cnx, self._cnz = ctypes.c_size_t(self.nx), ctypes.c_size_t(self.nz)
        self._no_state_calls()

    def _no_state_calls(self) -> None:
        """An FMU without continuous states (or event indicators) is never asked for them:
        get/setContinuousStates and the derivatives with nx = 0 (getEventIndicators with
        nz = 0) are no-ops here, as in fmpy (FMI 3 FMUs may refuse nx = 0: 'Invalid argument')."""
        if not self.nx:
            self.set_states = self.get_states = self.get_derivatives = _nothing
        if not self.nz:
            self.get_event_indicators = _nothing

    def enter_initialization(self, start_values: dict | None = None, t0: float = 0.0,
                             stop_time: float | None = None,
                             tolerance: float | None = None) -> None:
        """As ``FMUInstance.enter_initialization``; until ``exit_initialization`` time and
        states are not sent (fmi*SetTime and SetContinuousStates are not allowed in
        initialization mode), inputs may be set and outputs read."""
        super().enter_initialization(start_values, t0, stop_time, tolerance)
        self.set_time = self.set_states = _nothing

    def exit_initialization(self, t0: float = 0.0) -> None:
        """exitInitializationMode, the first event iteration, enterContinuousTimeMode; the
        states are then in ``x``. A termination request here is deferred to the first
        ``get_outputs`` (the master then ends the run at t0)."""
        self.__dict__.pop("set_time", None)
        self.__dict__.pop("set_states", None)
        self._no_state_calls()
        super().exit_initialization(t0)
        try:
            self.event_iteration(t0)
        except TerminationRequested as req:
            self.get_states(t0)
            self.freeze(req)
            self.defer(req)
            return
        self._call("enterContinuousTimeMode", t=t0)
        self.get_states(t0)

    # ------------------------------------------------------------------ hot path
    def set_time(self, t: float) -> None:
        """fmi*SetTime, skipped when ``t`` is the time last set (only setTime changes it)."""
        if t == self._t_set:
            return
        st = self._f_time(self.c, _c_double(t))
        if st > 1:
            self._check(self._names["time"], st, t)
        self._t_set = t

    def set_states(self, t: float) -> None:
        """Send ``x`` to the FMU."""
        st = self._f_setx(self.c, self._cx, self._cnx)
        if st > 1:
            self._check(self._names["setx"], st, t)

    def get_states(self, t: float) -> None:
        """Read the FMU's continuous states into ``x``."""
        st = self._f_getx(self.c, self._cx, self._cnx)
        if st > 1:
            self._check(self._names["getx"], st, t)

    def get_derivatives(self, t: float) -> None:
        st = self._f_der(self.c, self._cdx, self._cnx)
        if st > 1:
            self._check(self._names["der"], st, t)

    def get_event_indicators(self, t: float) -> None:
        st = self._f_ind(self.c, self._cz, self._cnz)
        if st > 1:
            self._check(self._names["ind"], st, t)

    # ------------------------------------------------------------------ events
    def event_iteration(self, t: float) -> bool:
        """The event update until converged. Returns whether the continuous states changed;
        updates ``next_event``; a termination request raises ``TerminationRequested``."""
        changed = False
        fname = self._event_update
        for _ in range(1000):
            need, terminate, _nominals, values, defined, t_next = self._call(fname, t=t)
            changed = changed or bool(values)
            if terminate:
                raise self.termination(fname, t)
            if not need:
                break
        else:
            raise self.error("the event iteration did not converge in 1000 iterations",
                             function=fname, t=t)
        self.next_event = float(t_next) if defined else math.inf
        return changed

    def handle_event(self, t: float) -> bool:
        """enterEventMode, the discrete inputs (``u_discrete``), event iteration,
        enterContinuousTimeMode; if the states changed, reads them into ``x`` and returns
        True. Time, states and continuous inputs must be set before."""
        self._call("enterEventMode", t=t)
        self.set_discrete_inputs(t)
        try:
            changed = self.event_iteration(t)
        except TerminationRequested as req:
            self.get_states(t)
            self.freeze(req)
            raise
        self._call("enterContinuousTimeMode", t=t)
        if changed:
            self.get_states(t)
        return changed

    def completed_integrator_step(self, t: float) -> bool:
        """fmi*CompletedIntegratorStep (time and states set before); True: enter event mode."""
        st = self._f_cis(self.c, self._true, self._r_enter, self._r_stop)
        if st > 1:
            self._check(self._names["cis"], st, t)
        if self._b_stop.value:
            req = self.termination(self._names["cis"], t)
            self.freeze(req)
            raise req
        return bool(self._b_enter.value)

    def freeze(self, req: TerminationRequested) -> None:
        """As ``FMUInstance.freeze``; the derivatives read zero from now on (the states hold)."""
        self.dx[:] = 0.0
        super().freeze(req)
        self.handle_event = lambda t: False


_c_double = ctypes.c_double


def _buffer(n: int):
    """A float64 numpy array and a ctypes array sharing its memory."""
    c = (ctypes.c_double * max(n, 1))()
    return np.frombuffer(c, dtype=np.float64)[:n], c

