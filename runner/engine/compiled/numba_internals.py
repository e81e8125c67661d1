"""Every use of numba's private internals by the compiled backend, for the numba versions in
``SUPPORTED`` (pyproject.toml pins numba to that range; ``tests/compiled/test_numba_internals.py``
checks that each use still applies to the installed numba, so a numba that changes one fails
a test instead of running slower):

* ``NO_NRT``: the private jit option ``_nrt=False`` (no reference counting: kernels allocate
  nothing and get borrowed views, and the atomic incref/decref of every array taken from a
  tuple cost more than a small kernel); ``KERNEL_OPTIONS`` and the loop's decorator use it;
* ``opt_level()`` / ``optimisation()``: ``numba.core.config.OPT``, which numba reads when it
  builds a pass manager, set while a step loop compiles (level 2 unless ``NUMBA_OPT`` says:
  level 3 compiles a large loop markedly longer and runs it no faster), restored after;
* ``light_passes()``: a wrapper of ``CPUCodeLibrary._optimize_functions`` that runs the
  function passes of the loop's own library at level 0 (see its docstring), selected by the
  library's name, which numba takes from the loop function's (``codegen.FUNCTION``); for
  the other libraries it marks the package's functions ``alwaysinline``
  (``inline_everywhere``: LLVM inlines the kernels into the loop);
* ``entry_point(dispatcher, args)``: ``dispatcher.overloads[...].entry_point``, the machine
  code's entry for the types of ``args`` (a call through the dispatcher types every argument
  again; the entry point only unboxes them).

* ``array_maker(name)``, ``native_caller(sig)``, ``memory_op(kind, code)``: intrinsics (LLVM
  IR through ``numba.extending.intrinsic``, ``context.make_array``/``populate_array``) for an
  array over an address (the loop's rows, layout.py), an indirect call of a C function
  pointer (``blocks/native.py``) and one load or store of a C number at an address.

``problems()`` lists what no longer applies. numba is imported inside the functions: this
module is imported by the code generator, which runs where numba is not loaded.
"""
from __future__ import annotations

import os
from contextlib import contextmanager

#: numba versions these internals are known to apply to: [lower, upper)
SUPPORTED = ((0, 59), (0, 69))
#: the jit options of every kernel: IEEE semantics of numpy (1/0 = inf), no reference counting
KERNEL_OPTIONS = {"error_model": "numpy", "_nrt": False}
#: the decorator of the generated loop (the same options; cached on disk, no GIL needed)
LOOP_DECORATOR = "@njit(cache=True, error_model='numpy', nogil=True, _nrt=False)"
#: numba's LLVM optimisation level for the step loop when NUMBA_OPT does not say
LOOP_OPT = 2
#: the private method ``light_passes`` wraps
_OPTIMIZE = "_optimize_functions"


def numba_version() -> tuple[int, int]:
    import numba
    return tuple(int(p) for p in numba.__version__.split(".")[:2])


def opt_level() -> int:
    """The optimisation level a step loop is compiled at (part of its cache key)."""
    from numba.core import config
    return int(config.OPT) if "NUMBA_OPT" in os.environ else LOOP_OPT


@contextmanager
def optimisation(loop_name: str):
    """While a step loop (its function named ``loop_name``) compiles: ``config.OPT`` at
    ``opt_level()``, the loop's own function passes at level 0; numba restored after."""
    from numba.core import config
    old = config.OPT
    config.OPT = type(old)(opt_level())
    undo = light_passes(loop_name)
    try:
        yield
    finally:
        undo()
        config.OPT = old


def light_passes(loop_name: str):
    """Run the function passes over the loop function at level 0; return what undoes this.

    numba runs LLVM's function passes over every function it lowers, then links in what the
    function calls and runs the module passes (inlining, then every function pass again) over
    the whole. For the loop function, not yet inlined (dozens of kernel calls, each with its
    flattened tuples of arrays), the first of those is a large share of the compile, mostly
    SROA over the unpacked tuples, which the module passes do again after inlining. At level 0
    a large loop compiles in about two thirds of the time and runs a few per cent slower. The
    kernels' own passes and the loop's module passes stay at ``opt_level()``; nothing changes
    what the code computes. A numba without the method keeps its own passes (``problems()``
    reports it)."""
    from numba.core import codegen as numba_codegen, config
    lib = getattr(numba_codegen, "CPUCodeLibrary", None)
    functions = getattr(lib, _OPTIMIZE, None)
    if not callable(functions):
        return lambda: None
    own = _OPTIMIZE in lib.__dict__

    def optimize_functions(self, ll_module):
        if self.name != loop_name:
            inline_everywhere(ll_module)
            return functions(self, ll_module)
        level = config.OPT
        config.OPT = type(level)(0)
        try:
            return functions(self, ll_module)
        finally:
            config.OPT = level

    setattr(lib, _OPTIMIZE, optimize_functions)

    def undo():
        if own:
            setattr(lib, _OPTIMIZE, functions)
        else:
            delattr(lib, _OPTIMIZE)
    return undo


#: the start of the mangled name of every function numba compiles from the package's modules
#: (``_ZN`` + the length-prefixed ``fmuloop``; the generated loop's module, ``fmuloop_step_*``,
#: has another length)
PACKAGE_SYMBOLS = "_ZN7fmuloop"


def inline_everywhere(ll_module) -> None:
    """Mark the package's functions in ``ll_module`` (a kernel's library, before numba links it
    into the loop's) ``alwaysinline``, so that LLVM inlines every kernel into the loop.

    A call LLVM does not inline passes every array of its tuples as seven words through the
    stack, and the kernels with many arrays or branches (an FMU's, the DNN observer's) were
    past LLVM's size threshold: their calls cost more than their work (issue 23). Inlining at
    the LLVM level keeps numba's typing and lowering of each kernel once (numba's own
    ``inline="always"`` types the kernel again at every call site, and a loop took twice as long
    to compile); the loop has one call site per group and phase (codegen.py), so its size still
    grows with the distinct kernels, not with the blocks. Inlining changes no result: no
    fast-math flags, so LLVM reorders no floating-point operation. A function numba marked
    ``noinline`` stays a call."""
    for fn in ll_module.functions:
        if fn.is_declaration or not fn.name.startswith(PACKAGE_SYMBOLS):
            continue
        if not any(a.strip() == b"noinline" for a in fn.attributes):
            fn.add_function_attribute("alwaysinline")


def entry_point(dispatcher, args):
    """The compiled entry point of ``dispatcher`` for the types of ``args``, or the dispatcher
    itself if it has none for them."""
    cres = dispatcher.overloads.get(tuple(dispatcher.typeof_pyval(a) for a in args))
    return dispatcher if cres is None else cres.entry_point


_INTRINSICS: dict = {}

#: the arrays over an address: name -> (numpy dtype name, rank)
ARRAYS = {"f64v": ("float64", 1), "f64m": ("float64", 2), "i64v": ("int64", 1),
          "i64m": ("int64", 2)}


def array_maker(name: str):
    """The intrinsic ``name(addr, *dims)`` (``ARRAYS``): a C-contiguous array of that dtype
    and rank over the memory at ``addr`` (no meminfo: the loop owns nothing, the caller keeps
    the memory alive)."""
    if name not in _INTRINSICS:
        _INTRINSICS[name] = _make_array_intrinsic(*ARRAYS[name])
    return _INTRINSICS[name]


def _make_array_intrinsic(dtype: str, ndim: int):
    from numba import types
    from numba.core import cgutils
    from numba.extending import intrinsic

    elem = getattr(types, dtype)
    arrty = types.Array(elem, ndim, "C")

    def typer(typingctx, addr, dims):
        def codegen(context, builder, sig, args):
            i64 = context.get_value_type(types.intp)
            a = context.make_array(arrty)(context, builder)
            ptr = builder.inttoptr(context.cast(builder, args[0], sig.args[0], types.intp),
                                   context.get_value_type(elem).as_pointer())
            shape = [context.cast(builder, d, ty, types.intp)
                     for d, ty in zip(args[1:], sig.args[1:])]
            size = context.get_abi_sizeof(context.get_value_type(elem))
            strides, step = [], i64(size)
            for d in reversed(shape):
                strides.insert(0, step)
                step = builder.mul(step, d)
            context.populate_array(a, data=ptr, shape=cgutils.pack_array(builder, shape),
                                   strides=cgutils.pack_array(builder, strides),
                                   itemsize=i64(size), meminfo=None)
            return a._getvalue()
        return arrty(addr, *dims), codegen

    names = ", ".join(f"d{k}" for k in range(ndim))
    env = {"typer": typer}
    exec(f"def make(typingctx, addr, {names}):\n    return typer(typingctx, addr, "
         f"({names},))\n", env)
    return intrinsic(env["make"])


def native_caller(sig: str):
    """The intrinsic ``call(fn, *args)`` for ``blocks/native.py``'s signature ``sig``: an
    indirect call of the C function at address ``fn`` (``p``: a 64-bit integer argument,
    ``d``: a double) returning its C ``int``."""
    key = ("call", sig)
    if key not in _INTRINSICS:
        _INTRINSICS[key] = _make_caller(sig)
    return _INTRINSICS[key]


def _make_caller(sig: str):
    from llvmlite import ir
    from numba import types
    from numba.extending import intrinsic

    def typer(typingctx, fn, args):
        def codegen(context, builder, signature, llargs):
            i64, dbl = ir.IntType(64), ir.DoubleType()
            fnty = ir.FunctionType(ir.IntType(32), [dbl if c == "d" else i64 for c in sig])
            cast = [context.cast(builder, a, ty, types.float64 if c == "d" else types.int64)
                    for c, a, ty in zip(sig, llargs[1:], signature.args[1:])]
            addr = context.cast(builder, llargs[0], signature.args[0], types.int64)
            return builder.call(builder.inttoptr(addr, fnty.as_pointer()), cast)
        return types.int32(fn, *args), codegen

    names = ", ".join(f"a{k}" for k in range(len(sig)))
    env = {"typer": typer}
    exec(f"def call(typingctx, fn, {names}):\n    return typer(typingctx, fn, ({names},))\n",
         env)
    return intrinsic(env["call"])


#: the C types of blocks/native.py's CODES, in code order: (numba type name, kind)
MEMORY_TYPES = (("float64", "f"), ("float32", "f"), ("int8", "s"), ("uint8", "u"),
                ("int16", "s"), ("uint16", "u"), ("int32", "s"), ("uint32", "u"),
                ("int64", "s"), ("uint64", "u"), ("uint8", "b"))


def memory_op(kind: str, code: int):
    """The intrinsic ``load(addr, i)`` (``kind`` "load": element i of the C array of type
    ``code`` at ``addr`` as a float64) or ``store(addr, i, value)`` ("store": the float64
    converted to that type as C converts; a bool is value != 0)."""
    key = (kind, code)
    if key not in _INTRINSICS:
        _INTRINSICS[key] = _make_memory_op(kind, code)
    return _INTRINSICS[key]


def _make_memory_op(kind: str, code: int):
    from numba import types
    from numba.extending import intrinsic

    tname, family = MEMORY_TYPES[code]
    elem = getattr(types, tname)

    def pointer(context, builder, sig, args):
        ptr = builder.inttoptr(context.cast(builder, args[0], sig.args[0], types.intp),
                               context.get_value_type(elem).as_pointer())
        return builder.gep(ptr, [context.cast(builder, args[1], sig.args[1], types.intp)])

    if kind == "load":
        def load(typingctx, addr, i):
            def codegen(context, builder, sig, args):
                v = builder.load(pointer(context, builder, sig, args))
                if family == "b":
                    v = builder.icmp_unsigned("!=", v, v.type(0))
                    return context.cast(builder, v, types.boolean, types.float64)
                return context.cast(builder, v, elem, types.float64)
            return types.float64(addr, i), codegen
        return intrinsic(load)

    def store(typingctx, addr, i, value):
        def codegen(context, builder, sig, args):
            v = context.cast(builder, args[2], sig.args[2], types.float64)
            if family == "b":
                nz = builder.fcmp_unordered("!=", v, v.type(0.0))
                v = builder.zext(nz, context.get_value_type(elem))
            else:
                v = context.cast(builder, v, types.float64, elem)
            builder.store(v, pointer(context, builder, sig, args))
            return context.get_dummy_value()
        return types.none(addr, i, value), codegen
    return intrinsic(store)


def problems() -> list[str]:
    """What of the above does not apply to the installed numba (empty: everything does)."""
    out = []
    v = numba_version()
    if not SUPPORTED[0] <= v < SUPPORTED[1]:
        out.append(f"numba {'.'.join(map(str, v))} is outside the supported range "
                   f"[{'.'.join(map(str, SUPPORTED[0]))}, {'.'.join(map(str, SUPPORTED[1]))})")
    import llvmlite.binding as ll
    if not hasattr(ll.ValueRef, "add_function_attribute"):
        out.append("llvmlite's ValueRef.add_function_attribute is gone: the kernels are not "
                   "inlined into the loop")
    from numba.core import codegen as numba_codegen, config
    lib = getattr(numba_codegen, "CPUCodeLibrary", None)
    if not callable(getattr(lib, _OPTIMIZE, None)):
        out.append(f"numba.core.codegen.CPUCodeLibrary.{_OPTIMIZE} is gone: the loop's light "
                   "passes do not apply")
    if not isinstance(getattr(config, "OPT", None), int):
        out.append("numba.core.config.OPT is not an integer level")
    from numba.core.dispatcher import Dispatcher
    if not hasattr(Dispatcher, "typeof_pyval"):
        out.append("numba's Dispatcher.typeof_pyval is gone: no entry points")
    from numba.core.cpu import CPUTargetOptions
    if not hasattr(CPUTargetOptions, "_nrt"):
        out.append("numba's jit option _nrt is gone")
    return out
