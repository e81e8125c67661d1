"""Compiled time functions: q(t) with exact derivatives, the value blocks receive for a time
expression parameter.

A block annotates such a parameter ``TimeFunction`` and gets a compiled object, never text: the
runner parses the text with its whitelisted evaluator
(:func:`fmuloop.runner.frontend.expr.time_function`) and hands the resulting sympy expressions
to :class:`TimeFunction`, which differentiates them twice and compiles them to plain-``math``
Python functions. This module sits at the package root so that blocks can use it without
importing the runner. The only code
generation of fmuloop is here: the source is printed from the sympy tree (built from the
whitelisted AST, never from the user's text), re-parsed and checked against its own whitelist
(names ``t``, ``math``, locals; ``math.<function>`` calls; item assignments), and executed
without builtins. A function generates each piece of code once (``code``); ``on_code(f)``
hears when there is new code (once ``f`` is complete, then at each new kernel), and
``TimeFunction.from_code`` rebuilds a time function from its code without importing sympy (the
runner keeps the code on disk: runner/frontend/timecode.py), checking each source again.
"""
from __future__ import annotations

import ast
import math
from typing import Any, Callable, Sequence

import numpy as np

from fmuloop.errors import DiagramError

_T_SYMBOL = None


def time_symbol():
    """The sympy symbol ``t`` (real) of every time expression, created on first use (sympy is
    imported only when a time expression is compiled)."""
    global _T_SYMBOL
    if _T_SYMBOL is None:
        import sympy as sp
        _T_SYMBOL = sp.Symbol("t", real=True)
    return _T_SYMBOL


_GEN_NODES = (ast.Module, ast.FunctionDef, ast.arguments, ast.arg, ast.Assign, ast.Return,
              ast.Tuple, ast.Name, ast.Load, ast.Store, ast.Constant, ast.BinOp, ast.UnaryOp,
              ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow, ast.USub, ast.UAdd, ast.Call,
              ast.Attribute, ast.Subscript, ast.IfExp, ast.Compare, ast.Eq)
_MATH_FUNCS = {"sqrt", "exp", "log", "sin", "cos", "tan", "asin", "acos", "atan", "atan2",
               "sinh", "cosh", "tanh", "fabs", "copysign", "pow", "pi", "e"}


def _printer(constants: list | None = None):
    """sympy's Python printer with plain-``math`` floats. With ``constants`` (a kernel's), every
    number but an integer exponent is printed as ``cst[i]`` and its value appended there: the
    code then depends on the expression's form only, the numbers are data (see ``kernel``).
    Integer powers are ``math.pow`` with a literal exponent (``b*b`` for a square), which
    CPython and numba compute alike."""
    from sympy import S
    from sympy.printing.precedence import precedence
    from sympy.printing.pycode import PythonCodePrinter

    class _Printer(PythonCodePrinter):
        def _number(self, value: float, text: str) -> str:
            if constants is None:
                return text
            constants.append(value)
            return f"cst[{len(constants) - 1}]"

        def _print_Float(self, e):
            return self._number(float(e), repr(float(e)))

        def _print_Rational(self, e):
            return self._number(float(e), repr(float(e)))

        def _print_Integer(self, e):
            return self._number(float(e), super()._print_Integer(e))

        def _print_Abs(self, e):
            return f"math.fabs({self._print(e.args[0])})"

        def _print_Pow(self, e, rational=False):
            if not (e.exp.is_Integer or e.exp in (S.Half, -S.Half)):
                return f"math.pow({self._print(e.base)}, {self._print(e.exp)})"
            if rational or e.exp in (S.Half, -S.Half, S.NegativeOne):
                return super()._print_Pow(e, rational)
            # an integer power the same in CPython and in numba: ``b**n`` is libm's pow in
            # CPython but repeated multiplication in numba (1 ulp apart in a quarter of the
            # cases: the Chapter 5 reference t**3), math.pow is libm's pow in both, except
            # that LLVM makes pow(b, 2.0) b*b (which libm's pow(b, 2) is not always)
            base = self._print(e.base)
            if e.exp == 2:
                b = self.parenthesize(e.base, precedence(e), strict=False)
                return f"({b}*{b})"
            return f"math.pow({base}, {float(e.exp)!r})"

    return _Printer({"fully_qualified_modules": True, "strict": True})


def _check_generated(src: str) -> None:
    """Defence in depth: the generated source may only use its own small whitelist."""
    for nd in ast.walk(ast.parse(src)):
        ok = isinstance(nd, _GEN_NODES)
        if isinstance(nd, ast.Name):
            ok = nd.id in ("t", "math", "y", "w", "p", "cst") or nd.id.startswith(("_c", "a"))
        elif isinstance(nd, ast.Attribute):
            ok = isinstance(nd.value, ast.Name) and nd.value.id == "math" \
                and nd.attr in _MATH_FUNCS
        elif isinstance(nd, ast.Call):
            ok = isinstance(nd.func, ast.Attribute) and not nd.keywords
        elif isinstance(nd, ast.Constant):
            ok = type(nd.value) in (int, float)
        elif isinstance(nd, ast.Subscript):
            ok = isinstance(nd.slice, ast.Constant) and isinstance(nd.value, ast.Name)
        if not ok:
            raise RuntimeError(f"generated time-function code failed its own check at "
                               f"{ast.dump(nd)[:80]}:\n{src}")


def _derivatives(texts: tuple[str, ...], exprs: list, where: str, file: str | None,
                 line: int | None) -> tuple:
    """(d0, d1, d2): the expressions and their first two derivatives (Dirac deltas dropped);
    ``DiagramError`` where one is undefined or complex."""
    import sympy as sp
    t = time_symbol()
    d0 = list(exprs)
    d1 = [sp.diff(e, t) for e in d0]
    d2 = [sp.diff(e, t) for e in d1]
    d1, d2 = ([e.replace(sp.DiracDelta, lambda *a: sp.S.Zero) for e in d] for d in (d1, d2))
    for k, d in enumerate((d0, d1, d2)):
        for i, e in enumerate(d):
            what = "the expression" if k == 0 else f"derivative {k}"
            text = texts[min(i, len(texts) - 1)]
            if e.has(sp.zoo, sp.nan, sp.oo, -sp.oo):
                raise DiagramError(f"time expression {text!r}: {what} of component {i} is "
                                   f"undefined ({e}), e.g. a division by zero", file=file,
                                   line=line, where=where or None)
            if e.has(sp.I):
                raise DiagramError(f"time expression {text!r}: {what} of component {i} is "
                                   f"complex ({e}), e.g. the square root of a negative "
                                   "number", file=file, line=line, where=where or None)
    return (tuple(d0), tuple(d1), tuple(d2))


class TimeFunction:
    """Components q_i(t) (i < n) of a time expression with exact derivatives, compiled once.

    ``exprs[k][i]`` is the sympy expression of d^k q_i / dt^k (k = 0, 1, 2; Dirac deltas of
    ``abs``/``sign`` are dropped: derivatives hold almost everywhere). Evaluation raises
    ``ValueError`` (math domain), ``OverflowError`` or ``ZeroDivisionError`` where the
    expression is undefined; callers turn that into a ``NonFiniteError``.

    Hot path: ``eval_into(t, q, dq, ddq)`` fills three preallocated (n,) arrays with one
    generated Python function (common subexpressions shared); ``writer(slots)`` generates such a
    function for any layout, e.g. ``[(0, 0), (1, 0), (2, 0), (0, 0), (1, n)]`` also fills
    ``x = [q; dq]``; ``values(t)`` returns the 3n floats ``(q..., dq..., ddq...)``.

    Kernels (the block contract of :mod:`fmuloop.blocks.base`): ``kernel(slots, ...)``
    generates the same code as a kernel function over a block's view tuples, plain ``math``
    that CPython runs and numba compiles, with its source as ``__fmuloop_source__``; its
    numbers are read from an array in ``p`` (``constants_of``), so they are data to the
    compiled backend's cache, not code.
    """

    def __init__(self, texts: tuple[str, ...], exprs: list, where: str = "",
                 file: str | None = None, line: int | None = None, *,
                 on_code: Callable[["TimeFunction"], None] | None = None):
        self._exprs = _derivatives(texts, exprs, where, file, line)
        self._exprs_of = None
        self._start(texts, len(self._exprs[0]), not any(e.has(time_symbol())
                                                         for e in self._exprs[0]),
                    where, {}, on_code, {})

    @classmethod
    def from_code(cls, texts: tuple[str, ...], n: int, constant: bool, code: dict[str, str],
                  exprs_of: Callable[[], list], where: str = "", *,
                  on_code: Callable[["TimeFunction"], None] | None = None,
                  constants: dict[str, list[float]] | None = None) -> "TimeFunction":
        """A time function from the code it generated before (``code``: its ``code``, generation
        key -> source, ``constants`` its ``constants``; every source is checked again before
        it runs), without sympy: ``exprs`` and code not in ``code`` come from ``exprs_of()``
        (the sympy expressions of ``texts``) when first needed."""
        for src in code.values():
            _check_generated(src)              # RuntimeError: not code this module generated
        self = cls.__new__(cls)
        self._exprs, self._exprs_of = None, exprs_of
        self._start(texts, n, constant, where, dict(code), on_code, dict(constants or {}))
        return self

    def _start(self, texts, n, constant, where, code, on_code, constants=None) -> None:
        self.texts = texts
        self.n = n
        self.constant = constant
        self.where = where
        self.source = ""
        self.code: dict[str, str] = code     # generation key -> source, each generated once
        #: generation key -> the numbers a kernel's source reads (``kernel``)
        self.constants: dict[str, list[float]] = constants or {}
        self._on_code = None                 # told once the function is complete
        known = len(code)
        self.eval_into: Callable[..., None] = self.writer([(0, 0), (1, 0), (2, 0)])
        self.values: Callable[[float], tuple] = self._generate(
            [(k, i) for k in range(3) for i in range(self.n)], None)
        self._on_code = on_code
        if on_code is not None and len(code) > known:
            on_code(self)

    @property
    def exprs(self) -> tuple:
        """``exprs[k][i]``: the sympy expression of d^k q_i / dt^k (see the class docstring)."""
        if self._exprs is None:
            self._exprs = _derivatives(self.texts, self._exprs_of(), self.where, None, None)
        return self._exprs

    def __repr__(self) -> str:
        return f"TimeFunction({list(self.texts)!r})"

    def __reduce__(self):
        # rebuilt from the sympy expressions (derivatives and code are generated again)
        return TimeFunction, (self.texts, list(self.exprs[0]), self.where)

    def writer(self, slots: Sequence[tuple[int, int]]) -> Callable[..., None]:
        """A generated ``w(t, a0, a1, ...)``: slot j = (order k, offset o) writes
        d^k q_i/dt^k into ``a_j[o + i]`` for every component i."""
        slots = [(int(k), int(o)) for k, o in slots]
        if any(k not in (0, 1, 2) or o < 0 for k, o in slots):
            raise ValueError(f"slots must be (order 0..2, offset >= 0), got {slots}")
        return self._generate(sorted({(k, i) for k, _ in slots for i in range(self.n)}), slots)

    def kernel(self, slots: Sequence[tuple[int, int, int]], args: str = "t, x, u, y, p, w",
               arrays: str = "y", constants: int = 0) -> Callable[..., None]:
        """A generated kernel ``_k(<args>)``: slot (order k, index j, offset o) writes
        d^k q_i/dt^k into ``<arrays>[j][o + i]`` for every component i; ``arrays`` is ``y``
        (the output views) or ``w`` (the work tuple). Its numbers are data: the kernel reads
        them from ``p[constants]``, where the block puts ``constants_of(kernel)``; so
        expressions of one form (``2*sin(t/10) + 5``, ``3*sin(t/5) + 10``) give one source, and
        a sweep over their numbers compiles one loop."""
        slots = [(int(k), int(j), int(o)) for k, j, o in slots]
        if any(k not in (0, 1, 2) or j < 0 or o < 0 for k, j, o in slots):
            raise ValueError(f"slots must be (order 0..2, index >= 0, offset >= 0), got {slots}")
        if arrays not in ("y", "w") or arrays not in [a.strip() for a in args.split(",")]:
            raise ValueError(f"arrays must be y or w and one of the arguments, got {arrays!r}")
        if type(constants) is not int or constants < 0 or \
                "p" not in [a.strip() for a in args.split(",")]:
            raise ValueError(f"constants must be an index into the argument p, got "
                             f"{constants!r} with arguments {args!r}")
        return self._generate(sorted({(k, i) for k, _, _ in slots for i in range(self.n)}),
                              [(k, o) for k, _, o in slots], head=(
                                  args, [f"    cst = p[{constants}]"] +
                                  [f"    a{n} = {arrays}[{j}]"
                                   for n, (_, j, _) in enumerate(slots)]))

    @staticmethod
    def constants_of(kernel: Callable[..., None]) -> np.ndarray:
        """The numbers ``kernel`` (made by ``kernel``) reads from ``p``, in its order."""
        return kernel.__fmuloop_constants__

    def _generate(self, needed: list[tuple[int, int]], slots, head=None):
        key = repr((needed, slots, head))
        src, consts = self.code.get(key), self.constants.get(key)
        lifted = head is not None                  # a kernel: its numbers are data
        if src is None or (lifted and consts is None):
            consts = [] if lifted else None
            src = self._print(needed, slots, head, consts)
        _check_generated(src)
        if key not in self.code or (lifted and key not in self.constants):
            self.code[key] = src
            if lifted:
                self.constants[key] = consts
            if self._on_code is not None:
                self._on_code(self)
        ns: dict[str, Any] = {"__builtins__": {}, "math": math}
        exec(compile(src, "<fmuloop time function>", "exec"), ns)  # generated, checked code
        self.source += src
        fn = ns["_w"]
        fn.__fmuloop_source__ = src
        if lifted:
            fn.__fmuloop_constants__ = np.array(consts, dtype=float).reshape(-1)
        return fn

    def _print(self, needed: list[tuple[int, int]], slots, head, constants=None) -> str:
        """The source of ``_generate``'s function, printed from the sympy expressions (its
        numbers appended to ``constants`` instead, if given)."""
        import sympy as sp
        pr = _printer(constants)
        try:
            reps, red = sp.cse([self.exprs[k][i] for k, i in needed],
                               symbols=sp.numbered_symbols("_c"))
            lines = [f"    {s} = {pr.doprint(e)}" for s, e in reps]
            res = {ki: pr.doprint(e) for ki, e in zip(needed, red)}
        except Exception as err:  # sympy's PrintMethodNotImplementedError and kin
            raise DiagramError(f"time expression {list(self.texts)!r} cannot be compiled "
                               f"({err})", where=self.where or None) from err
        if slots is None:
            args = "t"
            lines.append("    return (" + ", ".join(res[ki] for ki in needed) + ",)")
        else:
            args = "t" + "".join(f", a{j}" for j in range(len(slots)))
            for j, (k, o) in enumerate(slots):
                lines += [f"    a{j}[{o + i}] = {res[(k, i)]}" for i in range(self.n)]
        if head is not None:                       # a kernel: the arrays come from a tuple
            args, lines = head[0], head[1] + lines
        return f"def _w({args}):\n" + "\n".join(lines) + "\n"

    def value(self, t: float) -> np.ndarray:
        """q(t), shape (n,) (allocates; not for the hot path)."""
        return np.array(self.values(t)[:self.n], dtype=float)

    def d1(self, t: float) -> np.ndarray:
        """dq/dt at t, shape (n,)."""
        return np.array(self.values(t)[self.n:2 * self.n], dtype=float)

    def d2(self, t: float) -> np.ndarray:
        """d^2q/dt^2 at t, shape (n,)."""
        return np.array(self.values(t)[2 * self.n:], dtype=float)


__all__ = ["TimeFunction", "time_symbol"]
