"""Linear time-invariant blocks: continuous and discrete state space, zero-order hold."""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .base import Block, Kernels, Port, as_array
from .kernelops import copy_into, dot_into


# ------------------------------------------------------------------ kernels (see blocks.base)
class LTIParams(NamedTuple):
    """The matrices of x' = A x + B u (or x[k+1] = ...), y = C x + D u."""
    A: Any
    B: Any
    C: Any
    D: Any


class StateSpaceWork(NamedTuple):
    """Scratch of the state's size and of the output's size."""
    sx: Any
    sy: Any


class DiscreteWork(NamedTuple):
    """x[k] (the held state), x[k+1], scratch of the output's and of the state's size."""
    xk: Any
    xnext: Any
    sy: Any
    sx: Any


def affine_into(M, a, N, b, out, tmp):
    """out = M a + N b (``tmp`` a scratch of out's size; ``out`` must not be ``a``)."""
    dot_into(M, a, out)
    dot_into(N, b, tmp)
    np.add(out, tmp, out)


def state_space_output(t, x, u, y, p, w):
    """y = C x (D = 0)."""
    dot_into(p.C, x[0], y[0])


def state_space_output_d(t, x, u, y, p, w):
    """y = C x + D u."""
    affine_into(p.C, x[0], p.D, u[0], y[0], w.sy)


def state_space_derivative(t, x, u, dx, p, w):
    """x' = A x + B u."""
    affine_into(p.A, x[0], p.B, u[0], dx[0], w.sx)


def discrete_state_space_output(t, x, u, y, p, w):
    """y[k] = C x[k] (D = 0)."""
    dot_into(p.C, w.xk, y[0])


def discrete_state_space_output_d(t, x, u, y, p, w):
    """y[k] = C x[k] + D u[k]."""
    affine_into(p.C, w.xk, p.D, u[0], y[0], w.sy)


def discrete_state_space_update(t, x, u, p, w):
    """x[k+1] = A x[k] + B u[k]."""
    affine_into(p.A, w.xk, p.B, u[0], w.xnext, w.sx)
    copy_into(w.xk, w.xnext)


def zero_order_hold_output(t, x, u, y, p, w):
    """y = u at a sample hit (held in between)."""
    copy_into(y[0], u[0])


def _abcd(block, A, B, C, D):
    A = np.asarray(A, dtype=float)
    A = A.reshape(0, 0) if A.size == 0 else np.atleast_2d(A)
    n = A.shape[0]
    if A.shape != (n, n):
        raise block.param_error("A", f"must be square, got shape {A.shape}")
    B = np.asarray(B, dtype=float)
    if not (B.ndim == 2 and B.shape[0] == n):   # (n, m) as given, also for n = 0 (a gain)
        B = B.reshape(n, -1) if B.size else np.zeros((n, 1))
    m = B.shape[1]
    if C is None:
        C = np.eye(n)
    C = np.asarray(C, dtype=float)
    if not (C.ndim == 2 and C.shape[1] == n):
        C = C.reshape(-1, n)
    p = C.shape[0]
    D = as_array(block, "D", 0.0 if D is None else D, (p, m))
    return tuple(np.ascontiguousarray(M) for M in (A, B, C, D))


class StateSpace(Block):
    """Continuous LTI system x' = A x + B u, y = C x + D u.

    Equations
    ---------
    x' = A x + B u,  y = C x + D u.

    Ports
    -----
    u : (m,) input.  y : (p,) output.

    States
    ------
    x : (n,).

    Parameters
    ----------
    A : (n, n).  B : (n, m).  C : (p, n), default identity.  D : (p, m), default 0.
    x0 : (n,) initial state.

    Choices
    -------
    Direct feedthrough is declared only when D has a non-zero entry (``params.D``).
    """

    in_ports = {"u": Port("m")}
    out_ports = {"y": Port("p")}
    states = {"x": "n"}
    feedthrough = {"y": ("u",)}

    def __init__(self, *, A, B, C=None, D=None, x0=None):
        self.A, self.B, self.C, self.D = _abcd(self, A, B, C, D)
        self.n, self.m, self.p = self.A.shape[0], self.B.shape[1], self.C.shape[0]
        self.x0 = as_array(self, "x0", 0.0 if x0 is None else x0, (self.n,))
        if not np.any(self.D):
            self.feedthrough = {}
        self.kernels = Kernels(output=state_space_output_d if self.feedthrough
                               else state_space_output, derivative=state_space_derivative)
        self.kernel_params = LTIParams(self.A, self.B, self.C, self.D)
        self.kernel_work = StateSpaceWork(np.empty(self.n), np.empty(self.p))

    def start(self, t0, rng):
        return {"x": self.x0}

    def linear_model(self):
        """(A, B, C, D): the block is linear, so ``linearize`` uses these exactly."""
        return self.A, self.B, self.C, self.D

class DiscreteStateSpace(Block):
    """Sampled LTI system x[k+1] = A x[k] + B u[k], y[k] = C x[k] + D u[k].

    Equations
    ---------
    x[k+1] = A x[k] + B u[k],  y[k] = C x[k] + D u[k], at t_k = k T.

    Ports
    -----
    u : (m,) input.  y : (p,) output, held between samples.

    States
    ------
    none continuous; x[k] is held discrete state.

    Parameters
    ----------
    A, B, C, D as for ``state_space``; x0 : (n,); sample_period : T (s), default the
    simulation step.

    Choices
    -------
    Feedthrough is declared only when D is non-zero (``params.D``).
    """

    in_ports = {"u": Port("m")}
    out_ports = {"y": Port("p")}
    feedthrough = {"y": ("u",)}
    inherit_sample_period = True

    def __init__(self, *, A, B, C=None, D=None, x0=None, sample_period: float | None = None):
        self.A, self.B, self.C, self.D = _abcd(self, A, B, C, D)
        self.n, self.m, self.p = self.A.shape[0], self.B.shape[1], self.C.shape[0]
        self.x0 = as_array(self, "x0", 0.0 if x0 is None else x0, (self.n,))
        if sample_period is not None and not sample_period > 0:
            raise self.param_error("sample_period", "must be positive")
        self.sample_period = sample_period
        if not np.any(self.D):
            self.feedthrough = {}
        self.xk = self.x0.copy()
        self.kernels = Kernels(output=discrete_state_space_output_d if self.feedthrough
                               else discrete_state_space_output,
                               update=discrete_state_space_update)
        self.kernel_params = LTIParams(self.A, self.B, self.C, self.D)
        self.kernel_work = DiscreteWork(self.xk, np.empty(self.n), np.empty(self.p),
                                        np.empty(self.n))

    def start(self, t0, rng):
        self.xk[:] = self.x0
        return None

    def linear_model(self):
        """(A, B, C, D) of x[k+1] = A x[k] + B u[k], y = C x[k] + D u[k] (exact)."""
        return self.A, self.B, self.C, self.D

    def held_state(self):
        """The held state x[k] that ``update`` advances (for discrete-time linearisation)."""
        return (self.xk,)

class ZeroOrderHold(Block):
    """Samples its input every T and holds it.

    Equations
    ---------
    y(t) = u(t_k) for t_k <= t < t_k + T.

    Ports
    -----
    u : (n,) input.  y : (n,) held sample.

    States
    ------
    none.

    Parameters
    ----------
    n : width.  sample_period : T (s), default the simulation step.

    Choices
    -------
    The output at a hit is the current input (direct feedthrough at the hit).
    """

    in_ports = {"u": Port("n")}
    out_ports = {"y": Port("n")}
    feedthrough = {"y": ("u",)}
    inherit_sample_period = True
    kernels = Kernels(output=zero_order_hold_output)

    def __init__(self, *, n: int = 1, sample_period: float | None = None):
        self.n = int(n)
        if self.n < 1:
            raise self.param_error("n", "must be >= 1")
        self.sample_period = sample_period


    def held_state(self):
        """No memory: the held sample is the output itself (re-evaluated at every hit)."""
        return ()
