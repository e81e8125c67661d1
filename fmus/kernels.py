"""The ``fmu`` block's kernels: its per-step FMI calls, made from compiled code.

The kernels make the calls the block's Python methods make (block_me.py, block_cs.py), in the
same order with the same values, through the addresses of the FMU's C functions
(``blocks/native.py``): model exchange ``output`` (fmi*SetTime, SetContinuousStates, the
inputs when an output reads them, the outputs, or the outputs taken from the states),
``derivative`` (time, states, inputs, GetDerivatives / GetContinuousStateDerivatives),
``event_indicators`` and ``step_completed`` (a discrete input changed, or
CompletedIntegratorStep asks for an event); co-simulation ``output`` and ``update`` (the
inputs, DoStep). The instance, the function addresses, the value references and the C buffers
are data (``FMUParams``, ``FMUWork``, built by ``kernel_data`` from an open ``FMUInstance``
and shared with it: the same buffers, the same last time set), so one compiled loop serves any
FMU of the same kind and ports, FMI 2 or 3. Inputs of every numeric type are converted and
checked as ``fmi_types.TypedValues.from_f64`` does (range and whole numbers; an enumeration
with gaps between its items is checked in Python), outputs widened as ``to_f64`` does.

A kernel returns 0, or a status code (``code``: what failed, which group of calls, the FMI
status) that the block's ``kernel_status`` turns into what the Python method would have done
(``PYTHON``: run the Python method for this call); warnings pass, as in Python.
"""
from __future__ import annotations

import ctypes
import math
from typing import NamedTuple

import numpy as np

from fmuloop.blocks.kernelops import address0, gather_ports, ports_differ, scatter_ports
from fmuloop.blocks.native import (CODES, call_pd, call_pddp, call_pddppppp, call_ppp,
                                   call_pppp, call_ppppp, load_number, store_number)

#: the FMU's functions by role (the ``FMUParams.f_*`` fields, in this order)
SET_TIME, SET_X, GET_DER, GET_Z, CIS, DO_STEP = range(6)
#: what a status code says failed: a function of the roles above, then
SET_INPUTS, GET_OUTPUTS, TERMINATE, STEP_DISCARD, STEP_TERMINATE, STEP_EARLY, PYTHON = \
    range(6, 13)
#: ``FMUWork.state``: outputs from the states (1) or the FMU (0), frozen after a termination
#: request, inputs checked in Python (an enumeration with gaps), CompletedIntegratorStep needed;
#: then OUT: four C out-parameters (bool / int) of CompletedIntegratorStep and fmi3DoStep
MODE, FROZEN, PYCHECK, NEED_CIS, OUT = range(5)
#: ``FMUParams.chk``: how an input element is checked (none, within [lo, hi], also whole)
NO_CHECK, BOUNDS, WHOLE = 0, 1, 2
#: the sections of ``FMUParams.tab``: ``tab[s]:tab[s + 1]`` is section ``s``: the input ports'
#: offsets in U (-1: a discrete port), in UD (-1: a continuous port), the output ports' in Y,
#: the state index of each output (MODE 1), the set and the get calls (rows of five: function,
#: vr, nvr, buffer, values), the typed input and output segments (rows of four: offset in U or
#: Y, n, buffer, type code), the check of each element of U
S_IN, S_DIN, S_OUT, S_TAKE, S_SETS, S_GETS, S_CIN, S_COUT, S_CHK, S_END = range(10)
_F64 = 0


class FMUParams(NamedTuple):
    """The data of the calls (read only): the instance, the functions, and one table of the
    ports' places, the call groups and the typed conversions (``tab``, sections ``S_*``),
    with the inputs' bounds ``lim`` (lo, then hi, per element of U).

    Scalars and two arrays, because a kernel's arguments are copied through the stack at
    every call that LLVM does not inline, and an array is seven machine words: a field per
    table made the calls' glue cost more than the FMU's own work."""

    c: int                  # fmi2Component / fmi3Instance
    v3: int                 # FMI 3: get/set take the number of values; doStep's flags
    nx: int
    nz: int
    ft: int                 # an output reads an input: set the inputs before the outputs
    f_time: int             # the function addresses by role (0: none)
    f_setx: int
    f_der: int
    f_z: int
    f_cis: int
    f_step: int
    h: float                # co-simulation: the communication step
    t_last: float           # co-simulation: no doStep that ends after it
    tab: np.ndarray         # int64: the sections S_*
    lim: np.ndarray         # float64 [2 * U.size]


class FMUWork(NamedTuple):
    """The buffers the calls change, shared with the ``FMUInstance`` and the block."""

    U: np.ndarray           # float64 continuous inputs (the adapter's ``u``)
    last: np.ndarray        # float64: U when last converted (typed inputs; NaN at first)
    Y: np.ndarray           # float64 outputs (the adapter's ``y``)
    UD: np.ndarray          # float64 discrete inputs as last sent (``u_discrete``)
    state: np.ndarray       # int64 [8]: MODE, FROZEN, PYCHECK, NEED_CIS, OUT (4)
    tset: np.ndarray        # float64 [1]: the time last set (model exchange)
    tlast: np.ndarray       # float64 [1]: fmi3DoStep's lastSuccessfulTime


def code(role: int, group: int, status: int) -> int:
    """A kernel's status code: role, group of calls, FMI status (never 0)."""
    return (role << 40) | (group << 32) | (status & 0xFFFFFFFF)


def decode(c: int) -> tuple[int, int, int]:
    """(role, group, status) of a status code (the status as the C int it was)."""
    st = c & 0xFFFFFFFF
    return (c >> 40) & 0xFFFF, (c >> 32) & 0xFF, st - (1 << 32) if st >= 1 << 31 else st


# ------------------------------------------------------------------ the calls
# The helpers take the few numbers and arrays they use, never ``p`` or ``w`` whole (see
# FMUParams); LLVM inlines them and the kernels into the step loop
# (``numba_internals.inline_everywhere``). An index read from the table is used as an unsigned
# integer (``np.uint64``) where it is never negative: numba wraps a signed index around (three
# instructions per element), an unsigned one it does not.


def _set_time(f, c, tset, t):
    if t == tset[0]:
        return 0
    st = call_pd(f, c, t)
    if st > 1:
        return code(SET_TIME, 0, st)
    tset[0] = t
    return 0


def _set_states(f, c, nx, x):
    if nx == 0:
        return 0
    st = call_ppp(f, c, address0(x), nx)
    if st > 1:
        return code(SET_X, 0, st)
    return 0


def _convert_inputs(tab, lim, U, last, state):
    """U into the typed C buffers, checked, when it changed since the last conversion."""
    changed = False
    for i in range(U.size):
        if U[i] != last[i]:
            changed = True
            break
    if not changed:
        return 0
    if state[PYCHECK] != 0:
        return code(PYTHON, 0, 0)
    nu, chk = U.size, tab[S_CHK]
    for r in range(tab[S_CIN], tab[S_CIN + 1], 4):
        o, n, buf, kind = tab[r], tab[r + 1], tab[r + 2], tab[r + 3]
        for j in range(n):
            v = U[o + j]
            how = tab[chk + o + j]
            if how != NO_CHECK:
                if not (lim[o + j] <= v <= lim[nu + o + j]):
                    return code(PYTHON, 0, 0)
                if how == WHOLE and v != math.floor(v):
                    return code(PYTHON, 0, 0)
            store_number(buf, kind, j, v)
    for i in range(U.size):
        last[i] = U[i]
    return 0


def _widen_outputs(tab, Y):
    """The typed C output buffers into Y."""
    for r in range(tab[S_COUT], tab[S_COUT + 1], 4):
        o, n, buf, kind = tab[r], tab[r + 1], tab[r + 2], tab[r + 3]
        for j in range(n):
            Y[o + j] = load_number(buf, kind, j)


def _call_groups(c, v3, tab, s, which):
    """One FMI Set or Get call per row of section ``s`` (function, then its value references,
    count, values[, FMI 3 count of values]); the status code of the first that fails."""
    g = 0
    for r in range(tab[s], tab[s + 1], 5):
        k = np.uint64(r)
        if v3:
            st = call_ppppp(tab[k], c, tab[k + 1], tab[k + 2], tab[k + 3], tab[k + 4])
        else:
            st = call_pppp(tab[k], c, tab[k + 1], tab[k + 2], tab[k + 3])
        if st > 1:
            return code(which, g, st)
        g += 1
    return 0


def _set_inputs(c, v3, tab, lim, U, last, state, u):
    gather_ports(U, u, tab, tab[S_IN])
    if tab[S_CIN + 1] > tab[S_CIN]:
        st = _convert_inputs(tab, lim, U, last, state)
        if st != 0:
            return st
    return _call_groups(c, v3, tab, S_SETS, SET_INPUTS)


def _get_outputs(c, v3, tab, Y):
    st = _call_groups(c, v3, tab, S_GETS, GET_OUTPUTS)
    if st != 0:
        return st
    if tab[S_COUT + 1] > tab[S_COUT]:
        _widen_outputs(tab, Y)
    return 0


def _set_txu(t, x, u, p, w, inputs):
    st = _set_time(p.f_time, p.c, w.tset, t)
    if st != 0:
        return st
    st = _set_states(p.f_setx, p.c, p.nx, x)
    if st != 0:
        return st
    if inputs:
        return _set_inputs(p.c, p.v3, p.tab, p.lim, w.U, w.last, w.state, u)
    return 0


# ------------------------------------------------------------------ model exchange
def fmu_me_output(t, x, u, y, p, w):
    """ModelExchangeFMU.output: the outputs from the states, or from the FMU at (t, x, u)."""
    state, tab, Y = w.state, p.tab, w.Y
    if state[FROZEN] != 0:
        return code(PYTHON, 0, 0)
    if state[MODE] != 0:
        xa = address0(x)
        o = tab[S_TAKE]
        for i in range(tab[S_TAKE + 1] - o):
            Y[i] = load_number(xa, _F64, tab[np.uint64(o + i)])
    else:
        st = _set_txu(t, x, u, p, w, p.ft != 0)
        if st != 0:
            return st
        st = _get_outputs(p.c, p.v3, tab, Y)
        if st != 0:
            return st
    scatter_ports(y, Y, tab, tab[S_OUT])
    return 0


def _get_at(t, x, u, p, w, f, role, out, n):
    """Set (t, x, u), then the FMU function ``f`` (GetDerivatives or GetEventIndicators,
    ``role``) into the ``n`` numbers at address ``out``."""
    if n == 0:
        return 0
    if w.state[FROZEN] != 0:
        return code(PYTHON, 0, 0)
    st = _set_txu(t, x, u, p, w, True)
    if st != 0:
        return st
    st = call_ppp(f, p.c, out, n)
    if st > 1:
        return code(role, 0, st)
    return 0


def fmu_me_derivative(t, x, u, dx, p, w):
    """ModelExchangeFMU.derivative: GetDerivatives at (t, x, u) into dx."""
    return _get_at(t, x, u, p, w, p.f_der, GET_DER, address0(dx), p.nx)


def fmu_me_indicators(t, x, u, z, p, w):
    """ModelExchangeFMU.event_indicators: GetEventIndicators at (t, x, u) into z."""
    return _get_at(t, x, u, p, w, p.f_z, GET_Z, z.ctypes.data, p.nz)


def fmu_me_step_completed(t, x, u, p, w):
    """ModelExchangeFMU.step_completed: 1 when a discrete input changed or
    CompletedIntegratorStep asks for an event, else 0."""
    state, tab = w.state, p.tab
    if state[FROZEN] != 0:
        return code(PYTHON, 0, 0)
    changed = ports_differ(u, w.UD, tab, tab[S_DIN])
    if state[NEED_CIS] != 0:
        st = _set_txu(t, x, u, p, w, True)
        if st != 0:
            return st
        state[OUT] = 0
        state[OUT + 1] = 0
        addr = state.ctypes.data + 8 * OUT
        st = call_pppp(p.f_cis, p.c, 1, addr, addr + 8)
        if st > 1:
            return code(CIS, 0, st)
        if state[OUT + 1] != 0:
            return code(TERMINATE, 0, 0)
        if state[OUT] != 0:
            changed = True
    return 1 if changed else 0


# ------------------------------------------------------------------ co-simulation
def fmu_cs_output(t, x, u, y, p, w):
    """CoSimulationFMU.output: the inputs (when an output reads them), the outputs."""
    if w.state[FROZEN] != 0:
        return code(PYTHON, 0, 0)
    if p.ft != 0:
        st = _set_inputs(p.c, p.v3, p.tab, p.lim, w.U, w.last, w.state, u)
        if st != 0:
            return st
    st = _get_outputs(p.c, p.v3, p.tab, w.Y)
    if st != 0:
        return st
    scatter_ports(y, w.Y, p.tab, p.tab[S_OUT])
    return 0


def fmu_cs_update(t, x, u, p, w):
    """CoSimulationFMU.update: the inputs at t, doStep(t, h) (none past the stop time)."""
    state = w.state
    if state[FROZEN] != 0 or t + p.h > p.t_last:
        return 0
    st = _set_inputs(p.c, p.v3, p.tab, p.lim, w.U, w.last, state, u)
    if st != 0:
        return st
    if p.v3:
        for i in range(3):
            state[OUT + i] = 0
        addr = state.ctypes.data + 8 * OUT
        st = call_pddppppp(p.f_step, p.c, t, p.h, 1, addr, addr + 8, addr + 16,
                           w.tlast.ctypes.data)
    else:
        st = call_pddp(p.f_step, p.c, t, p.h, 1)
    if st == 2:
        return code(STEP_DISCARD, 0, st)
    if st > 1:
        return code(DO_STEP, 0, st)
    if p.v3 and state[OUT + 1] != 0:
        return code(STEP_TERMINATE, 0, 0)
    if p.v3 and state[OUT + 2] != 0:
        return code(STEP_EARLY, 0, 0)
    return 0


# ------------------------------------------------------------------ the data
def _address(fn) -> int:
    return ctypes.cast(fn, ctypes.c_void_p).value or 0


_DTYPE_CODES = {np.dtype(np.float64): CODES["f64"], np.dtype(np.float32): CODES["f32"],
                np.dtype(np.int8): CODES["i8"], np.dtype(np.uint8): CODES["u8"],
                np.dtype(np.int16): CODES["i16"], np.dtype(np.uint16): CODES["u16"],
                np.dtype(np.int32): CODES["i32"], np.dtype(np.uint32): CODES["u32"],
                np.dtype(np.int64): CODES["i64"], np.dtype(np.uint64): CODES["u64"],
                np.dtype(np.bool_): CODES["bool"]}


def _calls(calls, v3: bool) -> np.ndarray:
    rows = []
    for fn, args, _name in calls:
        vr, nvr, buf = args[1], args[2].value, args[3]
        rows.append((_address(fn), ctypes.addressof(vr), nvr, ctypes.addressof(buf),
                     args[4].value if v3 else nvr))
    return np.array(rows, dtype=np.int64).reshape(-1, 5)


def _segments(tv, base: np.ndarray) -> np.ndarray:
    if tv.direct:
        return np.zeros((0, 4), dtype=np.int64)
    rows = []
    for seg in tv.segments:
        off = (seg.f64.__array_interface__["data"][0] - base.__array_interface__["data"][0]) // 8
        rows.append((off, seg.f64.size, seg.typed.ctypes.data, _DTYPE_CODES[seg.typed.dtype]))
    return np.array(rows, dtype=np.int64).reshape(-1, 4)


def _checks(tv) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """(chk, lo, hi, an enumeration with gaps) per element of the inputs, as
    ``TypedValues.from_f64`` checks them."""
    n = tv.f64.size
    chk, lo, hi = np.zeros(n, dtype=np.int64), np.full(n, -np.inf), np.full(n, np.inf)
    gaps = False
    if tv.direct:
        return chk, lo, hi, gaps
    off = 0
    for seg in tv.segments:
        k = seg.f64.size
        if seg.back is not None:
            chk[off:off + k] = WHOLE
        elif seg.clip is not None:
            chk[off:off + k] = BOUNDS
        if chk[off] != NO_CHECK:
            lo[off:off + k], hi[off:off + k] = seg.lo, seg.hi
        gaps = gaps or seg.table is not None
        off += k
    return chk, lo, hi, gaps


def _table(sections) -> np.ndarray:
    """The int64 table of ``FMUParams.tab``: the header of section starts, then the sections
    (each flattened) in the order of ``S_*``."""
    parts = [np.asarray(a, dtype=np.int64).reshape(-1) for a in sections]
    starts = np.cumsum([S_END + 1] + [a.size for a in parts])
    return np.concatenate([starts.astype(np.int64), *parts])


def kernel_data(block, fmu, h: float = 0.0, t_last: float = math.inf,
                take: np.ndarray | None = None) -> tuple[FMUParams, FMUWork]:
    """``(p, w)`` of the kernels for ``block``'s open instance ``fmu`` (its buffers are shared,
    not copied); ``take``: the state index of each output when they are read from the
    states."""
    v3 = fmu.fmi_version == "3.0"
    me = fmu.kind == "me"
    fn = [0] * 6
    if me:
        fn[SET_TIME], fn[SET_X] = _address(fmu._f_time), _address(fmu._f_setx)
        fn[GET_DER], fn[GET_Z], fn[CIS] = (_address(fmu._f_der), _address(fmu._f_ind),
                                           _address(fmu._f_cis))
    else:
        fn[DO_STEP] = _address(fmu._f_step)
    ports = list(block.in_ports)
    in_off = np.full(len(ports), -1, dtype=np.int64)
    din_off = np.full(len(ports), -1, dtype=np.int64)
    for offs, pairs, buf in ((in_off, block._u_pairs, fmu.u),
                             (din_off, block._d_pairs, fmu.u_discrete)):
        for dst, i in pairs:
            offs[i] = (dst.__array_interface__["data"][0]
                       - buf.__array_interface__["data"][0]) // 8
    out_off = np.array([(v.__array_interface__["data"][0] - fmu.y.__array_interface__["data"][0])
                        // 8 for v in block._y_views], dtype=np.int64)
    chk, lo, hi, gaps = _checks(fmu._iv)
    last = fmu._iv._last if not fmu._iv.direct else np.zeros(0)
    state = np.zeros(OUT + 4, dtype=np.int64)
    state[PYCHECK] = int(gaps)
    state[NEED_CIS] = int(bool(getattr(block, "_need_cis", False)))
    tab = _table([in_off, din_off, out_off, np.zeros(0) if take is None else take,
                  _calls(fmu._set_calls, v3), _calls(fmu._get_calls, v3),
                  _segments(fmu._iv, fmu.u), _segments(fmu._ov, fmu.y), chk])
    p = FMUParams(int(fmu.c.value or 0), int(v3), int(getattr(fmu, "nx", 0)),
                  int(getattr(fmu, "nz", 0)), int(bool(block._ft)), *fn, float(h),
                  float(t_last), tab, np.concatenate([lo, hi]).astype(np.float64))
    tset = getattr(fmu, "time_set", None)
    w = FMUWork(fmu.u, last, fmu.y, fmu.u_discrete, state,
                np.full(1, math.nan) if tset is None else tset, np.zeros(1))
    return p, w
