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
  library's name, which numba takes from the loop function's (``codegen.FUNCTION``);
* ``entry_point(dispatcher, args)``: ``dispatcher.overloads[...].entry_point``, the machine
  code's entry for the types of ``args`` (a call through the dispatcher types every argument
  again; the entry point only unboxes them).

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


def entry_point(dispatcher, args):
    """The compiled entry point of ``dispatcher`` for the types of ``args``, or the dispatcher
    itself if it has none for them."""
    cres = dispatcher.overloads.get(tuple(dispatcher.typeof_pyval(a) for a in args))
    return dispatcher if cres is None else cres.entry_point


def problems() -> list[str]:
    """What of the above does not apply to the installed numba (empty: everything does)."""
    out = []
    v = numba_version()
    if not SUPPORTED[0] <= v < SUPPORTED[1]:
        out.append(f"numba {'.'.join(map(str, v))} is outside the supported range "
                   f"[{'.'.join(map(str, SUPPORTED[0]))}, {'.'.join(map(str, SUPPORTED[1]))})")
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
