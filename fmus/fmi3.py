"""FMI 3.0: loading, instantiation and the version-specific calls (over fmpy's ``fmi3``).

``FMI3ModelExchange`` and ``FMI3CoSimulation`` are the two classes ``open_fmu(...)`` builds
for a 3.0 FMU. Inputs and outputs use ``fmi3Get/Set<Type>`` with the number of values (arrays
included; an Enumeration is an Int64). Co-simulation is instantiated without event mode, early
return or intermediate updates; the resource path is the extracted ``resources/`` folder with a
trailing separator (fmpy's ``instantiate``; a plain path, not a URI, so nothing is escaped).
Initialization (``adapter.py``): the start values, fmi3EnterInitializationMode(tolerance, t0,
stop time), the inputs, fmi3ExitInitializationMode. What fmuloop refuses of FMI 3 (clocks, scheduled
execution) is refused when the FMU is loaded (``description.check_supported``).
"""
from __future__ import annotations

import ctypes

import numpy as np

from fmuloop.lagrange import lagrange_weights

from .adapter import FMUInstance
from .co_simulation import CoSimulation
from .model_exchange import ModelExchange


class FMI3(FMUInstance):
    """What FMI 3.0 instances share."""

    fmi_version = "3.0"
    _prefix = "fmi3"
    _fmpy = ("fmpy.fmi3", "FMU3Model", "FMU3Slave", "platform_tuple")

    def _instantiate(self) -> None:
        def log3(env, status, category, message):
            self._logger(status, message)
        if self.kind == "me":
            self._call("instantiate", False, False, log3)
        else:   # visible, loggingOn, eventModeUsed, earlyReturnAllowed, logMessage[, ...]
            self._call("instantiate", False, False, False, False, log3,
                       *self._intermediate_update())

    def _enter_initialization_mode(self, t0, stop_time, tolerance) -> None:
        """fmi3EnterInitializationMode takes what FMI 2 gave fmi2SetupExperiment (FMI 3.0,
        4.2.4); the start values were set before it, in the Instantiated state."""
        self._call("enterInitializationMode", tolerance, t0, stop_time, t=t0)

    def _intermediate_update(self) -> tuple:
        """Co-simulation: fmpy's (intermediateUpdate, requiredIntermediateVariables)."""
        return ()

    def _io_args(self, vr, nvr: int, cbuf, n: int) -> tuple:
        return (self.c, vr, ctypes.c_size_t(nvr), cbuf, ctypes.c_size_t(n))


class FMI3ModelExchange(ModelExchange, FMI3):
    _derivatives = "GetContinuousStateDerivatives"
    _bool = ctypes.c_bool
    _event_update = "updateDiscreteStates"


class FMI3CoSimulation(CoSimulation, FMI3):
    _STATE = ("GetFMUState", "SetFMUState", "FreeFMUState")
    #: the input variables (scalar Float64) set at intermediate updates (before ``open``)
    interpolate_vrs: tuple = ()

    def _intermediate_update(self) -> tuple:
        if not self.interpolate:
            return ()

        def update(env, t, set_requested, get_allowed, finished, can_return, early, when):
            if not set_requested or self._callback_error is not None:
                return
            try:                   # an exception must not cross the C frame: kept, raised
                nodes = self.input_polynomial                         # after the doStep
                if nodes is None:
                    np.multiply(self.du, t - self._tc, out=self._u_at)
                    self._u_at += self.u
                else:
                    w = lagrange_weights((t - self._tc) / self._hc, len(nodes))
                    np.dot(w, nodes, out=self._u_at)
                st = self._f_set_at(*self._at_args)
                if st > 1:
                    self._check("fmi3SetFloat64", st, t)
            except BaseException as err:  # noqa: BLE001
                self._callback_error = err
        return update, list(self.interpolate_vrs)

    def _bind_interpolation(self) -> None:
        n = len(self.interpolate_vrs)
        buf = (ctypes.c_double * n)()
        self._u_at = np.frombuffer(buf, dtype=np.float64)
        self._at_args = (self.c, (ctypes.c_uint * n)(*self.interpolate_vrs), ctypes.c_size_t(n),
                         buf, ctypes.c_size_t(n))
        self._f_set_at = self._raw("SetFloat64")

    def _bind_step(self) -> None:
        self._true = ctypes.c_bool(True)
        self._b_evt, self._b_term = ctypes.c_bool(), ctypes.c_bool()
        self._b_early, self._d_last = ctypes.c_bool(), ctypes.c_double()
        self._r_evt, self._r_term = ctypes.byref(self._b_evt), ctypes.byref(self._b_term)
        self._r_early, self._r_last = ctypes.byref(self._b_early), ctypes.byref(self._d_last)

    def do_step(self, t: float, h: float) -> None:
        st = self._f_step(self.c, _c_double(t), _c_double(h), self._true, self._r_evt,
                          self._r_term, self._r_early, self._r_last)
        if st == 2:
            raise self._discarded(t, h)
        if st > 1:
            self._check("fmi3DoStep", st, t)
        if self._b_term.value:
            raise self._terminate(self._d_last.value)
        if self._b_early.value:
            raise self.error(f"returned early at t = {self._d_last.value:.9g} although early "
                             "return was not allowed (fmuloop does not support early return)",
                             function="fmi3DoStep", t=t)


_c_double = ctypes.c_double
CLASSES = {"me": FMI3ModelExchange, "cs": FMI3CoSimulation}
