"""What the ``fmu`` block does with a status its compiled kernel returned (kernels.py): the
same as its Python method would have done at that call (``Block.kernel_status``).

A failed FMI call raises the ``FMUError`` the adapter's status check raises for it (the
function, the status, the time and the FMU's last messages, which it logged during the
compiled call) and frees the instance; a co-simulation step after which the FMU asks to end
the simulation defers the request as ``update`` does (the FMU is frozen: the kernels stop
calling it, the next output raises the request); ``PYTHON`` runs the Python method for the
call (typed inputs that need Python's check and message, a frozen FMU).
"""
from __future__ import annotations

from fmuloop.errors import FMUError, SolverError, TerminationRequested

from . import kernels as K


def kernel_status(block, method: str, status: int, t: float, views: tuple) -> None:
    role, group, st = K.decode(status)
    if role == K.PYTHON:
        getattr(block, method)(t, *views)
        return
    fmu = block._running()
    try:
        _raise(block, fmu, role, group, st, t)
    except TerminationRequested as req:
        if method != "update":
            raise
        fmu.defer(req)
        block._kernel_work().state[K.FROZEN] = 1
        return
    except FMUError:
        block._fail()
        raise
    raise SolverError(f"block {block.name!r}: its compiled {method} kernel reported "
                      f"{status:#x} at t = {t:.6g} s, which its FMU does not")


def _raise(block, fmu, role: int, group: int, st: int, t: float) -> None:
    """Raise what the adapter raises for this failure (returns for a status it lets pass)."""
    names = getattr(fmu, "_names", {})
    h = getattr(block, "_h", 0.0)
    if role in (K.SET_TIME, K.SET_X, K.GET_DER, K.GET_Z, K.CIS):
        key = {K.SET_TIME: "time", K.SET_X: "setx", K.GET_DER: "der", K.GET_Z: "ind",
               K.CIS: "cis"}[role]
        fmu._check(names[key], st, t)
    elif role == K.SET_INPUTS:
        fmu._check(fmu._set_calls[group][2], st, t)
    elif role == K.GET_OUTPUTS:
        fmu._check(fmu._get_calls[group][2], st, t)
    elif role == K.TERMINATE:                   # CompletedIntegratorStep: terminateSimulation
        req = fmu.termination(names["cis"], t)
        fmu.freeze(req)
        raise req
    elif role == K.DO_STEP:
        fmu._check(fmu._step_name, st, t)
    elif role == K.STEP_DISCARD:
        raise fmu._stopped(t, h) if fmu.fmi_version == "2.0" else fmu._discarded(t, h)
    elif role == K.STEP_TERMINATE:
        raise fmu._terminate(float(block._kernel_work().tlast[0]))
    elif role == K.STEP_EARLY:
        last = float(block._kernel_work().tlast[0])
        raise fmu.error(f"returned early at t = {last:.9g} although early return was not "
                        "allowed (fmuloop does not support early return)",
                        function="fmi3DoStep", t=t)
