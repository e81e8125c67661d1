"""The bundled robot FMUs as FMUBlocks, and what the adapter tests drive them with (the
fixture ``built_fmus`` builds the FMUs once per session)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from fmuloop.fmus.block import FMUBlock
ROBOTS = ["two_link_robot", "two_link_robot_fmi3"]
IO = dict(inputs={"u": ["tau1", "tau2"], "tau_d": ["td1", "td2"]},
          outputs={"x": ["q1", "q2", "dq1", "dq2"]})
PARAMS = dict(p1=3.3, p2=0.21, p3=0.25, fd=(5.0, 1.2), fs=(8.45, 2.35))
START = {"p1": 3.3, "p2": 0.21, "p3": 0.25, "fd1": 5.0, "fd2": 1.2, "fs1": 8.45, "fs2": 2.35}


def fmu_file(built_fmus, name: str) -> Path:
    if name not in built_fmus:
        pytest.fail(f"built_fmus has no {name!r} (has {sorted(built_fmus)})")
    return Path(built_fmus[name])


def robot(built_fmus, name, kind, **kw) -> FMUBlock:
    args = dict(IO, start=dict(START), name="plant")
    args.update(kw)
    return FMUBlock(path=str(fmu_file(built_fmus, name)), kind=kind, **args)


def started(blk: FMUBlock, u=None, t0: float = 0.0):
    """``start`` and the ``initialize`` hook (the inputs at t0, zeros by default), as the
    master calls them: returns the initial state vector (kind me) or None."""
    blk.start(t0, None)
    x = tuple(np.zeros(s) for s in blk.state_shapes().values())
    if u is None:
        u = tuple(np.zeros(s) for s in blk.in_shapes().values())
    blk.initialize(t0, x, u)
    return x[0] if x else None


def torque(t: float) -> np.ndarray:
    return np.array([10.0 * math.sin(3.0 * t) + 2.0, -4.0 * math.cos(2.0 * t)])


def tau_d(t: float) -> np.ndarray:
    return np.array([0.5 * math.sin(t), 0.2])


def rk4_me(blk: FMUBlock, x0: np.ndarray, h: float, n: int) -> np.ndarray:
    """RK4 on the ME block with the inputs held over each step (zero-order hold, as CS does)."""
    x = x0.copy()
    dx = (np.zeros(4),)
    for k in range(n):
        t = k * h
        u = (torque(t), tau_d(t))
        ks = []
        for c, xs in ((0.0, x), (0.5, None), (0.5, None), (1.0, None)):
            if xs is None:
                xs = x + c * h * ks[-1]
            blk.derivative(t + c * h, (xs,), u, dx)
            ks.append(dx[0].copy())
        x = x + h / 6.0 * (ks[0] + 2 * ks[1] + 2 * ks[2] + ks[3])
    return x
