"""Sources: blocks without inputs whose outputs are functions of time only.

Time expressions (``"0.52*sin(2*t)*(1-exp(-0.01*t**3))"``) are parameters annotated
``TimeFunction``: the runner parses the text through its whitelist, differentiates it
symbolically and hands the block a :class:`~fmuloop.timefunc.TimeFunction`, whose generated
plain-math function fills every output in place.
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from fmuloop.errors import NonFiniteError
from fmuloop.timefunc import TimeFunction

from .base import Block, Kernels, Port, as_count, as_gain_vector, as_width
from .kernelops import copy_into

_EVAL_ERRORS = (ValueError, OverflowError, ZeroDivisionError, TypeError)


def time_param(block: Block, param: str, fn) -> TimeFunction:
    """The compiled time function given for ``param`` (the runner compiles the diagram's text;
    elsewhere build one with ``fmuloop.runner.frontend.expr.time_function``)."""
    if not isinstance(fn, TimeFunction):
        raise block.param_error(param, f"must be a compiled time function (TimeFunction), got "
                                       f"{type(fn).__name__}; the runner compiles the text of "
                                       "a diagram, in Python use time_function(text)")
    return fn


# ------------------------------------------------------------------ kernels (see blocks.base)
class ConstantParams(NamedTuple):
    """The value (a vector, or a matrix for a matrix constant)."""
    value: Any


class StepParams(NamedTuple):
    """The step time and the values before and after it."""
    time: float
    before: Any
    after: Any


def constant_output(t, x, u, y, p, w):
    """y = value."""
    copy_into(y[0], p.value)


def step_output(t, x, u, y, p, w):
    """y = after for t >= time, else before."""
    time, before, after = p.time, p.before, p.after
    if t >= time:
        copy_into(y[0], after)
    else:
        copy_into(y[0], before)


class SineParams(NamedTuple):
    """(amplitude, frequency, phase, bias) per channel, a tuple of float 4-tuples."""
    channels: Any


def sine_output(t, x, u, y, p, w):
    """y_i = bias_i + amplitude_i sin(frequency_i t + phase_i)."""
    yy = y[0]
    i = 0
    for a, f, ph, b in p.channels:
        yy[i] = b + a * math.sin(f * t + ph)
        i += 1


class _Compiled(Block, abstract=True):
    """A block whose kernels are generated from its time function (``_make_kernels``);
    pickles with its TimeFunction: the generated functions are rebuilt on unpickling."""

    def __getstate__(self):
        state = dict(self.__dict__)
        state.pop("kernels", None)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self.kernels = self._make_kernels()

    def _make_kernels(self) -> Kernels:  # pragma: no cover - every subclass defines it
        raise NotImplementedError

    #: the output port that carries the expressions' values (named in the error)
    expression_port = "y"

    def output(self, t, x, u, y):
        """The ``output`` kernel; an expression that cannot be evaluated at ``t`` (a domain
        error, an overflow) is a ``NonFiniteError`` naming the port and the texts."""
        try:
            self.kernels.output(t, x, u, y, self.kernel_params, ())
        except _EVAL_ERRORS as err:
            raise NonFiniteError(self.name, f"output {self.expression_port} = "
                                            f"{list(self.fn.texts)} ({err})", t) from err


class Constant(Block):
    """A constant signal y = value (scalar, vector or matrix).

    Equations
    ---------
    none: y(t) = value.

    Ports
    -----
    y : (n,) or (rows, cols), unit of ``value``. A scalar gives shape (1,).

    States
    ------
    none.

    Parameters
    ----------
    value : scalar, (n,) vector or (rows, cols) matrix, finite (expressions allowed:
        ``diag(1, 2)``, ``pi/2``).

    Choices
    -------
    none.
    """

    out_ports = {"y": Port("n")}
    kernels = Kernels(output=constant_output)

    def __init__(self, *, value=0.0):
        a = np.array(value, dtype=float)
        if a.ndim > 2:
            raise self.param_error("value", f"must be a scalar, vector or matrix, got shape "
                                            f"{a.shape}")
        if not np.all(np.isfinite(a)):
            raise self.param_error("value", "must be finite")
        self.value = np.atleast_1d(a)
        self.n = self.value.shape[0]
        if a.ndim == 2:
            self.rows, self.cols = a.shape
            self.out_ports = {"y": Port(("rows", "cols"))}
        self.kernel_params = ConstantParams(self.value)


class Trajectory(_Compiled):
    """A reference trajectory q(t) given as time expressions, with exact derivatives.

    Equations
    ---------
    none: q = q(t) as written, dq = dq/dt, ddq = d^2q/dt^2 (symbolic differentiation),
    x = [q; dq].

    Ports
    -----
    q : (n,) rad (unit of the expressions), position reference.
    dq : (n,) rad/s, its first derivative.
    ddq : (n,) rad/s^2, its second derivative.
    x : (2n,) [q; dq].

    States
    ------
    none.

    Parameters
    ----------
    q : list of n time expressions in ``t`` (one string per component, or numbers), e.g.
        ``["0.52*sin(2*t)*(1-exp(-0.01*t**3))", "deg(30)*sin(1.5*t)"]``; functions allowed:
        see ``fmuloop.runner.frontend.expr.TIME_FUNCTIONS`` (compiled by the runner).

    Choices
    -------
    Derivatives of ``abs``/``sign`` are taken almost everywhere (Dirac deltas dropped).
    Where an expression is undefined (``log(t)`` at t = 0) the run stops with a
    NonFiniteError naming this block.
    """

    expression_port = "q"

    out_ports = {"q": Port("n", "rad"), "dq": Port("n", "rad/s"),
                 "ddq": Port("n", "rad/s^2"), "x": Port("nx", "rad|rad/s")}

    def __init__(self, *, q: TimeFunction):
        self.fn = time_param(self, "q", q)
        self.n = self.fn.n
        self.nx = 2 * self.n
        self.kernels = self._make_kernels()

    def _make_kernels(self) -> Kernels:
        # q, dq, ddq, then x = [q; dq]; the expressions' numbers in p[0]
        k = self.fn.kernel([(0, 0, 0), (1, 1, 0), (2, 2, 0), (0, 3, 0), (1, 3, self.n)])
        self.kernel_params = (self.fn.constants_of(k),)
        return Kernels(output=k)



class Expression(_Compiled):
    """A signal y(t) given as time expressions (no derivatives).

    Equations
    ---------
    none: y = expr(t).

    Ports
    -----
    y : (n,) unit of the expressions.

    States
    ------
    none.

    Parameters
    ----------
    expr : list of n time expressions in ``t`` (or numbers), e.g. ``["2*sin(t)", "1"]``.

    Choices
    -------
    Where an expression is undefined the run stops with a NonFiniteError naming this block.
    """

    type_name = "expression"
    out_ports = {"y": Port("n")}

    def __init__(self, *, expr: TimeFunction):
        self.fn = time_param(self, "expr", expr)
        self.n = self.fn.n
        self.kernels = self._make_kernels()

    def _make_kernels(self) -> Kernels:
        k = self.fn.kernel([(0, 0, 0)])                      # its numbers in p[0]
        self.kernel_params = (self.fn.constants_of(k),)
        return Kernels(output=k)



class Step(Block):
    """A step y = before for t < time, after for t >= time.

    Equations
    ---------
    none.

    Ports
    -----
    y : (n,) unit of ``before``/``after``.

    States
    ------
    none.

    Parameters
    ----------
    time : s, the switching time.
    before, after : scalar or (n,), the values before and from ``time`` on.
    n : int >= 1, width.

    Choices
    -------
    The switch is evaluated at every solver stage (no zero-crossing location): with a
    fixed step, put ``time`` on a multiple of ``simulation.step`` for an exact edge.
    """

    out_ports = {"y": Port("n")}
    kernels = Kernels(output=step_output)

    def __init__(self, *, time: float = 1.0, before=0.0, after=1.0, n: int = 1):
        self.n = as_count(self, "n", n)
        self.time = float(time)
        if not math.isfinite(self.time):
            raise self.param_error("time", "must be finite")
        self.before = as_gain_vector(self, "before", before, self.n)
        self.after = as_gain_vector(self, "after", after, self.n)
        self.kernel_params = StepParams(self.time, self.before, self.after)


class Sine(Block):
    """A sine wave y = bias + amplitude * sin(frequency * t + phase).

    Equations
    ---------
    none.

    Ports
    -----
    y : (n,) unit of ``amplitude``.

    States
    ------
    none.

    Parameters
    ----------
    amplitude, bias : scalar or (n,).
    frequency : scalar or (n,) rad/s (expressions allowed: ``2*pi*0.5``).
    phase : scalar or (n,) rad.
    n : int >= 1, width (default: the length of the vector parameters, which must agree).

    Choices
    -------
    frequency is angular (rad/s), as in Simulink's Sine Wave block.
    """

    out_ports = {"y": Port("n")}
    kernels = Kernels(output=sine_output)

    def __init__(self, *, amplitude=1.0, frequency=1.0, phase=0.0, bias=0.0, n: int = 1):
        self.n = n = as_width(self, n, amplitude=amplitude, frequency=frequency, phase=phase,
                            bias=bias)
        self.amplitude = as_gain_vector(self, "amplitude", amplitude, n)
        self.frequency = as_gain_vector(self, "frequency", frequency, n)
        self.phase = as_gain_vector(self, "phase", phase, n)
        self.bias = as_gain_vector(self, "bias", bias, n)
        self.kernel_params = SineParams(tuple(zip(*(a.tolist() for a in (
            self.amplitude, self.frequency, self.phase, self.bias)))))
