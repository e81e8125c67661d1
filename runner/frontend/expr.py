"""Whitelisted expressions in diagram files, parsed with :mod:`ast` and never ``eval``-ed.

Two kinds of text are accepted:

* **constant expressions** (:func:`evaluate`, :func:`parse_value`), for block parameters:
  numbers, ``+ - * / **`` (elementwise, numpy broadcasting), ``@`` (matrix product), unary
  ``-``/``+``, parentheses, list/tuple literals ``[1, 2]`` and ``[[1, 2], [3, 4]]``, the names
  ``pi``, ``e``, ``inf`` and the functions of :data:`FUNCTIONS` (``diag(10, 15)``, ``eye(8)``,
  ``0.1*ones(3)``, ``deg(30)``, ``inv(M)``, ...);
* **time expressions** (:func:`time_function`), for sources: the same scalar arithmetic and
  scalar functions of :data:`TIME_FUNCTIONS`, plus the time ``t``
  (``0.52*sin(2*t)*(1-exp(-0.01*t**3))``). They are turned into sympy expressions,
  differentiated symbolically twice, and compiled to one plain-``math`` Python function that
  fills all components and derivatives (no numpy call, no allocation).

Everything else (attributes, subscripts, calls of unknown names, keywords, lambdas,
comprehensions, strings, comparisons, ...) raises :class:`DiagramError` saying what is not
allowed and what is. Sizes are bounded (:data:`MAX_ELEMENTS`, :data:`MAX_TEXT`,
:data:`MAX_NODES`), arithmetic overflow is an error, so no text can exhaust memory or time.

The only code generated from what a diagram says is that of :class:`TimeFunction`
(:mod:`fmuloop.timefunc`; the master's straight-line passes and the compiled backend generate code
from the plan's own objects, never from user text):
its source is printed from the sympy tree (built from the whitelisted AST, never from the user's
text), re-parsed and checked against its own whitelist (names ``t``, ``math``, locals;
``math.<function>`` calls; item assignments), and executed without builtins.
"""
from __future__ import annotations

import ast
import math
from typing import Any, Sequence

import numpy as np

from fmuloop.errors import DiagramError
from fmuloop.runner.frontend import timecode
from fmuloop.timefunc import TimeFunction, time_symbol

from fmuloop.runner.frontend.whitelist import (  # noqa: F401 (the limits are public here)
    BAD_BINOPS, BINOPS, CONSTANTS, FUNCS, FUNCTIONS, MAX_DEPTH, MAX_ELEMENTS, MAX_FLOPS,
    MAX_NODES, MAX_TEXT, MAX_TIME_NODES, MAX_TIME_POWER, NODE_NAMES, TIME_FUNCTIONS, Fn,
    summary)


class _Evaluator:
    """Walks a parsed expression. Numeric values are float64 ndarrays (0-d for scalars);
    in time mode, subtrees that use ``t`` become sympy expressions."""

    def __init__(self, text: str, where: str, file, line, time: bool):
        self.text, self.where, self.file, self.line, self.time = text, where, file, line, time
        self.uses_t: set[int] = set()
        self.power = 1.0

    # ------------------------------------------------------------------ errors
    def error(self, msg: str, node: ast.AST | None = None, allowed: str | None = None):
        seg = ast.get_source_segment(self.text, node) if node is not None else None
        at = f" in `{_short(seg)}`" if seg and seg != self.text.strip() else ""
        tail = f"; {allowed}" if allowed else ""
        return DiagramError(f"expression {_short(self.text)!r}: {msg}{at}{tail}",
                            file=self.file, line=self.line, where=self.where or None)

    def not_allowed(self, node: ast.AST) -> DiagramError:
        if isinstance(node, ast.Attribute):
            return self.error(f"attribute access `.{node.attr}` is not allowed", node,
                              summary(self.time))
        if isinstance(node, ast.Constant):
            kind = {str: "strings (quoted text) are", bytes: "bytes are",
                    bool: f"`{node.value}` is", complex: "complex numbers are",
                    type(None): "`None` is", type(...): "`...` is"}.get(
                        type(node.value), f"{type(node.value).__name__} is")
            return self.error(f"{kind} not allowed", node, summary(self.time))
        what = NODE_NAMES.get(type(node), f"`{type(node).__name__}` syntax is")
        return self.error(f"{what} not allowed", node, summary(self.time))

    # ------------------------------------------------------------------ parse
    def parse(self) -> ast.AST:
        if not isinstance(self.text, str):
            raise self.error(f"expected a text expression, got {type(self.text).__name__}")
        if len(self.text) > MAX_TEXT:
            raise self.error(f"longer than {MAX_TEXT} characters")
        self.text = self.text.strip()
        try:
            tree = ast.parse(self.text, mode="eval")
        except SyntaxError as err:
            raise self.error(f"syntax error: {err.msg}"
                             + (f" at column {err.offset}" if err.offset else ""),
                             allowed=summary(self.time)) from err
        except (ValueError, RecursionError, MemoryError) as err:
            raise self.error(f"cannot be parsed ({err})") from err
        nodes = list(ast.walk(tree))
        if len(nodes) > MAX_NODES:
            raise self.error(f"too long ({len(nodes)} syntax nodes, at most {MAX_NODES})")
        depth, stack = 0, [(tree.body, 1)]
        while stack:
            nd, d = stack.pop()
            depth = max(depth, d)
            stack.extend((c, d + 1) for c in ast.iter_child_nodes(nd))
        if depth > MAX_DEPTH:
            raise self.error(f"nested too deeply ({depth} levels, at most {MAX_DEPTH})")
        if self.time:
            for nd in _postorder(tree.body):
                if (isinstance(nd, ast.Name) and nd.id == "t") or any(
                        id(c) in self.uses_t for c in ast.iter_child_nodes(nd)):
                    self.uses_t.add(id(nd))
        return tree.body

    # ------------------------------------------------------------------ numeric
    def num(self, node: ast.AST) -> np.ndarray:
        if isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise self.not_allowed(node)
            try:
                f = float(v)
            except OverflowError as err:
                raise self.error("number too large", node) from err
            if not math.isfinite(f):
                raise self.error("number too large (write inf for infinity)", node)
            return np.asarray(f)
        if isinstance(node, ast.Name):
            if node.id in CONSTANTS:
                return np.asarray(CONSTANTS[node.id])
            if node.id == "t" and not self.time:
                raise self.error("`t` (time) is only allowed in time expressions (e.g. the "
                                 "`q` of a trajectory source)", node, summary(False))
            if node.id in FUNCS:
                raise self.error(f"`{node.id}` is a function: call it, e.g. "
                                 f"{FUNCS[node.id].usage}", node)
            raise self.error(f"unknown name `{node.id}`", None,
                             f"allowed names: {'t, ' if self.time else ''}pi, e, inf")
        if isinstance(node, ast.UnaryOp):
            if isinstance(node.op, ast.USub):
                return self.guard(np.negative, node, self.num(node.operand))
            if isinstance(node.op, ast.UAdd):
                return self.num(node.operand)
            raise self.error(f"unary `{_unary_sym(node.op)}` is not allowed", node,
                             summary(self.time))
        if isinstance(node, ast.BinOp):
            op = self.binop(node)
            a, b = self.num(node.left), self.num(node.right)
            if op == "@":
                if a.ndim == 0 or b.ndim == 0:
                    raise self.error("`@` needs vectors or matrices (use * for scalars)", node)
                if a.shape[-1] != b.shape[0]:
                    raise self.error(f"`@` of shapes {a.shape} and {b.shape} do not fit", node)
                self.size(a.shape[:-1] + b.shape[1:], node)
                self.work(math.prod(a.shape) * math.prod(b.shape[1:]), node)
                return self.guard(np.matmul, node, a, b)
            try:
                shp = np.broadcast_shapes(a.shape, b.shape)
            except ValueError as err:
                raise self.error(f"`{op}` of shapes {a.shape} and {b.shape} cannot be "
                                 "combined (elementwise, numpy broadcasting)", node) from err
            self.size(shp, node)
            f = {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide,
                 "**": np.power}[op]
            return self.guard(f, node, a, b)
        if isinstance(node, (ast.List, ast.Tuple)):
            items = [self.num(e) for e in node.elts]
            shapes = {i.shape for i in items}
            if len(shapes) > 1:
                raise self.error(f"list items have different shapes {sorted(shapes)}", node)
            if items and items[0].ndim >= 2:
                raise self.error("list literals nest at most two levels ([[1, 2], [3, 4]]); "
                                 "use diag/hstack/vstack for block matrices", node)
            self.size((len(items),) + (items[0].shape if items else ()), node)
            return np.array(items, dtype=float) if items else np.zeros(0)
        if isinstance(node, ast.Call):
            return self.call(node)
        raise self.not_allowed(node)

    def binop(self, node: ast.BinOp) -> str:
        if type(node.op) in BAD_BINOPS:
            raise self.error(BAD_BINOPS[type(node.op)], node, summary(self.time))
        if type(node.op) not in BINOPS:
            raise self.not_allowed(node)
        return BINOPS[type(node.op)]

    def size(self, shape, node) -> None:
        if math.prod(shape) > MAX_ELEMENTS:
            raise self.error(f"result of shape {tuple(shape)} is larger than "
                             f"{MAX_ELEMENTS} elements", node)

    def work(self, flops: int, node) -> None:
        if flops > MAX_FLOPS:
            raise self.error(f"too much work ({flops:.3g} multiplications, at most "
                             f"{MAX_FLOPS:.0e})", node)

    def guard(self, f, node, *args):
        try:
            with np.errstate(over="raise", divide="raise", invalid="raise", under="ignore"):
                return np.asarray(f(*args), dtype=float)
        except (FloatingPointError, ArithmeticError, np.linalg.LinAlgError) as err:
            raise self.error(f"arithmetic error ({err})", node) from err
        except ValueError as err:
            raise self.error(f"invalid operation ({err})", node) from err

    def func_of(self, node: ast.Call) -> Fn:
        if isinstance(node.func, ast.Attribute):
            raise self.error(f"attribute access `.{node.func.attr}` is not allowed (only "
                             "calls of named functions, like sin(x))", node, summary(self.time))
        if not isinstance(node.func, ast.Name):
            raise self.error("only calls of named functions are allowed, like sin(x)", node,
                             summary(self.time))
        name = node.func.id
        allowed = TIME_FUNCTIONS if self.time and id(node) in self.uses_t else FUNCTIONS
        if name not in FUNCS or name not in allowed:
            extra = (" of time" if name in FUNCS else "")
            raise self.error(f"`{name}` is not an allowed function{extra}", node,
                             "allowed: " + ", ".join(allowed))
        fn = FUNCS[name]
        if node.keywords:
            raise self.error(f"keyword arguments are not allowed; usage: {fn.usage}", node)
        for a in node.args:
            if isinstance(a, ast.Starred):
                raise self.not_allowed(a)
        n = len(node.args)
        if n < fn.lo or (fn.hi is not None and n > fn.hi):
            want = (f"{fn.lo}" if fn.lo == fn.hi else
                    f"{fn.lo} or more" if fn.hi is None else f"{fn.lo} to {fn.hi}")
            raise self.error(f"{name} takes {want} argument{'s' if want != '1' else ''}, "
                             f"got {n}; usage: {fn.usage}", node)
        return fn

    def call(self, node: ast.Call) -> np.ndarray:
        fn = self.func_of(node)
        args = [self.num(a) for a in node.args]
        name = fn.name
        if fn.fn is not None:
            if name == "inv":
                if args[0].ndim != 2 or args[0].shape[0] != args[0].shape[1]:
                    raise self.error(f"inv needs a square matrix, got shape {args[0].shape}",
                                     node)
                self.work(args[0].shape[0] ** 3, node)
            return self.guard(fn.fn, node, *args)
        if name in ("eye", "zeros", "ones"):
            dims = tuple(self.count(a, node, name) for a in args)
            self.size(dims * 2 if name == "eye" and len(dims) == 1 else dims, node)
            if name == "eye":
                return np.eye(dims[0], dims[-1])
            return (np.zeros if name == "zeros" else np.ones)(dims)
        if name == "linspace":
            k = self.count(args[2], node, name)
            self.size((k,), node)
            return self.guard(np.linspace, node, float(self.scalar(args[0], node, name)),
                              float(self.scalar(args[1], node, name)), k)
        if name == "kron":
            self.size((args[0].size * args[1].size,), node)
            return self.guard(np.kron, node, *args)
        if name in ("hstack", "vstack"):
            self.size((sum(a.size for a in args),), node)
            f = np.hstack if name == "hstack" else np.vstack
            return self.guard(f, node, [np.atleast_1d(a) for a in args])
        # diag
        if len(args) == 1:
            a = args[0]
            if a.ndim > 2:
                raise self.error("diag of an array with more than 2 dimensions", node)
            self.size((a.size, a.size) if a.ndim <= 1 else (a.shape[0],), node)
            return np.diag(np.atleast_1d(a))
        if all(a.ndim <= 1 for a in args):
            v = np.concatenate([np.atleast_1d(a) for a in args])
            self.size((v.size, v.size), node)
            return np.diag(v)
        mats = [np.atleast_2d(a) if a.ndim < 2 else a for a in args]
        if any(m.ndim != 2 for m in mats):
            raise self.error("diag of arrays with more than 2 dimensions", node)
        r, c = sum(m.shape[0] for m in mats), sum(m.shape[1] for m in mats)
        self.size((r, c), node)
        out, i, j = np.zeros((r, c)), 0, 0
        for m in mats:
            out[i:i + m.shape[0], j:j + m.shape[1]] = m
            i, j = i + m.shape[0], j + m.shape[1]
        return out

    def scalar(self, a: np.ndarray, node, name) -> np.ndarray:
        if a.size != 1:
            raise self.error(f"{name} needs scalar arguments, got shape {a.shape}", node)
        return a.reshape(())

    def count(self, a: np.ndarray, node, name) -> int:
        v = float(self.scalar(a, node, name))
        if not (math.isfinite(v) and v == int(v) and v >= 0):
            raise self.error(f"{name} needs non-negative integer sizes, got {v:g}", node)
        if v > MAX_ELEMENTS:
            raise self.error(f"{name} size {v:g} is larger than {MAX_ELEMENTS}", node)
        return int(v)

    # ------------------------------------------------------------------ symbolic
    def sym(self, node: ast.AST):
        """Time mode: a sympy expression of the scalar subtree ``node``."""
        import sympy as sp
        if id(node) not in self.uses_t:
            v = self.num(node)
            if v.size != 1:
                raise self.error(f"a time expression component must be a scalar, this part "
                                 f"has shape {v.shape}", node)
            return _sym_number(float(v.reshape(())), self, node)
        if isinstance(node, ast.Name):      # only t reaches here
            return time_symbol()
        if isinstance(node, ast.UnaryOp):
            if isinstance(node.op, ast.USub):
                return -self.sym(node.operand)
            if isinstance(node.op, ast.UAdd):
                return self.sym(node.operand)
            raise self.error(f"unary `{_unary_sym(node.op)}` is not allowed", node,
                             summary(True))
        if isinstance(node, ast.BinOp):
            op = self.binop(node)
            if op == "@":
                raise self.error("`@` is not allowed in time expressions (scalar components)",
                                 node, summary(True))
            if op == "**":
                p = 1.0
                if id(node.right) not in self.uses_t:
                    p = abs(float(self.scalar(self.num(node.right), node, "**")))
                saved = self.power
                self.power *= max(p, 1.0)
                if self.power > MAX_TIME_POWER:
                    raise self.error(f"powers of t too large (nested exponents multiply to "
                                     f"more than {MAX_TIME_POWER})", node)
                base = self.sym(node.left)
                self.power = saved
                return base ** self.sym(node.right)
            a, b = self.sym(node.left), self.sym(node.right)
            return {"+": a + b, "-": a - b, "*": a * b}[op] if op != "/" else a / b
        if isinstance(node, ast.Call):
            fn = self.func_of(node)
            args = [self.sym(a) for a in node.args]
            if fn.name == "deg":
                return args[0] * sp.pi / 180
            if fn.name == "log10":
                return sp.log(args[0]) / sp.log(10)
            f = {"sqrt": sp.sqrt, "exp": sp.exp, "log": sp.log, "sin": sp.sin, "cos": sp.cos,
                 "tan": sp.tan, "asin": sp.asin, "acos": sp.acos, "atan": sp.atan,
                 "sinh": sp.sinh, "cosh": sp.cosh, "tanh": sp.tanh, "abs": sp.Abs,
                 "sign": sp.sign, "atan2": sp.atan2}[fn.name]
            return f(*args)
        if isinstance(node, (ast.List, ast.Tuple)):
            raise self.error("a time expression component must be a scalar (lists only at "
                             "the top level: one item per component)", node)
        raise self.not_allowed(node)


def _short(text: str, n: int = 60) -> str:
    text = str(text).strip()
    return text if len(text) <= n else text[:n - 25] + " ... " + text[-20:]


def _postorder(node: ast.AST):
    stack, out = [node], []
    while stack:
        nd = stack.pop()
        out.append(nd)
        stack.extend(ast.iter_child_nodes(nd))
    return reversed(out)


def _unary_sym(op) -> str:
    return {ast.Not: "not", ast.Invert: "~"}.get(type(op), type(op).__name__)


def _sym_number(v: float, ev: _Evaluator, node):
    import sympy as sp
    if not math.isfinite(v):
        raise ev.error("a time expression constant must be finite", node)
    if v == int(v) and abs(v) < 2 ** 53:
        return sp.Integer(int(v))
    return sp.Float(v)


# ------------------------------------------------------------------------- public API
def evaluate(text: str, where: str = "", *, file: str | None = None,
             line: int | None = None) -> float | np.ndarray:
    """Value of the constant expression ``text``: a float for a scalar, else a float64 array.

    ``where`` (e.g. ``"blocks.ctrl.params.kp"``), ``file`` and ``line`` locate errors, which are
    :class:`DiagramError` saying what is not allowed and what is.
    """
    ev = _Evaluator(text, where, file, line, time=False)
    val = ev.num(ev.parse())
    return float(val) if val.ndim == 0 else val


def parse_value(obj: Any, where: str = "", *, file: str | None = None,
                line: int | None = None) -> Any:
    """Walk a YAML value (scalars, lists, dicts): strings are evaluated with :func:`evaluate`,
    numbers, booleans and None are left as they are; lists stay lists, dicts stay dicts."""
    if isinstance(obj, str):
        return evaluate(obj, where, file=file, line=line)
    if isinstance(obj, (list, tuple)):
        return [parse_value(v, f"{where}[{i}]", file=file, line=line) for i, v in enumerate(obj)]
    if isinstance(obj, dict):
        return {k: parse_value(v, f"{where}.{k}" if where else str(k), file=file, line=line)
                for k, v in obj.items()}
    return obj


_CACHE: dict[tuple[str, ...], TimeFunction] = {}


def time_function(text: str | Sequence[str | float], where: str = "", *,
                  file: str | None = None, line: int | None = None) -> TimeFunction:
    """Compile a time expression (one string, a string holding a top-level list
    ``"[sin(t), cos(t)]"``, or a list of strings/numbers, one per component) into a
    :class:`TimeFunction` with exact first and second derivatives."""
    comps: list[str]
    if isinstance(text, str):
        comps = [text]
    elif isinstance(text, (list, tuple)):
        comps = []
        for i, c in enumerate(text):
            if isinstance(c, bool) or not isinstance(c, (str, int, float)):
                raise DiagramError(f"time expression component {i} must be a text or a "
                                   f"number, got {type(c).__name__}", file=file, line=line,
                                   where=where or None)
            comps.append(c if isinstance(c, str) else repr(float(c)))
    else:
        raise DiagramError(f"a time expression must be a text or a list of texts, got "
                           f"{type(text).__name__}", file=file, line=line, where=where or None)
    if not comps:
        raise DiagramError("a time expression needs at least one component", file=file,
                           line=line, where=where or None)
    key = tuple(comps)
    if key in _CACHE:
        return _CACHE[key]
    f = None
    hit = timecode.load(key)
    if hit is not None:             # compiled before: no sympy (runner/frontend/timecode.py)
        try:
            f = TimeFunction.from_code(key, hit["n"], hit["constant"], hit["code"],
                                       lambda: _time_exprs(comps, where, file, line), where,
                                       on_code=timecode.record, constants=hit["constants"])
        except RuntimeError:        # not code TimeFunction generated: compiled again below
            f = None
    if f is None:
        f = TimeFunction(key, _time_exprs(comps, where, file, line), where, file, line,
                         on_code=timecode.record)
    if len(_CACHE) > 256:
        _CACHE.clear()
    _CACHE[key] = f
    return f


def _time_exprs(comps: list[str], where: str, file: str | None, line: int | None) -> list:
    """The sympy expressions of the components ``comps`` of a time expression."""
    exprs = []
    for i, c in enumerate(comps):
        w = f"{where}[{i}]" if len(comps) > 1 else where
        ev = _Evaluator(c, w, file, line, time=True)
        body = ev.parse()
        parts = body.elts if isinstance(body, (ast.List, ast.Tuple)) else [body]
        if isinstance(body, (ast.List, ast.Tuple)) and len(comps) > 1:
            raise ev.error("a list inside a list of components")
        if sum(1 for _ in ast.walk(body)) > MAX_TIME_NODES * max(1, len(parts)):
            raise ev.error(f"too long for a time expression (at most {MAX_TIME_NODES} syntax "
                           "nodes per component)")
        if not parts:
            raise ev.error("an empty list has no components")
        exprs.extend(ev.sym(p) for p in parts)
    return exprs


__all__ = ["evaluate", "parse_value", "time_function", "TimeFunction", "FUNCTIONS",
           "TIME_FUNCTIONS", "CONSTANTS", "MAX_ELEMENTS"]
