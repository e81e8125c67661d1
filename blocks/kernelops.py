"""Array operations for kernels (see :mod:`fmuloop.blocks.base`) that CPython and numba each
do fastest in their own way: here the NumPy form CPython runs; the compiled backend gives numba
plain loops for them (``runner/engine/compiled/jit.py``), since numba's generic slice
assignment, ``np.clip`` and its BLAS ``np.dot`` cost more than the arithmetic on the tiny
arrays of a block diagram, and array expressions allocate (which compiled kernels may not).
"""
from __future__ import annotations

import numpy as np


def copy_into(dst, src) -> None:
    """dst[...] = src for arrays of the same shape (1-D or 2-D) that do not overlap."""
    dst[...] = src


_expit = None


def sigmoid_into(x, out) -> None:
    """out = 1 / (1 + exp(-x)) elementwise, without overflow: ``scipy.special.expit``, imported
    at the first call (importing scipy.special is slow, and most processes never need it)."""
    global _expit
    if _expit is None:
        from scipy.special import expit as _expit
    _expit(x, out)


def clip_into(x, lower, upper, out) -> None:
    """out = min(max(x, lower), upper) elementwise (1-D; a NaN passes through)."""
    np.maximum(x, lower, out=out)
    np.minimum(out, upper, out=out)


def dot_into(a, b, out) -> None:
    """out = a @ b for a matrix and a vector (either order) or two matrices."""
    np.dot(a, b, out)


def inner(a, b) -> float:
    """sum(a * b) over all elements of two arrays of the same shape (1-D or 2-D)."""
    return float(np.vdot(a, b))


def sub_scaled_into(y, c, x) -> None:
    """y -= c * x for a float c and arrays of the same shape (1-D or 2-D)."""
    y -= c * x


def outer_into(a, b, out) -> None:
    """out = a b^T for vectors a (r,), b (c,) and out (r, c)."""
    np.multiply(a.reshape(-1, 1), b, out)


def outer_rows_into(a, b, g, out) -> None:
    """out = (a b^T) * g, the outer product with its rows scaled: vectors a (r,), b (c,), g an
    (r, 1) column, out (r, c); out[i, j] = (a[i] b[j]) g[i] (one pass compiled)."""
    np.multiply(a.reshape(-1, 1), b, out)
    np.multiply(out, g, out)


def flat_into(dst, off: int, a) -> int:
    """dst[off:off + a.size] = a in C order (a 1-D or 2-D); returns off + a.size."""
    end = off + a.size
    dst[off:end] = a.reshape(-1)
    return end


def sgn(v: float) -> float:
    """sign(v): 1, -1, 0 for 0 and NaN for NaN (as ``np.sign``)."""
    return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0 * v)
