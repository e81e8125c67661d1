"""Static math blocks: gain, sum, product, mux/demux, saturation (all direct feedthrough).

Ports whose number or width depends on parameters (sum, mux, demux) are set per instance in
``__init__``. Tiny vectors (width <= ``SMALL``) use plain float loops, which beat one numpy
call (~0.4 us) there; wider ones use ufuncs with ``out=``.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .base import Block, Kernels, Port, as_count, as_width
from .kernelops import clip_into, copy_into, dot_into

SMALL = 3  #: widths up to this use plain float loops


# ------------------------------------------------------------------ kernels (see blocks.base)
def gain_small(t, x, u, y, p, w):
    """y_i = k_i u_i over plain floats (p: the gains as a tuple)."""
    yy = y[0]
    i = 0
    for v in u[0].tolist():
        yy[i] = p[i] * v
        i += 1


class GainParams(NamedTuple):
    """The gain: a float, a vector or a matrix (the small form's p is the gains as a tuple)."""
    k: Any


def gain_vector(t, x, u, y, p, w):
    """y = k * u elementwise (k a float or an array)."""
    np.multiply(u[0], p.k, y[0])


def gain_matrix(t, x, u, y, p, w):
    """y = K @ u."""
    dot_into(p.k, u[0], y[0])


def sum_add(t, x, u, y, p, w):
    """y = in1 + in2."""
    np.add(u[0], u[1], y[0])


def sum_sub(t, x, u, y, p, w):
    """y = in1 - in2."""
    np.subtract(u[0], u[1], y[0])


def sum_sub_first(t, x, u, y, p, w):
    """y = in2 - in1."""
    np.subtract(u[1], u[0], y[0])


#: the operations of ``combine_output`` per input (the first input: 0 + in1, 0 - in1, 1 * in1,
#: 1 / in1)
ADD, SUB, MUL, DIV = 0, 1, 2, 3


def combine_output(t, x, u, y, p, w):
    """y = op1 in1 op2 in2 ... elementwise (sum: ops + and -, product: * and /), p = the
    operation per input."""
    yy = y[0]
    op = p[0]
    if op == ADD or op == MUL:
        copy_into(yy, u[0])
    elif op == SUB:
        np.negative(u[0], yy)
    else:
        np.divide(1.0, u[0], yy)
    for j in range(1, len(u)):
        op = p[j]
        if op == ADD:
            np.add(yy, u[j], yy)
        elif op == SUB:
            np.subtract(yy, u[j], yy)
        elif op == MUL:
            np.multiply(yy, u[j], yy)
        else:
            np.divide(yy, u[j], yy)


def mux_pairs(t, x, u, y, p, w):
    """y[k] = in_j[i] for each (j, i, k) of p (element copies: tiny widths)."""
    yy = y[0]
    for j, i, k in p:
        yy[k] = u[j][i]


def mux_slices(t, x, u, y, p, w):
    """y[off_j:off_j+1] = in_j, p = the offsets."""
    yy = y[0]
    for j in range(len(u)):
        copy_into(yy[p[j]:p[j + 1]], u[j])


def demux_pairs(t, x, u, y, p, w):
    """out_j[i] = u[k] for each (j, i, k) of p."""
    uu = u[0]
    for j, i, k in p:
        y[j][i] = uu[k]


def demux_slices(t, x, u, y, p, w):
    """out_j = u[off_j:off_j+1], p = the offsets."""
    uu = u[0]
    for j in range(len(y)):
        copy_into(y[j], uu[p[j]:p[j + 1]])


def saturation_small(t, x, u, y, p, w):
    """y_i = min(max(u_i, lower_i), upper_i) over plain floats, p = ((lower, upper), ...);
    a NaN passes through."""
    yy = y[0]
    i = 0
    for lo, hi in p:
        v = float(u[0][i])
        yy[i] = lo if v < lo else (hi if v > hi else v)
        i += 1


class SaturationParams(NamedTuple):
    """The limits, arrays of the width (the small form's p is a tuple of (lo, hi) pairs)."""
    lower: Any
    upper: Any


def saturation_vector(t, x, u, y, p, w):
    """y = min(max(u, lower), upper) with arrays, p: ``SaturationParams``."""
    clip_into(u[0], p.lower, p.upper, y[0])


def _pieces(widths: tuple[int, ...], pairs, slices) -> tuple[Kernels, tuple]:
    """Kernels and parameters of a mux/demux: (j, i, k) element triples for tiny total widths,
    else the offsets of the pieces."""
    off = np.concatenate([[0], np.cumsum(widths)]).astype(int).tolist()
    if off[-1] <= 2 * SMALL + 2:
        return Kernels(output=pairs), tuple((j, i, off[j] + i) for j, w in enumerate(widths)
                                            for i in range(w))
    return Kernels(output=slices), tuple(off)


def _widths(block: Block, value) -> tuple[int, ...]:
    if isinstance(value, (str, bytes)) or np.ndim(value) != 1 or np.size(value) == 0:
        raise block.param_error("widths", f"must be a non-empty list of integers, got {value!r}")
    return tuple(as_count(block, "widths", w) for w in np.asarray(value).tolist())


def _static(D: np.ndarray):
    """(A, B, C, D) of a block without state."""
    m, n = D.shape
    return np.zeros((0, 0)), np.zeros((0, n)), np.zeros((m, 0)), D


class Gain(Block):
    """A static gain y = k u (k scalar or vector: elementwise; k matrix: matrix product).

    Equations
    ---------
    none: y = k * u, or y = K @ u for a (m, n) matrix K.

    Ports
    -----
    u : (n,) input.  y : (n,), or (m,) for a matrix gain.

    States
    ------
    none.

    Parameters
    ----------
    k : scalar, (n,) vector (elementwise) or (m, n) matrix (``diag(10, 15)`` is a matrix).
    n : int >= 1, input width when ``k`` is a scalar (else taken from ``k``).

    Choices
    -------
    A (n,) vector gain is elementwise (same as ``diag(k)``); write ``[[...]]`` for a 1 x n row.
    """

    in_ports = {"u": Port("n")}
    out_ports = {"y": Port("m")}
    feedthrough = {"y": ("u",)}

    def __init__(self, *, k=1.0, n: int = 1):
        K = np.array(k, dtype=float)
        if not np.all(np.isfinite(K)):
            raise self.param_error("k", "must be finite")
        if K.ndim > 2:
            raise self.param_error("k", f"must be a scalar, vector or matrix, got shape {K.shape}")
        self.mode = ("scalar", "vector", "matrix")[K.ndim]
        if K.ndim == 0:
            self.n = self.m = as_count(self, "n", n)
            self.k = float(K)
        elif K.ndim == 1:
            self.n = self.m = K.shape[0]
            self.k = K
        else:
            self.m, self.n = K.shape
            self.k = K
        if 0 in (self.m, self.n):
            raise self.param_error("k", f"has an empty shape {K.shape}")
        if self.n <= SMALL and K.ndim < 2:
            self.kernels = Kernels(output=gain_small)
            self.kernel_params = tuple(np.broadcast_to(K, (self.n,)).tolist())
        else:
            self.kernels = Kernels(output=gain_matrix if K.ndim == 2 else gain_vector)
            self.kernel_params = GainParams(self.k)

    def linear_model(self):
        """(A, B, C, D) with no state: D = k I, diag(k) or K (exact for linearize and for
        the Jacobian of an algebraic loop)."""
        K = np.asarray(self.k, dtype=float)
        D = K if K.ndim == 2 else np.diag(np.broadcast_to(K, (self.n,)))
        return _static(D)


class Sum(Block):
    """A sum of inputs with signs, y = s1 in1 + s2 in2 + ...

    Equations
    ---------
    none: y = sum_i s_i in_i, s_i = +1 or -1.

    Ports
    -----
    in1, in2, ... : (n,) one input per sign.  y : (n,).

    States
    ------
    none.

    Parameters
    ----------
    signs : text of ``+`` and ``-``, one per input (``"+-"`` is in1 - in2; ``|`` and blanks
        are ignored, as in Simulink).
    n : int >= 1, width of every input.

    Choices
    -------
    none.
    """

    in_ports = {"in1": Port("n"), "in2": Port("n")}
    out_ports = {"y": Port("n")}
    feedthrough = {"y": ("in1", "in2")}

    def __init__(self, *, signs: str = "++", n: int = 1):
        if not isinstance(signs, str):
            raise self.param_error("signs", f"must be a text like '+-', got {signs!r}")
        s = signs.replace("|", "").replace(" ", "")
        if not s or set(s) - {"+", "-"}:
            raise self.param_error("signs", f"must be one or more of '+' and '-' (one per "
                                            f"input), got {signs!r}")
        self.n = as_count(self, "n", n)
        self.signs = s
        names = tuple(f"in{i + 1}" for i in range(len(s)))
        self.in_ports = {k: Port("n") for k in names}
        self.feedthrough = {"y": names}
        # two inputs: one ufunc call; y = in1 - in2 etc.
        self.kernels = Kernels(output={"++": sum_add, "+-": sum_sub, "-+": sum_sub_first}.get(
            s, combine_output))
        self.kernel_params = tuple(ADD if c == "+" else SUB for c in s)

    def linear_model(self):
        """(A, B, C, D) with no state: D = [s1 I, s2 I, ...]."""
        eye = np.eye(self.n)
        return _static(np.hstack([eye if c == "+" else -eye for c in self.signs]))


class Product(Block):
    """An elementwise product/quotient of inputs, y = in1 * in2 / in3 ...

    Equations
    ---------
    none: y_i = prod_j in_j,i ** (+1 for '*', -1 for '/').

    Ports
    -----
    in1, in2, ... : (n,) one input per operator.  y : (n,).

    States
    ------
    none.

    Parameters
    ----------
    ops : text of ``*`` and ``/``, one per input (``"*/"`` is in1 / in2; a leading ``/``
        takes the reciprocal of in1).
    n : int >= 1, width of every input.

    Choices
    -------
    A division by zero gives inf, which the runner reports as a non-finite signal.
    """

    in_ports = {"in1": Port("n"), "in2": Port("n")}
    out_ports = {"y": Port("n")}
    feedthrough = {"y": ("in1", "in2")}
    kernels = Kernels(output=combine_output)

    def __init__(self, *, ops: str = "**", n: int = 1):
        if not isinstance(ops, str) or not ops or set(ops.replace(" ", "")) - {"*", "/"}:
            raise self.param_error("ops", f"must be one or more of '*' and '/' (one per "
                                          f"input), got {ops!r}")
        self.ops = ops.replace(" ", "")
        self.n = as_count(self, "n", n)
        names = tuple(f"in{i + 1}" for i in range(len(self.ops)))
        self.in_ports = {k: Port("n") for k in names}
        self.feedthrough = {"y": names}
        self.kernel_params = tuple(DIV if c == "/" else MUL for c in self.ops)


class Mux(Block):
    """Concatenates inputs into one vector, y = [in1; in2; ...].

    Equations
    ---------
    none.

    Ports
    -----
    in1, in2, ... : (widths[i],).  y : (sum(widths),).

    States
    ------
    none.

    Parameters
    ----------
    widths : list of int >= 1, one per input.

    Choices
    -------
    none.
    """

    in_ports = {"in1": Port(1), "in2": Port(1)}
    out_ports = {"y": Port("n")}
    feedthrough = {"y": ("in1", "in2")}

    def __init__(self, *, widths: list[int] = (1, 1)):
        self.widths = _widths(self, widths)
        self.n = sum(self.widths)
        names = tuple(f"in{i + 1}" for i in range(len(self.widths)))
        self.in_ports = {k: Port(w) for k, w in zip(names, self.widths)}
        self.feedthrough = {"y": names}
        # (input j, element i, output k): element copies beat slice copies for tiny widths
        self.kernels, self.kernel_params = _pieces(self.widths, mux_pairs, mux_slices)


class Demux(Block):
    """Splits a vector into consecutive pieces, [out1; out2; ...] = u.

    Equations
    ---------
    none.

    Ports
    -----
    u : (sum(widths),).  out1, out2, ... : (widths[i],).

    States
    ------
    none.

    Parameters
    ----------
    widths : list of int >= 1, one per output.

    Choices
    -------
    A connection slice (``plant.x[0:2]``) does the same without a block.
    """

    in_ports = {"u": Port("n")}
    out_ports = {"out1": Port(1), "out2": Port(1)}
    feedthrough = {"out1": ("u",), "out2": ("u",)}

    def __init__(self, *, widths: list[int] = (1, 1)):
        self.widths = _widths(self, widths)
        self.n = sum(self.widths)
        names = tuple(f"out{i + 1}" for i in range(len(self.widths)))
        self.out_ports = {k: Port(w) for k, w in zip(names, self.widths)}
        self.feedthrough = {k: ("u",) for k in names}
        self.kernels, self.kernel_params = _pieces(self.widths, demux_pairs, demux_slices)


class Saturation(Block):
    """Clips each component to [lower, upper].

    Equations
    ---------
    none: y = min(max(u, lower), upper).

    Ports
    -----
    u : (n,) input.  y : (n,) clipped input, unit of ``u``.

    States
    ------
    none.

    Parameters
    ----------
    lower, upper : scalar or (n,), lower <= upper (``inf``/``-inf`` allowed: no limit).
    n : int >= 1, width (default: the length of vector limits, which must agree).

    Choices
    -------
    A NaN input passes through as NaN (so the runner's non-finite check still sees it).
    """

    in_ports = {"u": Port("n")}
    out_ports = {"y": Port("n")}
    feedthrough = {"y": ("u",)}
    infinite_params = ("lower", "upper")

    def __init__(self, *, lower=-1.0, upper=1.0, n: int = 1):
        self.n = n = as_width(self, n, lower=lower, upper=upper)
        self.lower = self._limit("lower", lower, n)
        self.upper = self._limit("upper", upper, n)
        if np.any(self.lower > self.upper):
            raise self.param_error("lower", f"must be <= upper, got lower {self.lower.tolist()}"
                                            f", upper {self.upper.tolist()}")
        if n <= SMALL:
            self.kernels = Kernels(output=saturation_small)
            self.kernel_params = tuple(zip(self.lower.tolist(), self.upper.tolist()))
        else:
            self.kernels = Kernels(output=saturation_vector)
            self.kernel_params = SaturationParams(self.lower, self.upper)

    def _limit(self, name, v, n) -> np.ndarray:
        a = np.array(v, dtype=float)
        if np.any(np.isnan(a)):
            raise self.param_error(name, "must not be NaN")
        return np.broadcast_to(a, (n,)).copy()
