"""numba glue of the compiled backend: what block kernels need beyond numba's own support.

Imported only when a diagram is compiled (numba is imported here, not by the blocks):

* ``ndarray.tolist()`` is the array itself in compiled code, so ``q1, q2 = q.tolist()`` (fast
  plain floats in CPython) unpacks the array there;
* ``blocks.kernelops.sigmoid_into(x, out)`` (``scipy.special.expit`` in CPython), the
  overflow-free logistic function, elementwise;
* ``blocks.kernelops.copy_into`` / ``dot_into`` / ``clip_into`` / ``inner`` /
  ``sub_scaled_into`` / ``outer_into`` / ``outer_rows_into`` / ``flat_into`` as plain loops
  (numba's slice assignment, BLAS dot and clip are slow on tiny arrays; array expressions
  allocate);
* ``failed(status)``: ``False`` for a kernel that returns nothing, ``status != 0`` for one
  that returns an int (the generated loop checks every call with it);
* ``loop_options()``: numba's LLVM optimisation level 2 while a step loop compiles (unless
  ``NUMBA_OPT`` is set): level 3 compiles a large loop markedly longer and runs it no
  faster; the loop function's own function passes, before inlining, at level 0
  (``_light_passes``);
* ``jitable(fn)`` makes a kernel and every package function it calls by name compilable from
  the generated loop (``numba.extending.register_jitable``); ``code_digest(fns)`` hashes their
  byte code, so a changed kernel means a new cache entry.
"""
from __future__ import annotations

import hashlib
import math
import os
import types as pytypes
from contextlib import contextmanager

from numba import types
from numba.extending import overload, overload_method, register_jitable

from fmuloop.blocks import kernelops
from fmuloop.runner.engine.compiled import codegen

#: jit options of every kernel: IEEE semantics of numpy (1/0 = inf, no exception), and no
#: reference counting (numba's NRT): kernels allocate nothing and get borrowed views, and the
#: atomic incref/decref of every array taken from a tuple cost more than a small kernel
KERNEL_OPTIONS = {"error_model": "numpy", "_nrt": False}
_PACKAGE = "fmuloop."
#: package functions with a numba implementation of their own (not compiled from Python)
_OWN = {id(kernelops.copy_into), id(kernelops.dot_into), id(kernelops.clip_into),
        id(kernelops.inner), id(kernelops.sub_scaled_into), id(kernelops.outer_into),
        id(kernelops.flat_into), id(kernelops.outer_rows_into),
        id(kernelops.sigmoid_into)}
_registered: set[int] = set(_OWN)


@overload_method(types.Array, "tolist", inline="always")
def _tolist(a):
    return lambda a: a


@overload(kernelops.sigmoid_into, jit_options=KERNEL_OPTIONS)
def _sigmoid_into(x, out):
    def impl(x, out):
        for i in range(x.size):
            v = x[i]
            if v >= 0.0:
                out[i] = 1.0 / (1.0 + math.exp(-v))
            else:
                e = math.exp(v)
                out[i] = e / (1.0 + e)
    return impl


@overload(kernelops.copy_into, jit_options=KERNEL_OPTIONS)
def _copy_into(dst, src):
    if dst.ndim == 1:
        def copy1(dst, src):
            for i in range(dst.shape[0]):
                dst[i] = src[i]
        return copy1
    if dst.ndim == 2:
        def copy2(dst, src):
            for i in range(dst.shape[0]):
                for j in range(dst.shape[1]):
                    dst[i, j] = src[i, j]
        return copy2


@overload(kernelops.clip_into, jit_options=KERNEL_OPTIONS)
def _clip_into(x, lower, upper, out):
    def impl(x, lower, upper, out):
        for i in range(x.shape[0]):
            v = x[i]
            lo, hi = lower[i], upper[i]
            out[i] = lo if v < lo else (hi if v > hi else v)
    return impl


@overload(kernelops.dot_into, jit_options=KERNEL_OPTIONS)
def _dot_into(a, b, out):
    if a.ndim == 2 and b.ndim == 1:
        def matvec(a, b, out):
            for i in range(a.shape[0]):
                s = 0.0
                for j in range(a.shape[1]):
                    s += a[i, j] * b[j]
                out[i] = s
        return matvec
    if a.ndim == 1 and b.ndim == 2:
        def vecmat(a, b, out):
            for j in range(b.shape[1]):
                s = 0.0
                for i in range(b.shape[0]):
                    s += a[i] * b[i, j]
                out[j] = s
        return vecmat
    if a.ndim == 2 and b.ndim == 2:
        def matmat(a, b, out):
            for i in range(a.shape[0]):
                for k in range(b.shape[1]):
                    s = 0.0
                    for j in range(a.shape[1]):
                        s += a[i, j] * b[j, k]
                    out[i, k] = s
        return matmat


@overload(kernelops.inner, jit_options=KERNEL_OPTIONS)
def _inner(a, b):
    if a.ndim == 1:
        def inner1(a, b):
            s = 0.0
            for i in range(a.shape[0]):
                s += a[i] * b[i]
            return s
        return inner1

    def inner2(a, b):
        s = 0.0
        for i in range(a.shape[0]):
            for j in range(a.shape[1]):
                s += a[i, j] * b[i, j]
        return s
    return inner2


@overload(kernelops.sub_scaled_into, jit_options=KERNEL_OPTIONS)
def _sub_scaled_into(y, c, x):
    if y.ndim == 1:
        def sub1(y, c, x):
            for i in range(y.shape[0]):
                y[i] -= c * x[i]
        return sub1

    def sub2(y, c, x):
        for i in range(y.shape[0]):
            for j in range(y.shape[1]):
                y[i, j] -= c * x[i, j]
    return sub2


@overload(kernelops.outer_into, jit_options=KERNEL_OPTIONS)
def _outer_into(a, b, out):
    def impl(a, b, out):
        for i in range(a.shape[0]):
            ai = a[i]
            for j in range(b.shape[0]):
                out[i, j] = ai * b[j]
    return impl


@overload(kernelops.outer_rows_into, jit_options=KERNEL_OPTIONS)
def _outer_rows_into(a, b, g, out):
    def impl(a, b, g, out):
        for i in range(a.shape[0]):
            ai, gi = a[i], g[i, 0]
            for j in range(b.shape[0]):
                out[i, j] = (ai * b[j]) * gi
    return impl


@overload(kernelops.flat_into, jit_options=KERNEL_OPTIONS)
def _flat_into(dst, off, a):
    if a.ndim == 1:
        def flat1(dst, off, a):
            for i in range(a.shape[0]):
                dst[off + i] = a[i]
            return off + a.shape[0]
        return flat1

    def flat2(dst, off, a):
        k = off
        for i in range(a.shape[0]):
            for j in range(a.shape[1]):
                dst[k] = a[i, j]
                k += 1
        return k
    return flat2


#: numba's LLVM optimisation level for the step loop when NUMBA_OPT does not say
LOOP_OPT = 2


def opt_level() -> int:
    """The optimisation level a step loop is compiled at (part of its cache key)."""
    from numba.core import config
    return int(config.OPT) if "NUMBA_OPT" in os.environ else LOOP_OPT


#: the name numba gives the library of the generated loop: its function's
LOOP_NAME = codegen.FUNCTION


@contextmanager
def loop_options():
    """Compile at ``opt_level()``: numba reads ``config.OPT`` when it builds a pass manager
    and leaves a value set in its config module alone (config.py); restored after. The
    loop function's own passes: ``_light_passes``."""
    from numba.core import config
    old = config.OPT
    config.OPT = type(old)(opt_level())
    undo = _light_passes()
    try:
        yield
    finally:
        undo()
        config.OPT = old


def _light_passes():
    """Run the function passes over the loop function at level 0; return what undoes this.

    numba runs LLVM's function passes over every function it lowers, then links in what the
    function calls and runs the module passes (inlining, then every function pass again) over
    the whole. For the loop function, not yet inlined (dozens of kernel calls, each with its
    flattened tuples of arrays), the first of those is a large share of the compile, mostly
    SROA over the unpacked tuples, which the module passes do again after inlining. At level 0
    a large loop compiles in about two thirds of the time and runs a few per cent slower. The
    kernels' own passes and the loop's module passes stay at ``opt_level()``; nothing changes
    what the code computes.

    Wraps numba's private ``CPUCodeLibrary._optimize_functions`` (numba 0.68); a numba
    without it keeps its own passes. The loop's library is recognised by its name, which numba
    takes from the loop function's (``LOOP_NAME``)."""
    from numba.core import codegen as numba_codegen, config
    lib = getattr(numba_codegen, "CPUCodeLibrary", None)
    name = "_optimize_functions"
    functions = getattr(lib, name, None)
    if not callable(functions):
        return lambda: None
    own = name in lib.__dict__

    def optimize_functions(self, ll_module):
        if self.name != LOOP_NAME:
            return functions(self, ll_module)
        level = config.OPT
        config.OPT = type(level)(0)
        try:
            return functions(self, ll_module)
        finally:
            config.OPT = level

    setattr(lib, name, optimize_functions)

    def undo():
        if own:
            setattr(lib, name, functions)
        else:
            delattr(lib, name)
    return undo


def failed(status) -> bool:
    """True when a kernel's status says it could not do its work (see blocks.base)."""
    return status is not None and status != 0


@overload(failed, jit_options=KERNEL_OPTIONS)
def _failed(status):
    if isinstance(status, types.NoneType):
        return lambda status: False
    return lambda status: status != 0


def callees(fn) -> list:
    """``fn`` and the package functions it calls by their global name, recursively."""
    out, todo, seen = [], [fn], set()
    while todo:
        f = todo.pop()
        if id(f) in seen:
            continue
        seen.add(id(f))
        out.append(f)
        codes = [f.__code__]
        while codes:
            co = codes.pop()
            codes += [c for c in co.co_consts if isinstance(c, pytypes.CodeType)]
            for name in co.co_names:
                g = f.__globals__.get(name)
                if isinstance(g, pytypes.FunctionType) and \
                        (g.__module__ or "").startswith(_PACKAGE):
                    todo.append(g)
    return out


def jitable(fn):
    """Register ``fn`` and its package callees with numba (idempotent); return ``fn``."""
    for f in callees(fn):
        if id(f) not in _registered:
            register_jitable(**KERNEL_OPTIONS)(f)
            _registered.add(id(f))
    return fn


def code_digest(fns) -> str:
    """sha256 of the byte code (and constants, names) of ``fns`` and their callees: the same
    in every process and at any time (``marshal.dumps`` is not: it flags objects by their
    reference counts, which numba's compiling changes, so a sweep's workers computed another
    key than the process that had compiled the loop, and compiled it again)."""
    h = hashlib.sha256()
    for fn in fns:
        for f in callees(fn):
            h.update(f"{f.__module__}.{f.__qualname__}\0".encode())
            _hash_code(h, f.__code__)
    return h.hexdigest()


def _hash_code(h, co: pytypes.CodeType) -> None:
    """Feed what a code object computes into ``h``: byte code, names, signature, constants
    (nested code objects recursively, sets in sorted order)."""
    h.update(co.co_code)
    h.update(repr((co.co_names, co.co_varnames, co.co_freevars, co.co_cellvars,
                   co.co_argcount, co.co_posonlyargcount, co.co_kwonlyargcount,
                   co.co_flags)).encode())
    for c in co.co_consts:
        if isinstance(c, pytypes.CodeType):
            _hash_code(h, c)
        elif isinstance(c, frozenset):
            h.update(repr(sorted(map(repr, c))).encode())
        else:
            h.update(f"{type(c).__name__}:{c!r}\0".encode())
