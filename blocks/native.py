"""Native code from kernels: C functions called through their addresses, and numbers read and
written at addresses, for blocks that drive foreign code (the ``fmu`` block's kernels).

* ``call_<sig>(fn, *args)`` calls the C function at address ``fn`` and returns its C ``int``
  result (an FMI status). ``sig`` gives the arguments in order: ``p`` one passed in an integer
  register (a pointer, ``size_t``, ``int`` or ``bool``; given as a Python int: an address, a
  count, 0/1), ``d`` a ``double``. Addresses are data: a kernel gets them in its parameters,
  so one compiled loop serves any library and any instance.
* ``load_number(addr, code, i)`` reads element ``i`` of the C array of type ``code`` at
  ``addr`` as a float; ``store_number(addr, code, i, value)`` writes a float into it
  (converted as C converts; the caller checks the range). ``CODES`` names the types.

The forms here run in CPython (ctypes: slow, for tests and ``Block.evaluate``); the compiled
forms are one indirect call and one load or store each (``runner/engine/compiled/
numba_internals.py``), registered by jit.py as the array operations of kernelops.py are.
Nothing here imports numba.
"""
from __future__ import annotations

import ctypes

#: the C types of ``load_number`` / ``store_number`` by code
CODES = {"f64": 0, "f32": 1, "i8": 2, "u8": 3, "i16": 4, "u16": 5, "i32": 6, "u32": 7,
         "i64": 8, "u64": 9, "bool": 10}
CTYPES = (ctypes.c_double, ctypes.c_float, ctypes.c_int8, ctypes.c_uint8, ctypes.c_int16,
          ctypes.c_uint16, ctypes.c_int32, ctypes.c_uint32, ctypes.c_int64, ctypes.c_uint64,
          ctypes.c_bool)

_PROTOTYPES: dict[str, object] = {}


def _prototype(sig: str):
    if sig not in _PROTOTYPES:
        _PROTOTYPES[sig] = ctypes.CFUNCTYPE(
            ctypes.c_int, *[ctypes.c_double if c == "d" else ctypes.c_int64 for c in sig])
    return _PROTOTYPES[sig]


def _call(sig: str, fn: int, args) -> int:
    return int(_prototype(sig)(fn)(*args))


def call_pd(fn, a, b) -> int:
    """fn(a, (double) b), e.g. fmi2SetTime(instance, t)."""
    return _call("pd", fn, (a, b))


def call_ppp(fn, a, b, c) -> int:
    """fn(a, b, c), e.g. fmi2SetContinuousStates(instance, x, nx)."""
    return _call("ppp", fn, (a, b, c))


def call_pppp(fn, a, b, c, d) -> int:
    """fn(a, b, c, d), e.g. fmi2SetReal(instance, vr, nvr, values)."""
    return _call("pppp", fn, (a, b, c, d))


def call_ppppp(fn, a, b, c, d, e) -> int:
    """fn(a, b, c, d, e), e.g. fmi3SetFloat64(instance, vr, nvr, values, nvalues)."""
    return _call("ppppp", fn, (a, b, c, d, e))


def call_pddp(fn, a, b, c, d) -> int:
    """fn(a, (double) b, (double) c, d), e.g. fmi2DoStep(instance, t, h, noSetPrior)."""
    return _call("pddp", fn, (a, b, c, d))


def call_pddppppp(fn, a, b, c, d, e, f, g, k) -> int:
    """fmi3DoStep(instance, t, h, noSetPrior, &eventNeeded, &terminate, &early, &tLast)."""
    return _call("pddppppp", fn, (a, b, c, d, e, f, g, k))


def call_ppd(fn, a, b, c) -> int:
    """fn(a, b, (double) c): the compiled loop's service callback (site, code, t)."""
    return _call("ppd", fn, (a, b, c))


#: every caller and its signature (jit.py registers their compiled forms)
CALLS = {call_pd: "pd", call_ppp: "ppp", call_pppp: "pppp", call_ppppp: "ppppp",
         call_pddp: "pddp", call_pddppppp: "pddppppp", call_ppd: "ppd"}


def load_number(addr, code, i) -> float:
    """Element ``i`` of the C array of type ``code`` (``CODES``) at ``addr``, as a float."""
    return float(CTYPES[code].from_address(addr + i * ctypes.sizeof(CTYPES[code])).value)


def store_number(addr, code, i, value) -> None:
    """Write ``value`` into element ``i`` of the C array of type ``code`` at ``addr``."""
    ct = CTYPES[code]
    v = bool(value) if code == CODES["bool"] else (value if code <= 1 else int(value))
    ct.from_address(addr + i * ctypes.sizeof(ct)).value = v


#: the memory accessors (jit.py registers their compiled forms)
MEMORY = (load_number, store_number)
