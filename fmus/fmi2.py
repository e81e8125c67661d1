"""FMI 2.0: loading, instantiation and the version-specific calls (over fmpy's ``fmi2``).

``FMI2ModelExchange`` and ``FMI2CoSimulation`` are the two classes ``open_fmu(...)`` builds
for a 2.0 FMU. Inputs and outputs use ``fmi2Get/SetReal|Integer|Boolean`` (an Enumeration is an
Integer). The resource location passed to ``fmi2Instantiate`` is the file URI of the extracted
``resources/`` folder (fmpy's ``instantiate``: ``Path.as_uri()``, so spaces, ``%``, ``#`` and
non-ASCII characters are percent-encoded, as RFC 3986 and FMI 2.0 section 2.1.7 ask).
Initialization (``adapter.py``): fmi2SetupExperiment(tolerance, t0, stop time), the start
values, fmi2EnterInitializationMode, the inputs, fmi2ExitInitializationMode.
"""
from __future__ import annotations

import ctypes
import itertools
import weakref

from .adapter import FMUInstance
from .co_simulation import CoSimulation
from .model_exchange import ModelExchange

_FMI2_TERMINATED = 3        # fmi2StatusKind fmi2Terminated
_FMI2_LAST_TIME = 2         # fmi2LastSuccessfulTime

#: the one logger callback of the process (FMI 2 only), and the instances it forwards to
_LOGGER: list = []
_INSTANCES: "weakref.WeakValueDictionary[int, FMI2]" = weakref.WeakValueDictionary()
_NEXT_KEY = itertools.count(1)


def _install_logger(cb) -> None:
    """Give ``cb`` the process-wide fmi2CallbackLogger, formatted by fmpy's native proxy.

    fmpy's proxy (``fmpy.logging.addLoggerProxy``) keeps the Python logger it forwards to in
    ONE static variable of its C library, shared by every FMU of the process, fmpy's own
    included. A logger per instance left that variable pointing at a freed callback once the
    instance was gone, and the next message of any FMU (an ``fmpy.simulate_fmu`` after a run,
    in a notebook or a test session) jumped there: a segmentation fault. So the process has
    one immortal callback, installed again at every instantiation (an fmpy call in between may
    have replaced it), that finds the instance by its ``componentEnvironment`` key and hands
    messages of unknown origin to fmpy's own printer.
    """
    from fmpy.fmi2 import fmi2CallbackLoggerTYPE
    if not _LOGGER:
        _LOGGER.append(fmi2CallbackLoggerTYPE(_dispatch))
    cb.logger = _LOGGER[0]
    try:
        from fmpy.logging import addLoggerProxy  # formats the variadic message in C
        addLoggerProxy(ctypes.byref(cb))
    except Exception:  # noqa: BLE001 - without the proxy messages stay unformatted
        pass


def _register_logger(instance) -> ctypes.c_void_p:
    key = next(_NEXT_KEY)
    _INSTANCES[key] = instance
    return ctypes.c_void_p(key)


def _dispatch(env, inst, status, category, message) -> None:
    target = _INSTANCES.get(env) if env else None
    if target is not None:
        target._logger(status, message)
    else:                                   # an FMU that fmpy runs itself: fmpy's printer
        from fmpy.fmi2 import printLogMessage
        printLogMessage(env, inst, status, category, message)


class FMI2(FMUInstance):
    """What FMI 2.0 instances share."""

    fmi_version = "2.0"
    _prefix = "fmi2"
    _fmpy = ("fmpy.fmi2", "FMU2Model", "FMU2Slave", "platform")

    def _instantiate(self) -> None:
        from fmpy import calloc, free
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions)
        cb = fmi2CallbackFunctions()
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        cb.componentEnvironment = _register_logger(self)
        _install_logger(cb)
        self._callbacks = cb  # keep alive
        self._call("instantiate", False, cb, False)

    def _setup_experiment(self, t0, stop_time, tolerance) -> None:
        """fmi2SetupExperiment right after fmi2Instantiate and before any start value (FMI 2.0,
        3.2.3: "Instantiated" state; some exporters, 20-sim, reset parameters here)."""
        self._call("setupExperiment", tolerance, t0, stop_time, t=t0)

    def _enter_initialization_mode(self, t0, stop_time, tolerance) -> None:
        self._call("enterInitializationMode", t=t0)

    def _io_args(self, vr, nvr: int, cbuf, n: int) -> tuple:
        return (self.c, vr, ctypes.c_size_t(nvr), cbuf)


class FMI2ModelExchange(ModelExchange, FMI2):
    _derivatives = "GetDerivatives"
    _bool = ctypes.c_int
    _event_update = "newDiscreteStates"


class FMI2CoSimulation(CoSimulation, FMI2):
    def _bind_interpolation(self) -> None:
        vrs = self._iv.groups[0][1] if self._iv.groups else []   # Real inputs only (block_cs)
        n = len(vrs)
        self._d_args = (self.c, (ctypes.c_uint * n)(*vrs), ctypes.c_size_t(n),
                        (ctypes.c_int * n)(*([1] * n)),
                        self.du.ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
        self._f_derivs = self._raw("SetRealInputDerivatives")

    def _send_derivatives(self, t: float) -> None:
        st = self._f_derivs(*self._d_args)
        if st > 1:
            self._check("fmi2SetRealInputDerivatives", st, t)

    def _bind_step(self) -> None:
        self._true = ctypes.c_int(1)
        self._f_bstatus = self._raw("GetBooleanStatus")
        self._f_rstatus = self._raw("GetRealStatus")
        self._b_status, self._d_status = ctypes.c_int(), ctypes.c_double()

    def do_step(self, t: float, h: float) -> None:
        st = self._f_step(self.c, _c_double(t), _c_double(h), self._true)
        if st == 2:   # fmi2Discard: the slave could not complete the step, or it wants to stop
            raise self._stopped(t, h)
        if st > 1:
            self._check("fmi2DoStep", st, t)

    def _stopped(self, t: float, h: float):
        """After fmi2Discard: a termination request (fmi2Terminated) or a refused step."""
        st = self._f_bstatus(self.c, _FMI2_TERMINATED, ctypes.byref(self._b_status))
        if st <= 1 and self._b_status.value:
            st = self._f_rstatus(self.c, _FMI2_LAST_TIME, ctypes.byref(self._d_status))
            t_last = self._d_status.value if st <= 1 else t + h
            return self._terminate(t_last)
        return self._discarded(t, h)


_c_double = ctypes.c_double
CLASSES = {"me": FMI2ModelExchange, "cs": FMI2CoSimulation}
