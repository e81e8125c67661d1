"""Numerical differentiators of a sampled signal: the backward difference that feeds the PD law
of section 4.6 and the central difference that Table 4-1 compares against the observers."""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .base import Block, Kernels, Port, as_sample_period, require_sample_period
from .kernelops import copy_into


# ------------------------------------------------------------------ kernels (see blocks.base)
class DifferenceParams(NamedTuple):
    """1 / (depth T)."""
    gain: float


class DifferenceWork(NamedTuple):
    """history[j] = u_{k-1-j}; [samples seen]."""
    hist: Any
    count: Any


def sampled_difference_output(t, x, u, y, p, w):
    """y_k = (u_k - u_{k-depth}) / (depth T); 0 before the first update. p:
    ``DifferenceParams``, w: ``DifferenceWork``."""
    hist, count = w.hist, w.count
    out = y[0]
    if count[0] == 0:
        out[:] = 0.0                     # no history yet: derivative 0 at the first sample
        return
    np.subtract(u[0], hist[hist.shape[0] - 1], out)
    np.multiply(out, p.gain, out)


def sampled_difference_update(t, x, u, p, w):
    """Shift the history by one sample; the first sample fills all of it (no start-up
    spike)."""
    hist, count = w.hist, w.count
    if count[0] == 0:
        for j in range(hist.shape[0]):
            copy_into(hist[j], u[0])
    else:
        for j in range(hist.shape[0] - 1, 0, -1):
            copy_into(hist[j], hist[j - 1])
        copy_into(hist[0], u[0])
    count[0] += 1


class _SampledDifference(Block, abstract=True):
    """Shared set-up: the ``n`` channels, the sample period (own or inherited) and the history."""

    in_ports = {"u": Port("n")}
    out_ports = {"y": Port("n")}
    states = {}
    feedthrough = {"y": ("u",)}
    inherit_sample_period = True
    kernels = Kernels(output=sampled_difference_output, update=sampled_difference_update)
    #: number of past samples kept
    _depth = 1

    def __init__(self, *, n: int = 2, sample_period: float | None = None):
        if isinstance(n, bool) or int(n) != n or n < 1:
            raise self.param_error("n", f"must be a positive integer, got {n!r}")
        self.n = int(n)
        # None: the runner sets it to simulation.step before start()
        self.sample_period = as_sample_period(self, sample_period)
        self.inherit_sample_period = self.sample_period is None
        self._hist = np.zeros((self._depth, self.n))   # _hist[0] = u_{k-1}, _hist[1] = u_{k-2}
        self._count = np.zeros(1, dtype=np.int64)      # samples seen
        self.kernel_work = DifferenceWork(self._hist, self._count)

    def start(self, t0, rng):
        require_sample_period(self)
        self._hist[:] = 0.0
        self._count[0] = 0
        self.kernel_params = DifferenceParams(1.0 / (self._depth * self.sample_period))
        return None

    def held_state(self):
        """The past samples (for discrete-time linearisation)."""
        return (self._hist,)


class BackwardDifference(_SampledDifference):
    """Backward difference  y_k = (u_k - u_{k-1}) / T  of a sampled signal.

    Equations
    ---------
    Section 4.6: "the angular velocity used only in the control law is determined numerically
    by a standard backwards difference algorithm".

    Ports
    -----
    u : (n,) sampled signal (rad).  y : (n,) its backward difference (rad/s), direct
    feedthrough, held between samples.

    States
    ------
    None (held: the previous sample).

    Parameters
    ----------
    n : int >= 1 (2).  sample_period : s, positive, or omitted to inherit ``simulation.step``.

    Choices
    -------
    * Start-up: the missing sample u_{-1} is taken equal to u_0, so y_0 = 0 (no spike when the
      signal does not start at 0).
    """

    _depth = 1


class CentralDifference(_SampledDifference):
    """Delayed central difference  y_k = (u_k - u_{k-2}) / (2T), the velocity at t_{k-1}.

    Equations
    ---------
    Central difference (u(t+T) - u(t-T)) / (2T) made causal by a one-sample delay.

    Ports
    -----
    u : (n,) sampled signal (rad).  y : (n,) the estimate (rad/s), direct feedthrough, held
    between samples.

    States
    ------
    None (held: the two previous samples).

    Parameters
    ----------
    n : int >= 1 (2).  sample_period : s, positive, or omitted to inherit ``simulation.step``.

    Choices
    -------
    * Non-causal by definition: implemented as the delayed central difference, an estimate of
      u'(t_{k-1}) available at t_k. The ch4 diagram compares it against the true velocity at
      t_k (the time the estimate is available and used, as for the causal observers), so the
      one-sample lag T |q''| (~2e-3 rad/s for 4.6's trajectory) is part of its error; against
      noise of 1e-1...1e1 rad/s this is negligible.
    * Start-up: missing samples u_{-1}, u_{-2} equal u_0, so y_0 = 0 and y_1 = (u_1 - u_0)/(2T).
    """

    _depth = 2
