"""The numba internals the compiled backend uses (runner/engine/compiled/numba_internals.py)
still apply to the installed numba, and pyproject.toml pins numba to the range they are known
for: a numba that changes one fails here instead of compiling slower or running slower."""
from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np

from fmuloop.runner.engine.compiled import jit, numba_internals

ROOT = Path(__file__).resolve().parents[2]


def test_every_internal_applies_to_the_installed_numba():
    assert numba_internals.problems() == []


def test_pyproject_pins_numba_to_the_supported_range():
    if sys.version_info >= (3, 11):
        import tomllib
    else:
        import tomli as tomllib
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    pin = next(d for d in deps if re.match(r"numba\b", d))
    lo, hi = ("%d.%d" % v for v in numba_internals.SUPPORTED)
    assert pin.replace(" ", "") == f"numba>={lo},<{hi}", pin


def test_the_light_passes_reach_the_loop_library_alone(monkeypatch):
    """A real compile of a function named as the generated loop, and one of another name,
    under ``loop_options``: the wrapped numba method sees the loop's library at level 0."""
    from numba import njit
    from numba.core import codegen as numba_codegen, config

    lib = numba_codegen.CPUCodeLibrary
    real = lib._optimize_functions
    seen = []

    def spy(self, ll_module):
        seen.append((self.name, int(config.OPT)))
        return real(self, ll_module)
    monkeypatch.setattr(lib, "_optimize_functions", spy)
    ns: dict = {}
    exec(f"def {jit.LOOP_NAME}(x):\n    return x + 1\n\ndef other(x):\n    return x * 2\n", ns)
    with jit.loop_options():
        level = int(config.OPT)
        assert njit(ns[jit.LOOP_NAME])(1) == 2 and njit(ns["other"])(2) == 4
    names = {name: opt for name, opt in seen}
    loop = [opt for name, opt in seen if name == jit.LOOP_NAME]
    assert loop and set(loop) == {0}, seen
    assert any(opt == level for name, opt in seen if name != jit.LOOP_NAME), names
    assert lib._optimize_functions is spy                     # restored after


def test_the_entry_point_is_the_machine_code():
    from numba import njit
    f = njit(lambda a, b: a + b)
    assert numba_internals.entry_point(f, (1.0, 2.0)) is f   # not compiled for them yet
    f(1.0, 2.0)
    ep = numba_internals.entry_point(f, (1.0, 2.0))
    assert ep is not f and ep(1.0, 2.0) == 3.0


def test_the_package_kernels_are_marked_for_inlining_into_the_loop():
    """``inline_everywhere`` marks the package's functions ``alwaysinline`` (the FMU and DNN
    kernels were calls whose argument copies cost more than their work), never numba's own,
    never one marked ``noinline`` (LLVM refuses a function with both)."""
    import llvmlite.binding as ll
    ll.initialize_native_target()
    ll.initialize_native_asmprinter()
    mod = ll.parse_assembly(
        "define i32 @_ZN7fmuloop4fmus7kernels13fmu_me_outputB2v5(i32 %x) { ret i32 %x }\n"
        "define i32 @_ZN7fmuloop6blocks9kernelops4implB2v8(i32 %x) noinline { ret i32 %x }\n"
        "define i32 @_ZN5numba2np8arrayobj3impB4v2(i32 %x) { ret i32 %x }\n"
        "define i32 @_ZN37fmuloop_step_0ad4135b201585150183b1a05chunkB2v1(i32 %x) "
        "{ ret i32 %x }\n"
        "declare i32 @_ZN7fmuloop4fmus7kernels4codeB2v6(i32)\n")
    numba_internals.inline_everywhere(mod)
    attrs = {f.name.split("B")[0]: [a.strip() for a in f.attributes] for f in mod.functions}
    assert attrs["_ZN7fmuloop4fmus7kernels13fmu_me_output"] == [b"alwaysinline"]
    assert attrs["_ZN7fmuloop6blocks9kernelops4impl"] == [b"noinline"]
    assert attrs["_ZN5numba2np8arrayobj3imp"] == []
    assert attrs["_ZN37fmuloop_step_0ad4135b201585150183b1a05chunk"] == []  # the loop itself
    assert attrs["_ZN7fmuloop4fmus7kernels4code"] == []   # a declaration has no body


def test_a_kernel_compiled_for_a_loop_is_inlined_into_it(monkeypatch):
    """A real compile under ``loop_options``: the package function the loop calls is in its
    library marked ``alwaysinline`` and the loop's machine code calls it no more, though it
    is past LLVM's own threshold (a long chain of branches)."""
    from numba import njit
    from numba.core import codegen as numba_codegen

    from fmuloop.fmus import kernels
    lib = numba_codegen.CPUCodeLibrary
    real = lib._optimize_functions
    marked = {}

    def spy(self, ll_module):
        for f in ll_module.functions:
            if not f.is_declaration:
                marked[f.name] = [a.strip() for a in f.attributes]
        return real(self, ll_module)
    monkeypatch.setattr(lib, "_optimize_functions", spy)
    ns: dict = {"kernel": jit.jitable(kernels._convert_inputs), "np": np}
    exec(f"def {jit.LOOP_NAME}(tab, lim, U, last, state):\n"
         "    return kernel(tab, lim, U, last, state)\n", ns)
    with jit.loop_options():
        loop = njit(**jit.KERNEL_OPTIONS)(ns[jit.LOOP_NAME])
        args = (np.zeros(12, dtype=np.int64), np.zeros(0), np.zeros(0), np.zeros(0),
                np.zeros(8, dtype=np.int64))
        assert loop(*args) == 0
    mine = [n for n in marked if "_convert_inputs" in n and not n.startswith("cfunc.")]
    assert mine and all(b"alwaysinline" in marked[n] for n in mine), marked
    ir = next(iter(loop.inspect_llvm().values()))
    loop_body = next(body for name, body in _functions(ir).items()
                     if f"{jit.LOOP_NAME}B" in name
                     and not name.startswith(("cfunc", "_ZN7cpython")))
    assert "_convert_inputs" not in loop_body, "the kernel is still a call in the loop"


def _functions(ir: str) -> dict[str, str]:
    """The functions defined in LLVM IR text: name -> body."""
    out, name, lines = {}, None, []
    for line in ir.splitlines():
        if line.startswith("define "):
            name, lines = re.search(r'@"?([^"(\s]+)', line).group(1), []
        elif line == "}" and name is not None:
            out[name], name = "\n".join(lines), None
        elif name is not None:
            lines.append(line)
    return out
