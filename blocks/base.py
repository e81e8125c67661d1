"""The block contract shared by every block in the library.

A block is a causal dynamical system with continuous state ``x`` (possibly empty), inputs ``u``
and outputs ``y``. It declares, at class level (or per instance in ``__init__`` when the ports
depend on parameters, as for ``mux`` or ``fmu``):

* ``in_ports`` / ``out_ports``: ``{name: Port(shape, unit)}``; a shape is an int, a parameter
  symbol (``"n"`` is resolved from ``self.n``) or a tuple of those (matrices allowed);
* ``states``: ``{name: shape}`` of continuous states;
* ``feedthrough``: ``{output: (inputs read by output(),...)}``; outputs not listed read none;
* ``sample_period``: ``None`` for a continuous block, or a period for a sampled block whose
  ``output`` is evaluated only at sample hits (held in between) and whose ``update`` runs after
  all outputs at a hit;
* ``couplings``: ``{input: (param, ...)}``, parameters that must equal those of the block
  wired to that input (a name may be a pair ``(mine, theirs)``), with the reason (the equation
  that needs it) in ``coupling_reasons = {input: "..."}``; the compile step checks them
  (``runner/engine/couplings.py``);
* ``yaml_keys``: block-level YAML keys the block takes besides ``type``/``params`` (the ``fmu``
  block: ``path``, ``kind``, ...); each is a constructor parameter like those of ``params``;
* ``infinite_params``: parameters whose docstring gives ``inf`` a meaning (no limit, no
  noise); the runner refuses NaN everywhere and infinities elsewhere.

The runtime methods receive tuples of preallocated numpy views (one per declared port/state, in
declaration order) and fill them in place:

* ``output(t, x, u, y)`` and ``derivative(t, x, u, dx)`` are pure: they must not mutate ``self``;
* ``update(t, x, u)`` (sampled blocks only) changes held discrete state;
* ``accept(t, x, u)`` (optional) runs at every grid point after the outputs: input history;
* ``set_run_times(t0, t1)`` (optional) is told, before ``start``, when the run starts and
  ends (``t1`` None: open-ended, inside an exported FMU whose host gave no stop time);
* ``start(t0, rng)`` resets held state and returns initial continuous states (missing: zeros);
* ``initialize(t0, x, u)`` (optional) sets initial states from the initial inputs;
* ``stop()`` releases resources (always called, also after a failure);
* ``linear_model()`` (optional) returns ``(A, B, C, D)`` of a linear block, on its flattened
  states (a sampled block: its held state), inputs and outputs in declaration order, so that
  ``fmuloop linearize`` uses them exactly instead of differences;
* ``held_state()`` (sampled blocks, optional) returns the arrays ``update`` advances, so a
  discrete-time linearisation can perturb them (``()`` for a block without memory).

Blocks with events (model-exchange FMUs) set ``n_event_indicators`` and implement
``event_indicators``, ``handle_event``, ``next_event_time`` and ``step_completed``. In compiled
code ``event_indicators`` and ``step_completed`` may be kernels; ``handle_event`` always runs
in Python, and ``next_event_time`` is read in Python (at the start and after every event or
Python call), so it may change only in ``start``, ``initialize`` and ``handle_event``.

Blocks know nothing of YAML or of other blocks: the runner builds them from the diagram. A
parameter annotated ``TimeFunction`` (:mod:`fmuloop.timefunc`) receives a compiled time
expression. Blocks import nothing from the runner: only this package and the package root
(``fmuloop.errors``, ``fmuloop.timefunc``).

Kernels: one source of math for both backends
---------------------------------------------
A block supports the compiled backend (``simulation.backend: compiled``) by giving its math once,
as *kernel functions* that both the interpreted master and the generated machine code call:

* ``kernels = Kernels(output=f, derivative=g, update=h, accept=k)``, a class attribute, or set
  per instance in ``__init__`` when the choice of functions depends on parameters that shape
  the code (a scalar, vector or matrix gain; a D matrix that is zero): that choice is part of
  the diagram's *structure*, the numbers are not. An entry may be a tuple of functions called
  in order with the same arguments (a generated time function filling scratch, then the
  block's math). ``kernels = Kernels()`` declares a block with nothing to compute (a scope).
* A kernel has the runtime method's arguments plus ``p`` and ``w``::

      output(t, x, u, y, p, w)      derivative(t, x, u, dx, p, w)
      update(t, x, u, p, w)         accept(t, x, u, p, w)

  ``x``/``u``/``y``/``dx`` are the same tuples of views as for the methods. ``p`` is the
  parameter tuple (floats, ints, C-contiguous float64 arrays, tuples of those; read only),
  best a ``typing.NamedTuple`` declared beside the kernels so that the block packs it by name
  and the kernels read ``p.name`` (``blocks/observers.py``: ``ObserverParams``);
  ``w`` the work tuple, named the same way (everything the kernels may change: held discrete
  state, counters as 1-element arrays, scratch arrays, a ``numpy.random.Generator``). ``kernel_args()`` returns
  ``(p, w)`` after ``start()``: by default ``(self.kernel_params, self.kernel_work)``, which
  a block sets in ``__init__`` and/or ``start``. Held state lives in ``w`` and nowhere else,
  so the Python attributes see what compiled code did and vice versa (an attribute may name
  the same array). The *types* of ``p`` and ``w`` (scalar or array, array ranks, tuple
  lengths) are structure; their values are data, so a parameter change reuses compiled code.
* A kernel is a module-level function written in the subset of Python that CPython runs fast
  and numba compiles: float arithmetic, ``math`` functions, ``float()``, indexing and slicing
  of the views, loops over ``range``, ``q1, q2 = q.tolist()`` to unpack a small vector
  (``q`` a name: unpack the view tuple first, ``q, dq = x``; in compiled code ``tolist`` is
  the array itself), NumPy ufuncs with a positional ``out`` (``np.add(a, b, out)``),
  ``copy_into(dst, src)`` and ``dot_into(A, x, out)`` of :mod:`fmuloop.blocks.kernelops`
  (each with its NumPy and its numba form there) instead of slice assignment and ``np.dot``
  (slow in numba on tiny arrays),
  ``sigmoid_into(x, out)`` (scipy.special.expit), and ``rng.standard_normal()``. It allocates
  nothing (in compiled code it runs without reference counting, so an allocation does not
  compile) and
  calls other module-level functions of the package by their plain name (the compiled backend
  compiles those too). A kernel that does more than a few operations unpacks its tuples and
  hands plain arrays and numbers to the functions doing the work: a compiled call that numba
  does not inline and that passes nested tuples of arrays costs microseconds
  (``observers.dnn_observer_derivative``; blocks/nnkernels.py says more). Functions generated
  from source (time expressions) carry their text as ``__fmuloop_source__``.
  ``bench/bench_kernels.py`` times every kernel in both forms.
* A kernel returns ``None`` (it cannot fail) or an ``int`` status: 0 when it did its work,
  non-zero when it could not, having changed nothing but its output views. The block then
  overrides the Python method concerned: it calls the kernel and, on a non-zero status,
  raises its error (with the message only Python can format) or does the work in Python
  (grows a buffer). Compiled code stops at that call and runs the Python method on the same
  values, then resumes after it (``accept``) or reports the error. Non-finite values need no
  status: the master's per-step check names them.
* The master calls a kernel directly when the block does not override the method, else the
  method; ``Block.output`` etc. call the kernels too, so ``evaluate`` and tests see the same
  math. A block without ``kernels`` runs interpreted only (the run falls back and says why),
  and so does a subclass that overrides a runtime method without declaring ``kernels`` (or
  ``_make_kernels``) of its own: kernels it inherited are not its math.
* The helpers (``Kernels``, ``kernel_functions``, ``method_calls``) live in
  :mod:`fmuloop.blocks.kernels`; ``blocks.kernelops`` has the array operations kernels use.
"""
from __future__ import annotations

import inspect
import math
import re
import warnings
from typing import Any, ClassVar

import numpy as np

from .kernels import (KERNEL_METHODS, Kernels, has_method, kernel_functions,  # noqa: F401
                      method_calls, overrides, own_kernels, set_base_methods)
from fmuloop.errors import ParameterError, ParameterWarning, SolverError

REGISTRY: dict[str, type["Block"]] = {}

ShapeSpec = int | str | tuple


class Port:
    """Declaration of one port: its shape (ints or parameter symbols), SI unit and whether it may
    be left unconnected (an optional input then reads zeros)."""

    __slots__ = ("shape", "unit", "doc", "optional")

    def __init__(self, shape: ShapeSpec = 1, unit: str = "", doc: str = "", optional: bool = False):
        self.shape = shape
        self.unit = unit
        self.doc = doc
        self.optional = optional

    def __repr__(self) -> str:
        return f"Port({self.shape!r}, {self.unit!r})"


def coupling_pairs(names) -> tuple[tuple[str, str], ...]:
    """The ``(mine, theirs)`` pairs of one ``couplings`` entry: a name ``"k"`` is ``("k", "k")``;
    ``TypeError`` for anything but names and pairs of names."""
    if isinstance(names, str):
        raise TypeError(f"must be a tuple of parameter names, not the str {names!r}")
    out = []
    for n in names:
        pair = (n, n) if isinstance(n, str) else tuple(n)
        if len(pair) != 2 or not all(isinstance(p, str) and p for p in pair):
            raise TypeError(f"{n!r} is neither a parameter name nor a pair (mine, theirs)")
        out.append(pair)
    return tuple(out)


def format_value(v: Any) -> str:
    """A parameter value for a message: ``7``, ``[7, 7]``, ``[[-1, 0], [0, -1]]``, ``'tanh'``
    (12 significant digits, no negative zeros)."""
    if isinstance(v, str):
        return repr(v)
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        return repr(v)

    def fmt(x):
        return "[" + ", ".join(map(fmt, x)) + "]" if isinstance(x, list) else f"{x + 0.0:.12g}"
    return fmt(a.tolist())


def _snake(name: str) -> str:
    s = re.sub(r"(?<=[a-z0-9])([A-Z])", r"_\1", name)
    s = re.sub(r"(?<=[A-Z])([A-Z][a-z])", r"_\1", s)
    return s.lower()


class Block:
    """Base class of all blocks; subclasses register under ``type_name`` (default: snake case of
    the class name), which is the YAML ``type:``."""

    type_name: ClassVar[str] = ""
    in_ports: ClassVar[dict[str, Port]] = {}
    out_ports: ClassVar[dict[str, Port]] = {}
    states: ClassVar[dict[str, ShapeSpec]] = {}
    feedthrough: ClassVar[dict[str, tuple[str, ...]]] = {}
    #: {input port: (param or (mine, theirs), ...)} that must equal the driving block's
    couplings: ClassVar[dict[str, tuple]] = {}
    #: {input port: why (the equations that need the same values)}, quoted in the error
    coupling_reasons: ClassVar[dict[str, str]] = {}
    #: block-level YAML keys taken besides type/params (each a constructor parameter)
    yaml_keys: ClassVar[tuple[str, ...]] = ()
    #: parameters to which inf/-inf is meaningful (documented); all others must be finite
    infinite_params: ClassVar[tuple[str, ...]] = ()
    sample_period: float | None = None
    n_event_indicators: int = 0
    #: False lets a block that overrides the event methods opt out of the event path
    has_events: bool = True
    #: True for a block that runs native code from elsewhere (an FMU): a diagram holding one
    #: runs supervised (runner/app/supervise.py), and a crash names such blocks
    foreign_code: ClassVar[bool] = False
    #: set by the runner: the instance name in the diagram (used in error messages)
    name: str = "?"
    #: the kernel functions (see the module docstring); None: this block runs interpreted only
    kernels: Kernels | None = None
    #: the kernels' parameter and work tuples (``kernel_args``)
    kernel_params: tuple = ()
    kernel_work: tuple = ()
    #: True: the compiled backend hands the kernels every view flattened (1-D)
    kernel_flat_views: bool = False

    def __init_subclass__(cls, abstract: bool = False, **kwargs: Any):
        super().__init_subclass__(**kwargs)
        cls._kernels_own = own_kernels(cls)
        if abstract:
            return
        if not cls.__dict__.get("type_name"):
            cls.type_name = _snake(cls.__name__)
        for out, ins in cls.feedthrough.items():
            if out not in cls.out_ports and cls.out_ports:
                raise TypeError(f"{cls.__name__}.feedthrough names unknown output {out!r}")
            if isinstance(ins, str):
                raise TypeError(f"{cls.__name__}.feedthrough[{out!r}] must be a tuple, not a str")
            for i in ins:
                if i not in cls.in_ports and cls.in_ports:
                    raise TypeError(f"{cls.__name__}.feedthrough[{out!r}] names unknown input {i!r}")
        for port, names in cls.couplings.items():
            if port not in cls.in_ports and cls.in_ports:
                raise TypeError(f"{cls.__name__}.couplings names unknown input {port!r}")
            try:
                coupling_pairs(names)
            except TypeError as err:
                raise TypeError(f"{cls.__name__}.couplings[{port!r}] {err}") from None
        for port in cls.coupling_reasons:
            if port not in cls.couplings:
                raise TypeError(f"{cls.__name__}.coupling_reasons names {port!r}, which has no "
                                "couplings")
        if cls.type_name in REGISTRY and REGISTRY[cls.type_name] is not cls:
            raise TypeError(f"block type {cls.type_name!r} registered twice "
                            f"({REGISTRY[cls.type_name].__module__} and {cls.__module__})")
        REGISTRY[cls.type_name] = cls

    # ----------------------------------------------------------------- shapes
    def shape(self, spec: ShapeSpec) -> tuple[int, ...]:
        """Resolve a shape spec against this instance's attributes."""
        if not isinstance(spec, tuple):
            spec = (spec,)
        out = []
        for s in spec:
            v = getattr(self, s) if isinstance(s, str) else s
            out.append(int(v))
        return tuple(out)

    def in_shapes(self) -> dict[str, tuple[int, ...]]:
        return {k: self.shape(p.shape) for k, p in self.in_ports.items()}

    def out_shapes(self) -> dict[str, tuple[int, ...]]:
        return {k: self.shape(p.shape) for k, p in self.out_ports.items()}

    def state_shapes(self) -> dict[str, tuple[int, ...]]:
        return {k: self.shape(s) for k, s in self.states.items()}

    # --------------------------------------------------------------- runtime
    def start(self, t0: float, rng: np.random.Generator) -> dict[str, Any] | None:
        """Reset held state; return initial continuous states by name (missing: zeros)."""
        return None

    def set_run_times(self, t0: float, t1: float | None) -> None:
        """Optional: the run's start and stop time (``t1`` None: open-ended), before ``start``
        (an FMU hands the stop time to setupExperiment)."""

    def initialize(self, t0, x, u) -> None:
        """Optional: called once at the start time, in evaluation order right before the first
        ``output``, with the inputs valid; may set the continuous state views ``x`` from them
        (e.g. an integral state whose initial value depends on the initial error)."""

    def kernel_args(self) -> tuple[tuple, tuple]:
        """``(p, w)``, the parameter and work tuples the kernels get (valid after ``start``)."""
        return self.kernel_params, self.kernel_work

    def _run_kernels(self, method: str, *views) -> None:
        p, w = self.kernel_args()
        for k in kernel_functions(self, method, own=False):    # a subclass may call its base's
            k(*views, p, w)

    def output(self, t, x, u, y) -> None:
        """Fill the output views ``y`` from time, state views ``x`` and input views ``u``
        (default: the ``output`` kernels)."""
        self._run_kernels("output", t, x, u, y)

    def derivative(self, t, x, u, dx) -> None:
        """Fill the state-derivative views ``dx`` (default: the ``derivative`` kernels)."""
        self._run_kernels("derivative", t, x, u, dx)

    def update(self, t, x, u) -> None:
        """Sampled blocks: advance held state at a sample hit (after all outputs; default: the
        ``update`` kernels)."""
        self._run_kernels("update", t, x, u)

    def accept(self, t, x, u) -> None:
        """Optional: called at every grid point of the run after all outputs (and before the
        sampled updates), with the inputs valid; blocks that keep a history of their inputs
        (delay lines) store it here. Not called inside solver stages (default: the
        ``accept`` kernels)."""
        self._run_kernels("accept", t, x, u)

    def stop(self) -> None:
        """Release resources; called once at the end of every run, also after a failure."""

    def kernel_status(self, method: str, status: int, t, *views):
        """Compiled code only: a kernel of ``method`` returned ``status`` (not 0) on these
        views. Do what the Python method would have done: raise the block's error, or do the
        work in Python and return (the loop goes on after the call). Default: run the Python
        method, which raises its error; for ``accept`` it does the work (grows a history)."""
        getattr(self, method)(t, *views)
        if method != "accept":
            raise SolverError(f"block {self.name!r}: its compiled {method} kernel reported "
                              f"status {status} at t = {t:.6g} s that its Python method does "
                              "not")

    def linear_model(self):
        """Optional: ``(A, B, C, D)`` if the block is linear (exact Jacobians for
        ``linearize``); None (default): it is differentiated numerically."""
        return None

    def held_state(self):
        """Sampled blocks: the tuple of arrays ``update`` advances (``()`` if none); None
        (default): unknown, so a discrete-time linearisation refuses the block."""
        return None

    # events (model-exchange FMUs)
    def event_indicators(self, t, x, u, z) -> None:
        """Fill ``z`` with the event indicators (a sign change is a state event; default: the
        ``event_indicators`` kernels)."""
        self._run_kernels("event_indicators", t, x, u, z)

    def handle_event(self, t, x, u) -> None:
        """Handle an event at ``t``; may reset the continuous state views ``x`` in place."""

    def next_event_time(self) -> float:
        """Time of the next time event (``inf`` if none)."""
        return float("inf")

    def step_completed(self, t, x, u) -> bool:
        """Called after each accepted step; True requests an event at ``t`` (default: the
        ``step_completed`` kernels, any of which returns 1)."""
        p, w = self.kernel_args()
        return any(k(t, x, u, p, w) == 1 for k in kernel_functions(self, "step_completed",
                                                                    own=False))

    # --------------------------------------------------------------- helpers
    @classmethod
    def parameters(cls) -> dict[str, inspect.Parameter]:
        """Keyword-only constructor parameters (the YAML ``params:`` keys)."""
        sig = inspect.signature(cls.__init__)
        return {k: p for k, p in sig.parameters.items()
                if p.kind is inspect.Parameter.KEYWORD_ONLY}

    def param_error(self, param: str, msg: str) -> ParameterError:
        return ParameterError(self.name, param, msg)

    def param_warning(self, param: str, msg: str) -> None:
        """Warn (``ParameterWarning``) that ``param`` is accepted but ``msg``; the runner
        re-issues it at the parameter's line of the diagram."""
        warnings.warn(ParameterWarning(self.name, param, msg), stacklevel=3)

    def evaluate(self, t: float, x: dict | None = None, u: dict | None = None):
        """Run ``output`` and ``derivative`` once in isolation (for tests): returns
        ``(y, dx)`` as dicts of fresh arrays, checking shapes of what is passed in."""
        xs, us = [], []
        for k, shp in self.state_shapes().items():
            v = np.zeros(shp) if x is None or k not in x else np.array(x[k], dtype=float)
            if v.shape != shp:
                raise ValueError(f"state {k!r} has shape {v.shape}, expected {shp}")
            xs.append(v)
        for k, shp in self.in_shapes().items():
            v = np.zeros(shp) if u is None or k not in u else np.array(u[k], dtype=float)
            if v.shape != shp:
                raise ValueError(f"input {k!r} has shape {v.shape}, expected {shp}")
            us.append(v)
        ys = tuple(np.zeros(s) for s in self.out_shapes().values())
        dxs = tuple(np.zeros(s) for s in self.state_shapes().values())
        self.output(t, tuple(xs), tuple(us), ys)
        self.derivative(t, tuple(xs), tuple(us), dxs)
        return dict(zip(self.out_ports, ys)), dict(zip(self.states, dxs))


set_base_methods(Block)


# ------------------------------------------------------------------ parameter helpers
def as_array(block: Block, param: str, value, shape: tuple[int, ...]) -> np.ndarray:
    """Normalise a parameter to ``shape``: a scalar broadcasts, a vector of length n becomes the
    diagonal when a square (n, n) matrix is expected, otherwise the shape must match."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        if len(shape) == 2 and shape[0] == shape[1]:
            return a * np.eye(shape[0])
        return np.full(shape, float(a))
    if len(shape) == 2 and shape[0] == shape[1] and a.shape == (shape[0],):
        return np.diag(a)
    if a.shape != shape:
        raise block.param_error(param, f"has shape {a.shape}, expected {shape} "
                                       "(or a scalar / diagonal)")
    if not np.all(np.isfinite(a)):
        raise block.param_error(param, "must be finite")
    return a


def as_gain_vector(block: Block, param: str, value, n: int) -> np.ndarray:
    """A per-component gain: scalar, length-n vector, or a diagonal (n, n) matrix (whose
    diagonal is taken; off-diagonal entries are refused)."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 2:
        if a.shape != (n, n) or np.any(a != np.diag(np.diag(a))):
            raise block.param_error(param, f"must be a scalar, a length-{n} vector or a "
                                           f"diagonal {n}x{n} matrix, got shape {a.shape}")
        a = np.diag(a).copy()
    a = as_array(block, param, a, (n,))
    return a


def require_positive(block: Block, param: str, a, strict: bool = True) -> None:
    a = np.asarray(a)
    bad = (a <= 0) if strict else (a < 0)
    if np.any(bad):
        raise block.param_error(param, "must be positive" if strict else "must be non-negative")


def as_positive_floats(block: Block, **params) -> tuple[float, ...]:
    """Scalar parameters that must be positive (e.g. ``p1=..., p2=..., p3=...``), as floats in
    the order given."""
    for name, v in params.items():
        if np.ndim(v) != 0:
            raise block.param_error(name, f"must be a positive number, got {v!r}")
        require_positive(block, name, v)
    return tuple(float(v) for v in params.values())


def require_hurwitz(block: Block, param: str, A: np.ndarray) -> None:
    ev = np.linalg.eigvals(A)
    if np.any(ev.real >= 0):
        raise block.param_error(param, f"must be Hurwitz; eigenvalues {np.round(ev, 4).tolist()}")


# ------------------------------------------------------------------ integer parameters
def as_count(block: Block, param: str, value, minimum: int = 1) -> int:
    """An integer parameter >= minimum (2.0 is accepted as 2)."""
    try:
        f = float(value)
    except (TypeError, ValueError) as err:
        raise block.param_error(param, f"must be an integer, got {value!r}") from err
    if not (math.isfinite(f) and f == int(f) and f >= minimum):
        raise block.param_error(param, f"must be an integer >= {minimum}, got {value!r}")
    return int(f)


def as_width(block: Block, n, **params) -> int:
    """The common width of vector parameters (scalars broadcast); ``n`` (default 1) must agree
    with it when it is given as more than 1."""
    n = as_count(block, "n", n)
    sizes = {k: int(np.size(v)) for k, v in params.items() if np.ndim(v) >= 1}
    for k, s in sizes.items():
        if np.ndim(params[k]) != 1:
            raise block.param_error(k, f"must be a scalar or a vector, got shape "
                                       f"{np.shape(params[k])}")
        if s != n and n != 1:
            raise block.param_error(k, f"has length {s} but n is {n}")
        if s != n and n == 1:
            n = s
    return n


def as_int(block: Block, param: str, value, minimum: int) -> int:
    """An integer parameter >= minimum; booleans are refused (2.0 is accepted as 2)."""
    if isinstance(value, bool) or int(value) != value or value < minimum:
        raise block.param_error(param, f"must be an integer >= {minimum}, got {value!r}")
    return int(value)


# ------------------------------------------------------------------ sample periods
def as_sample_period(block: Block, value) -> float | None:
    """A sampled block's ``sample_period`` parameter: positive seconds, or None to inherit
    ``simulation.step`` (the block then sets ``inherit_sample_period``)."""
    if value is None:
        return None
    if not float(value) > 0:
        raise block.param_error("sample_period", f"must be positive, got {value!r}")
    return float(value)


def require_sample_period(block: Block) -> float:
    """At ``start``: the sample period, given or inherited; an error if it is still unset."""
    if block.sample_period is None or not block.sample_period > 0:
        raise block.param_error("sample_period", "is not set: give it or run under a "
                                                 "diagram whose simulation.step it inherits")
    return block.sample_period
