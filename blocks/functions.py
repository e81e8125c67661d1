"""Static nonlinear functions of a signal: y = f(u) elementwise (direct feedthrough)."""
from __future__ import annotations

import numpy as np

from .base import Block, Kernels, Port, as_count


# ------------------------------------------------------------------ kernels (see blocks.base)
def function_tanh(t, x, u, y, p, w):
    np.tanh(u[0], y[0])


def function_sin(t, x, u, y, p, w):
    np.sin(u[0], y[0])


def function_cos(t, x, u, y, p, w):
    np.cos(u[0], y[0])


def function_exp(t, x, u, y, p, w):
    np.exp(u[0], y[0])


def function_atan(t, x, u, y, p, w):
    np.arctan(u[0], y[0])


def function_square(t, x, u, y, p, w):
    np.multiply(u[0], u[0], y[0])


def function_abs(t, x, u, y, p, w):
    np.absolute(u[0], y[0])


#: the functions by name, with their kernels
FUNCTIONS = {"tanh": function_tanh, "sin": function_sin, "cos": function_cos,
             "exp": function_exp, "atan": function_atan, "square": function_square,
             "abs": function_abs}


class MathFunction(Block):
    """A static function applied to each element, y = f(u).

    Equations
    ---------
    none: y_i = f(u_i), f one of tanh, sin, cos, exp, atan, square (u^2), abs.

    Ports
    -----
    u : (n,) input.  y : (n,) output.

    States
    ------
    none.

    Parameters
    ----------
    f : text, the function's name (``tanh``, ``sin``, ``cos``, ``exp``, ``atan``, ``square``,
        ``abs``).
    n : int >= 1, width.

    Choices
    -------
    A fixed list of functions, each a compiled kernel; an expression of u would need the
    expression parser inside the block library, which knows nothing of the runner.
    """

    in_ports = {"u": Port("n")}
    out_ports = {"y": Port("n")}
    feedthrough = {"y": ("u",)}

    def __init__(self, *, f: str = "tanh", n: int = 1):
        if f not in FUNCTIONS:
            raise self.param_error("f", f"unknown function {f!r}; expected one of "
                                        f"{', '.join(FUNCTIONS)}")
        self.f = f
        self.n = as_count(self, "n", n)
        self.kernels = Kernels(output=FUNCTIONS[f])
        self.kernel_params = ()
