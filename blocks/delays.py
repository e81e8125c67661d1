"""Delay lines: a signal delayed by a time-varying delay, from its stored history (Chapter 6)."""
from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from fmuloop.errors import NonFiniteError, SolverError

from fmuloop.timefunc import TimeFunction

from .base import Kernels, Port, as_count
from .kernelops import copy_into
from .sources import _EVAL_ERRORS, _Compiled, time_param

#: statuses of the kernels (see blocks.base): why a call could not do its work
TAU_OUT_OF_BOUNDS, SHORTER_THAN_STEP, HISTORY_TOO_SHORT, GROW = 1, 2, 3, 4


# ------------------------------------------------------------------ kernels (see blocks.base)
class DelayLineParams(NamedTuple):
    """t0, the grid step h, the bound on |tau'|, then the numbers of the generated time
    kernels of ``output`` and ``accept`` (read by them as p[3] and p[4])."""
    t0: float
    h: float
    max_rate: float
    tau_output: Any
    tau_accept: Any


class DelayLineWork(NamedTuple):
    """The history ring (row k at k % capacity), [grid points stored], [tau_ms, dtau_ms]
    (written by the generated time kernels as w[2])."""
    hist: Any
    count: Any
    tau_ms: Any


def delay_line_output(t, x, u, y, p, w):
    """u_tau(t) = u(t - tau(t)), linear between stored grid points, 0 before the start, and
    the tau port. p: ``DelayLineParams``; w: ``DelayLineWork`` (or a subclass's work with
    these fields first), tau_ms filled by the generated time function before this kernel."""
    hist, count, tau_ms = w.hist, w.count, w.tau_ms
    t0, h = p.t0, p.h
    out = y[0]
    tau = 1e-3 * tau_ms[0]
    y[1][0] = 1e3 * tau
    if not tau > 0.0:
        return TAU_OUT_OF_BOUNDS
    s = (t - tau - t0) / h                  # position in grid steps
    r = round(s)
    if abs(s - r) < 1e-9:                   # on a grid point up to rounding
        s = float(r)
    if s < 0.0:
        out[:] = 0.0                        # inputs before the start are zero
        return 0
    k = int(s)
    frac = s - k
    last = count[0] - 1
    if k > last or (k == last and frac > 1e-9):
        return SHORTER_THAN_STEP
    cap = hist.shape[0]
    if last - k >= cap - 1:
        return HISTORY_TOO_SHORT
    a = hist[k % cap]
    if frac <= 1e-12:
        copy_into(out, a)
    else:
        np.subtract(hist[(k + 1) % cap], a, out)
        np.multiply(out, frac, out)
        np.add(out, a, out)
    return 0


def delay_line_accept(t, x, u, p, w):
    """Store u(t) at grid point t after checking tau > 0, |tau'| < max_rate and the ring's
    capacity (GROW: Python reallocates it)."""
    hist, count, tau_ms = w.hist, w.count, w.tau_ms
    h, max_rate = p.h, p.max_rate
    tau, dtau = 1e-3 * tau_ms[0], 1e-3 * tau_ms[1]
    if not tau > 0.0 or not abs(dtau) < max_rate:
        return TAU_OUT_OF_BOUNDS
    cap = hist.shape[0]
    if int(math.ceil(tau / h)) + 4 >= cap:
        return GROW
    copy_into(hist[count[0] % cap], u[0])
    count[0] += 1
    return 0


class DelayLine(_Compiled):
    """Time-varying input delay u_tau(t) = u(t - tau(t)) from the stored input history.

    Equations
    ---------
    u_tau(t) = u(t - tau(t)), the plant-side delayed input of (6-1)/(6-52); u(s) = 0 for s before
    the start time; tau(t) > 0 with |tau'(t)| < max_rate (Assumption 6.2: 1/3).

    Ports
    -----
    u : (n,) the signal to delay.  u_tau : (n,) the delayed signal (no direct feedthrough).
    tau : (1,) ms, the delay tau(t) (for plots).

    States
    ------
    none; the history of u at the grid points is held (``accept`` hook of the block contract).

    Parameters
    ----------
    n : int >= 1, width.
    tau_ms : time expression, the delay in milliseconds, e.g. "2*sin(t/10) + 10" (default 10).
    max_rate : float in (0, 1), bound on |tau'(t)| (default 1/3, Assumption 6.2).
    max_ms : float > 0, ms, the bound phi_1 of Assumption 6.2 (0 <= tau <= phi_1): the longest
        history the block may be asked for (default 1000).

    Choices
    -------
    * History is kept at the simulation grid points and interpolated linearly between them.
    * The delay must be at least one simulation step (then u_tau never reads the current
      input, so the block has no feedthrough and breaks algebraic loops).
    * The history and the bounds at run time are kernels (blocks.base), so the block runs in
      compiled code too; a history that must grow is reallocated in Python.
    * Assumption 6.2 is checked before the run: when the diagram is built, tau(t) and its exact
      derivative are evaluated at every grid point of [start_time, stop_time] and a delay
      below one step, above ``max_ms`` or with |tau'| >= ``max_rate`` is refused with an error
      at the ``tau_ms`` line naming the block, the time and the bound. The same bounds are
      checked again at every grid point while running (a block used outside the runner).
    * Inputs before the start are zero, so an input that starts non-zero (u(t0) != 0) reaches
      the output at t0 + tau as a jump; a fixed-step solver resolves that jump to first order
      (as any input discontinuity on the grid). A loop that starts at rest has no jump.
    """

    in_ports = {"u": Port("n")}
    out_ports = {"u_tau": Port("n"), "tau": Port(1, "ms")}
    feedthrough = {}
    uses_grid_step = True

    def __init__(self, *, n: int = 2, tau_ms: TimeFunction = "10", max_rate: float = 1.0 / 3.0,
                 max_ms: float = 1000.0):
        self.n = as_count(self, "n", n)
        self.fn = time_param(self, "tau_ms", tau_ms)
        if self.fn.n != 1:
            raise self.param_error("tau_ms", "must be one expression (the same delay for "
                                             "every channel)")
        if not 0.0 < float(max_rate) < 1.0:
            raise self.param_error("max_rate", f"must be in (0, 1), got {max_rate!r}")
        if not 0.0 < float(max_ms) < math.inf:
            raise self.param_error("max_ms", f"must be a positive number of ms, got {max_ms!r}")
        self.max_rate = float(max_rate)
        self.max_ms = float(max_ms)
        self.grid_step: float | None = None          # set by the runner (simulation.step)
        self._t0 = 0.0
        self._stored = np.zeros(1, dtype=np.int64)   # grid points stored (kernel work)
        self._tau_ms = np.zeros(2)                   # tau(t), tau'(t) in ms, ms/s
        self._set_history(np.zeros((0, self.n)))
        self.kernels = self._make_kernels()

    def _make_kernels(self) -> Kernels:
        """tau (and tau' for accept) into w[2] by the generated time function, then the math;
        the two time kernels read their numbers from p[3] and p[4] (``start``)."""
        out = self.fn.kernel([(0, 2, 0)], arrays="w", constants=3)
        acc = self.fn.kernel([(0, 2, 0), (1, 2, 1)], "t, x, u, p, w", "w", constants=4)
        self._tau_numbers = (self.fn.constants_of(out), self.fn.constants_of(acc))
        return Kernels(output=(out, delay_line_output), accept=(acc, delay_line_accept))

    @property
    def _count(self) -> int:
        """Grid points stored so far."""
        return int(self._stored[0])

    def _set_history(self, hist: np.ndarray) -> None:
        self._hist = hist
        self.kernel_work = DelayLineWork(hist, self._stored, self._tau_ms)

    def set_grid(self, step: float, t0: float, t1: float) -> None:
        """Called by the runner when it builds the diagram: the simulation step, and the check
        of Assumption 6.2 at every grid point of [t0, t1] (a ``ParameterError`` on ``tau_ms``
        naming the time and the bound, so the run is refused before it starts)."""
        self.grid_step = h = float(step)
        for k in range(int(round((t1 - t0) / h)) + 1):
            t = t0 + k * h
            try:
                v = self.fn.values(t)
            except _EVAL_ERRORS as err:
                raise self.param_error("tau_ms", f"= {self.fn.texts[0]!r} cannot be evaluated "
                                                 f"at t = {t:.6g} s ({err})") from err
            bad = self._violation(t, v[0], 1e-3 * v[1])
            if bad:
                raise self.param_error("tau_ms", f"{self.fn.texts[0]!r} is refused: {bad}")

    def _violation(self, t: float, tau_ms: float, rate: float) -> str:
        """What is wrong with tau = ``tau_ms`` ms, tau' = ``rate`` at ``t`` ('' if nothing)."""
        h_ms = 1e3 * self.grid_step
        a62 = (f"(Assumption 6.2: 0 <= tau <= max_ms = {self.max_ms:g} ms, |tau'| < max_rate "
               f"= {self.max_rate:.4g})")
        at = f"at t = {t:.6g} s"
        if not tau_ms >= 0.0:
            return f"{at} tau = {tau_ms:.6g} ms is negative {a62}"
        if tau_ms > self.max_ms:
            return (f"{at} tau = {tau_ms:.6g} ms exceeds max_ms = {self.max_ms:g} ms, the "
                    f"longest history allowed {a62}")
        if not abs(rate) < self.max_rate:
            return f"{at} |tau'| = {abs(rate):.4g} is not below max_rate {a62}"
        if tau_ms < h_ms * (1.0 - 1e-9):
            return (f"{at} tau = {tau_ms:.6g} ms is shorter than the simulation step {h_ms:g} "
                    "ms (a delay line needs tau >= one step); choose a smaller step")
        return ""

    def start(self, t0, rng):
        if not self.grid_step:
            raise SolverError(f"block {self.name!r}: the delay line needs the simulation step")
        self._t0 = float(t0)
        tau0 = self._tau(t0)[0]
        cap = 16 + 2 * int(math.ceil(max(tau0, self.grid_step) / self.grid_step))
        self._set_history(np.zeros((cap, self.n)))
        self._stored[0] = 0
        self.kernel_params = DelayLineParams(self._t0, float(self.grid_step), self.max_rate,
                                             *self._tau_numbers)
        return None

    def _tau(self, t: float) -> tuple[float, float]:
        """(tau(t), tau'(t)) in seconds and s/s."""
        try:
            v = self.fn.values(t)
        except _EVAL_ERRORS as err:
            raise self._tau_error(t, err) from err
        return 1e-3 * v[0], 1e-3 * v[1]

    def _tau_error(self, t: float, err: Exception) -> NonFiniteError:
        return NonFiniteError(self.name, f"delay tau_ms = {self.fn.texts[0]!r} ({err})", t)

    def _run(self, method: str, *args) -> int:
        """The kernels of ``method``: the time function (its math errors named here), then
        the block's kernel; returns its status."""
        tau_fn, kernel = getattr(self.kernels, method)
        p, w = self.kernel_args()
        try:
            tau_fn(*args, p, w)
        except _EVAL_ERRORS as err:
            raise self._tau_error(args[0], err) from err
        return kernel(*args, p, w)

    def output(self, t, x, u, y):
        self._raise_output(t, self._run("output", t, x, u, y))

    def _raise_output(self, t: float, status: int) -> None:
        """The error of an output kernel's status (none for 0)."""
        if status == TAU_OUT_OF_BOUNDS:
            self._bound_error(t, 1e-3 * self._tau_ms[0], None)
        elif status == SHORTER_THAN_STEP:
            raise SolverError(f"block {self.name!r}: delay {self._tau_ms[0]:.6g} ms at t = "
                              f"{t:.6g} s is shorter than the simulation step "
                              f"{1e3 * self.grid_step:g} ms; choose a smaller step")
        elif status == HISTORY_TOO_SHORT:
            raise SolverError(f"block {self.name!r}: history too short at t = {t:.6g} s")

    def accept(self, t, x, u):
        """Store u(t) at grid point t; check the delay bounds; grow the history if needed."""
        st = self._run("accept", t, x, u)
        if st == GROW:
            cap = self._hist.shape[0]
            need = int(math.ceil(1e-3 * self._tau_ms[0] / self.grid_step)) + 4
            self._grow(max(2 * cap, need + 16))
            st = self._run("accept", t, x, u)
        if st == TAU_OUT_OF_BOUNDS:
            self._bound_error(t, 1e-3 * self._tau_ms[0], 1e-3 * self._tau_ms[1])

    def _bound_error(self, t: float, tau: float, dtau: float | None):
        rate = "" if dtau is None else f", tau' = {dtau:.4g}"
        raise SolverError(f"block {self.name!r}: at t = {t:.6g} s the delay tau = "
                          f"{1e3 * tau:.6g} ms{rate}; required tau > 0 and |tau'| < "
                          f"{self.max_rate:.4g} (Assumption 6.2)")

    def _grow(self, cap: int) -> None:
        """Reallocate the ring (rare: only when the delay grows past the capacity)."""
        self._set_history(regrow_ring(self._hist, self._count, cap))


def regrow_ring(old: np.ndarray, count: int, cap: int) -> np.ndarray:
    """A ring of ``cap`` rows holding the last rows of ``old`` (a ring into which ``count``
    rows were written, row k at k % len(old)) at the same positions k % cap."""
    n_old = old.shape[0]
    new = np.zeros((cap,) + old.shape[1:])
    for k in range(max(0, count - n_old), count):
        new[k % cap] = old[k % n_old]
    return new
