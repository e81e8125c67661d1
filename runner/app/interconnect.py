"""The diagram's linearisation assembled from its blocks' local models and its wires.

Index spaces: ``x`` the states (the plan's continuous states ``X``, then, in discrete time, the
held states of the sampled blocks), ``y`` every output element (the plan's signal buffer ``sig``),
``u`` every input element (block by block, port by port), ``q`` the perturbation channels.
Per block, ``x' = A x + B u`` (or ``x[k+1]``) and ``y = C x + D u``; the wires say ``u = W y``.
An opened input element has its row of ``W`` cut and reads a channel of ``q`` instead (``E``); an
opened output element is replaced by a channel for every reader (``F``). Blocks whose outputs
are held (sampled blocks in continuous time, delay lines) are constants whose outputs enter as
``w`` (``G``). The static loop ``(I - D W) y = C x + (D E + F) q + G w`` is solved once, in
signal-flow order (``D W`` is nilpotent when the diagram has no algebraic loop; with one, by a
dense solve), then

* continuous time: ``x' = (A + B W Y_x) x + B (W Y_q + E) q``;
* discrete time at ``dt``: the sampled blocks update from the instant solution at ``t_k``; the
  continuous states flow over ``[t_k, t_k + dt]`` with the sampled outputs held, discretised by
  python-control's zero-order hold (exact for the held inputs).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fmuloop.errors import LinearizationError


@dataclass
class Spaces:
    """Sizes and the wiring; filled by ``linearize``."""

    nx: int                                   # continuous states
    nh: int                                   # held states (discrete time)
    ny: int
    nu: int
    nq: int
    W: np.ndarray                             # (nu, ny)
    E: np.ndarray                             # (nu, nq)
    F: np.ndarray                             # (ny, nq)
    held_rows: dict = field(default_factory=dict)   # exogenous block -> (y rows, u rows, why)


class Assembly:
    """Block-diagonal local models placed into the global spaces."""

    def __init__(self, sp: Spaces):
        n = sp.nx + sp.nh
        self.sp = sp
        self.A = np.zeros((n, n))
        self.B = np.zeros((n, sp.nu))
        self.C = np.zeros((sp.ny, n))
        self.D = np.zeros((sp.ny, sp.nu))
        self.discrete_rows: list[int] = []    # y rows of blocks with held state models

    def place(self, m, xs: slice, us: slice, ys: slice, discrete: bool = False) -> None:
        self.A[xs, xs] = m.A
        self.B[xs, us] = m.B
        self.C[ys, xs] = m.C
        self.D[ys, us] = m.D
        if discrete:
            self.discrete_rows += list(range(ys.start, ys.stop))

    def opened_outputs(self, rows) -> None:
        self.C[rows, :] = 0.0
        self.D[rows, :] = 0.0


def _held(sp: Spaces) -> tuple[np.ndarray, list]:
    """``G`` (ny, nw) injecting the held outputs, and per exogenous block its columns."""
    rows = [r for ys, _, _ in sp.held_rows.values() for r in ys]
    G = np.zeros((sp.ny, len(rows)))
    G[rows, np.arange(len(rows))] = 1.0
    cols, k = [], 0
    for name, (ys, us, why) in sp.held_rows.items():
        cols.append((name, slice(k, k + len(ys)), us, why))
        k += len(ys)
    return G, cols


def _static(asm: Assembly, C, D, extra: list[np.ndarray]):
    """Solve the static loop: ``Y`` (ny, n + nq + extras) and ``U`` (nu, same)."""
    sp = asm.sp
    DW = D @ sp.W
    R = np.hstack([C, D @ sp.E + sp.F] + extra)
    # (I - D W)^-1 R as the series R + DW R + (DW)^2 R + ..., which ends when D W is
    # nilpotent (no algebraic loop): the evaluation in signal-flow order, so an entry that no
    # path reaches stays an exact zero (a dense solve would smear rounding over it); with an
    # algebraic loop the series does not end and the loop is solved densely
    Y = R.copy()
    for _ in range(sp.ny + 1):
        nxt = R + DW @ Y
        if np.array_equal(nxt, Y):
            break
        Y = nxt
    else:
        I_DW = np.eye(sp.ny) - DW
        if np.linalg.cond(I_DW) > 1e12:
            raise LinearizationError("the linearised algebraic loop has no unique solution "
                                     "(I - D W is singular: a loop gain of 1 through the "
                                     "blocks' feedthrough)")
        Y = np.linalg.solve(I_DW, R)
    n = C.shape[1]
    Einj = np.zeros((sp.nu, R.shape[1]))
    Einj[:, n:n + sp.nq] = sp.E
    return Y, sp.W @ Y + Einj


def _nonzero(M: np.ndarray) -> bool:
    return M.size > 0 and bool(np.any(np.abs(M) > 1e-13 * max(1.0, float(np.abs(M).max()))))


def _check_held(cols, U, influence, n_in: int) -> None:
    """Refuse a held block that lies in the loop: its inputs move with the states or the
    perturbations AND its held outputs reach the states or the chosen outputs."""
    for name, wcols, us, why in cols:
        if not us or not wcols.stop > wcols.start:
            continue
        moved = _nonzero(U[us, :n_in])
        matters = _nonzero(influence[:, wcols])
        if moved and matters:
            raise LinearizationError(why)


def continuous(asm: Assembly, out_rows: list[tuple[str, int]]):
    """(A, B, C, D) of the continuous-time linearisation."""
    sp = asm.sp
    G, cols = _held(sp)
    Y, U = _static(asm, asm.C, asm.D, [G])
    n, q = sp.nx, sp.nq
    A = asm.A + asm.B @ U[:, :n]
    B = asm.B @ U[:, n:n + q]
    Cy, Dy = _rows(Y, U, out_rows, n, q)
    influence = np.vstack([asm.B @ U[:, n + q:], _rows(Y, U, out_rows, n + q, G.shape[1])[1]])
    _check_held(cols, U, influence, n + q)
    return A, B, Cy, Dy


def discrete(asm: Assembly, out_rows: list[tuple[str, int]], dt: float):
    """(A, B, C, D) of the discrete-time linearisation at period ``dt``."""
    import control

    sp = asm.sp
    nx, nh, q = sp.nx, sp.nh, sp.nq
    n = nx + nh
    G, cols = _held(sp)
    Y, U = _static(asm, asm.C, asm.D, [G])             # at t_k, sampled outputs included
    drows = asm.discrete_rows
    Gd = np.zeros((sp.ny, len(drows)))
    Gd[drows, np.arange(len(drows))] = 1.0
    Cf, Df = asm.C.copy(), asm.D.copy()
    Cf[drows, :] = 0.0
    Df[drows, :] = 0.0
    Yf, Uf = _static(asm, Cf, Df, [G, Gd])              # the flow: sampled outputs held
    nw = G.shape[1]
    Ac = asm.A[:nx, :nx] + asm.B[:nx] @ Uf[:, :nx]
    Bc = asm.B[:nx] @ Uf[:, n:]                         # [q, w, held sampled outputs]
    if nx:
        sysd = control.sample_system(control.ss(Ac, Bc, np.zeros((0, nx)),
                                                np.zeros((0, Bc.shape[1]))), dt, method="zoh")
        Phi, Gam = np.asarray(sysd.A), np.asarray(sysd.B)
    else:
        Phi, Gam = np.zeros((0, 0)), np.zeros((0, Bc.shape[1]))
    Gq, Gw, Gdd = Gam[:, :q], Gam[:, q:q + nw], Gam[:, q + nw:]
    Yd = Y[drows]                                       # held sampled outputs at t_k
    A = np.zeros((n, n))
    B = np.zeros((n, q))
    A[:nx, :nx] = Phi
    A[:nx] += Gdd @ Yd[:, :n]
    B[:nx] = Gq + Gdd @ Yd[:, n:n + q]
    A[nx:, nx:] = asm.A[nx:, nx:]
    A[nx:] += asm.B[nx:] @ U[:, :n]
    B[nx:] = asm.B[nx:] @ U[:, n:n + q]
    Cy, Dy = _rows(Y, U, out_rows, n, q)
    w = slice(n + q, n + q + nw)
    influence = np.vstack([Gw + Gdd @ Yd[:, w], asm.B[nx:] @ U[:, w],
                           _rows(Y, U, out_rows, n + q, nw)[1]])
    _check_held(cols, U, influence, n + q)
    return A, B, Cy, Dy


def _rows(Y, U, out_rows, n, q):
    """The chosen outputs: rows of ``Y`` (output ports) or ``U`` (input ports)."""
    rows = [Y[i] if kind == "y" else U[i] for kind, i in out_rows]
    M = np.vstack(rows) if rows else np.zeros((0, Y.shape[1]))
    return M[:, :n], M[:, n:n + q]
