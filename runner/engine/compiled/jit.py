"""numba glue of the compiled backend: what block kernels need beyond numba's own support.

Imported only when a diagram is compiled (numba is imported here, not by the blocks):

* ``ndarray.tolist()`` is the array itself in compiled code, so ``q1, q2 = q.tolist()`` (fast
  plain floats in CPython) unpacks the array there;
* the array operations of ``blocks.kernelops`` (``copy_into``, ``dot_into``, ``sigmoid_into``,
  ...): their numba forms, which sit beside their NumPy forms there (``NUMBA_FORMS``), are
  registered with ``numba.extending.overload``;
* ``failed(status)``: ``False`` for a kernel that returns nothing, ``status != 0`` for one
  that returns an int (the generated loop checks every call with it);
* ``loop_options()``: how a step loop is optimised while it compiles (numba's internals,
  like the jit options ``KERNEL_OPTIONS``, are all in ``numba_internals.py``);
* the native calls and memory accessors of ``blocks.native`` (``call_pd``, ...,
  ``load_number``, ``store_number``): indirect calls and loads/stores, the intrinsics of
  ``numba_internals.py``;
* for the generated loop: ``f64v``, ``f64m``, ``i64v``, ``i64m`` (arrays over the addresses
  of its rows, layout.py), ``service`` (the call of the service callback, service.py) and
  ``status_of(st)`` (a kernel's status as an int: 0 for one that returns nothing);
* ``jitable(fn)`` makes a kernel and every package function it calls by name compilable from
  the generated loop (``numba.extending.register_jitable``); ``code_digest(fns)`` hashes their
  byte code, so a changed kernel means a new cache entry.
"""
from __future__ import annotations

import hashlib
import types as pytypes

from numba import types
from numba.extending import overload, overload_method, register_jitable

from fmuloop.blocks import kernelops, native, observer_loops
from fmuloop.runner.engine.compiled import codegen
from fmuloop.runner.engine.compiled.numba_internals import (  # noqa: F401 (public here)
    KERNEL_OPTIONS, array_maker, memory_op, native_caller, opt_level, optimisation)

_PACKAGE = "fmuloop."
#: package functions with a numba implementation of their own (not compiled from Python):
#: the array operations, whose numba forms sit beside their NumPy forms in blocks/kernelops.py,
#: and the native calls and memory accessors of blocks/native.py
#: the modules with numba forms (``NUMBA_FORMS``) of package functions; their source is part
#: of the cache key (cache.py), since a kernel's byte code does not show its forms
FORM_MODULES = (kernelops, observer_loops)
_FORMS = {fn: form for m in FORM_MODULES for fn, form in m.NUMBA_FORMS.items()}
_OWN = {id(fn) for fn in (*_FORMS, *native.CALLS, *native.MEMORY)}
_registered: set[int] = set(_OWN)

f64v, f64m, i64v, i64m = (array_maker(n) for n in ("f64v", "f64m", "i64v", "i64m"))
service = native_caller("ppd")


def _native_forms() -> None:
    """Register the compiled forms of blocks/native.py's calls and memory accessors."""
    for fn, sig in native.CALLS.items():
        names = ", ".join(["fn"] + [f"a{k}" for k in range(len(sig))])
        env = {"call": native_caller(sig), "__name__": __name__}   # package symbols: inlined
        exec(f"def form({names}):\n    return lambda {names}: call({names})\n", env)
        overload(fn, jit_options=KERNEL_OPTIONS)(env["form"])
    loads = tuple(memory_op("load", c) for c in range(len(native.CTYPES)))
    stores = tuple(memory_op("store", c) for c in range(len(native.CTYPES)))
    for fn, ops, names in ((native.load_number, loads, "addr, code, i"),
                           (native.store_number, stores, "addr, code, i, value")):
        args = names.split(", code, ")[0] + ", " + names.split(", code, ")[1]
        body = "".join(f"    {'if' if c == 0 else 'elif'} code == {c}:\n"
                       f"        return op{c}({args})\n" for c in range(len(ops)))
        ret = "    return 0.0\n" if fn is native.load_number else "    return None\n"
        env = {f"op{c}": op for c, op in enumerate(ops)} | {"__name__": __name__}
        exec(f"def impl({names}):\n{body}{ret}\n\ndef form({names}):\n    return impl\n",
             env)
        overload(fn, jit_options=KERNEL_OPTIONS)(env["form"])


_native_forms()


@overload_method(types.Array, "tolist", inline="always")
def _tolist(a):
    return lambda a: a


for _fn, _form in _FORMS.items():
    overload(_fn, jit_options=KERNEL_OPTIONS)(_form)


#: the name numba gives the library of the generated loop: its function's
LOOP_NAME = codegen.FUNCTION


def loop_options():
    """The optimisation of a step loop while it compiles (``numba_internals.optimisation``)."""
    return optimisation(LOOP_NAME)


def failed(status) -> bool:
    """True when a kernel's status says it could not do its work (see blocks.base)."""
    return status is not None and status != 0


@overload(failed, jit_options=KERNEL_OPTIONS)
def _failed(status):
    if isinstance(status, types.NoneType):
        return lambda status: False
    return lambda status: status != 0


def status_of(st) -> int:
    """A kernel's status as an int (0 for a kernel that returns nothing)."""
    return 0 if st is None else int(st)


@overload(status_of, jit_options=KERNEL_OPTIONS)
def _status_of(st):
    if isinstance(st, types.NoneType):
        return lambda st: 0
    return lambda st: st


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


# the numba forms written as Python loops call package helpers of their own module
jitable(observer_loops.observer_rates_loops)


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
