"""What an expression of a diagram may contain: the limits, the constants, the functions (with
their arities and usage lines), the operators, and the words for what is refused. The
evaluator that applies them is ``expr.py``."""
from __future__ import annotations

import ast
import math

import numpy as np

MAX_TEXT = 10_000          #: characters in one expression
MAX_NODES = 2_000          #: AST nodes in one expression
MAX_ELEMENTS = 1_000_000   #: elements of any intermediate array (eye(1000) is the largest eye)
MAX_FLOPS = 100_000_000    #: multiplications of one `@` or inv (inv: n <= 464)
MAX_DEPTH = 200            #: nesting depth of the syntax tree
MAX_TIME_NODES = 400       #: AST nodes per component of a time expression
MAX_TIME_POWER = 1_000     #: product of nested numeric exponents in a time expression

CONSTANTS = {"pi": math.pi, "e": math.e, "inf": math.inf}


# ----------------------------------------------------------------------- numeric functions
def _deg(x):
    """Degrees to radians (``deg(x)``)."""
    return x * (math.pi / 180.0)


#: elementwise functions of one argument (numpy ufuncs on float64 arrays)
UNARY = {
    "sqrt": np.sqrt, "exp": np.exp, "log": np.log, "log10": np.log10,
    "sin": np.sin, "cos": np.cos, "tan": np.tan, "asin": np.arcsin, "acos": np.arccos,
    "atan": np.arctan, "sinh": np.sinh, "cosh": np.cosh, "tanh": np.tanh,
    "abs": np.abs, "sign": np.sign, "deg": _deg,
}

#: functions allowed in time expressions (all scalar; ``deg(x)`` = x*pi/180 converts degrees)
TIME_FUNCTIONS = tuple(sorted([*UNARY, "atan2"]))


class Fn:
    """An allowed function: arity lo..hi (hi None: any), numpy callable (None: special-cased
    in ``expr._Evaluator.call``) and a usage line for error messages."""

    __slots__ = ("name", "lo", "hi", "fn", "usage")

    def __init__(self, name, lo, hi, fn, usage):
        self.name, self.lo, self.hi, self.fn, self.usage = name, lo, hi, fn, usage


def table() -> dict[str, Fn]:
    t = {k: Fn(k, 1, 1, f, f"{k}(x)") for k, f in UNARY.items()}
    t["atan2"] = Fn("atan2", 2, 2, np.arctan2, "atan2(y, x)")
    t["diag"] = Fn("diag", 1, None, None, "diag(10, 15), diag([10, 15]), diag(A, B) (block)")
    t["eye"] = Fn("eye", 1, 2, None, "eye(n), eye(n, m)")
    t["zeros"] = Fn("zeros", 1, 2, None, "zeros(n), zeros(n, m)")
    t["ones"] = Fn("ones", 1, 2, None, "ones(n), ones(n, m)")
    t["linspace"] = Fn("linspace", 3, 3, None, "linspace(start, stop, n)")
    t["inv"] = Fn("inv", 1, 1, np.linalg.inv, "inv(M)")
    t["transpose"] = Fn("transpose", 1, 1, np.transpose, "transpose(M)")
    t["kron"] = Fn("kron", 2, 2, None, "kron(A, B)")
    t["hstack"] = Fn("hstack", 1, None, None, "hstack(a, b, ...)")
    t["vstack"] = Fn("vstack", 1, None, None, "vstack(a, b, ...)")
    return t


FUNCS = table()
#: functions allowed in constant expressions
FUNCTIONS = tuple(sorted(FUNCS))

BINOPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**",
           ast.MatMult: "@"}
BAD_BINOPS = {ast.BitXor: "`^` is not an allowed operator (write powers as **)",
               ast.Mod: "`%` is not an allowed operator", ast.FloorDiv: "`//` is not an "
               "allowed operator", ast.LShift: "`<<` is not an allowed operator",
               ast.RShift: "`>>` is not an allowed operator",
               ast.BitAnd: "`&` is not an allowed operator",
               ast.BitOr: "`|` is not an allowed operator"}
NODE_NAMES = {   # what, with its verb
    ast.Attribute: "attribute access is", ast.Subscript: "indexing `x[...]` is",
    ast.Lambda: "lambda is", ast.ListComp: "comprehensions are",
    ast.SetComp: "comprehensions are", ast.DictComp: "comprehensions are",
    ast.GeneratorExp: "generator expressions are",
    ast.IfExp: "a conditional expression `a if c else b` is", ast.Compare: "comparisons are",
    ast.BoolOp: "`and`/`or` are", ast.Dict: "dict literals `{...}` are",
    ast.Set: "set literals `{...}` are", ast.JoinedStr: "f-strings are",
    ast.NamedExpr: "assignment expressions `:=` are", ast.Starred: "star arguments `*x` are",
    ast.Await: "await is", ast.Yield: "yield is", ast.YieldFrom: "yield is",
    ast.Slice: "slices are",
}


def summary(time: bool) -> str:
    names = "t, pi, e, inf" if time else "pi, e, inf"
    funcs = TIME_FUNCTIONS if time else FUNCTIONS
    ops = "+ - * / **" if time else "+ - * / ** @"
    return (f"allowed: numbers, {ops}, unary -, parentheses, "
            f"{'a top-level list of components' if time else 'lists [..]'}, names {names}, "
            f"functions {', '.join(funcs)}")
