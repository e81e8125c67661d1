"""Array operations for kernels (see :mod:`fmuloop.blocks.base`) that CPython and numba each
do fastest in their own way, both forms side by side: ``op`` is the NumPy form CPython runs,
``_op_numba`` the numba form, plain loops (numba's generic slice assignment, ``np.clip`` and
its BLAS ``np.dot`` cost more than the arithmetic on the tiny arrays of a block diagram, and
array expressions allocate, which compiled kernels may not). A numba form is a function of
the argument *types* (``.ndim``) returning the implementation, as numba's ``overload`` takes
it; ``NUMBA_FORMS`` pairs them and the compiled backend registers them
(``runner/engine/compiled/jit.py``). Nothing here imports numba. A new operation is its two
forms here and its entry in ``NUMBA_FORMS``.
"""
from __future__ import annotations

import math

import numpy as np


def copy_into(dst, src) -> None:
    """dst[...] = src for arrays of the same shape (1-D or 2-D) that do not overlap."""
    dst[...] = src


def _copy_into_numba(dst, src):
    """numba: ``copy_into`` as plain loops (typed by the arguments' ranks)."""
    if dst.ndim == 1:
        def copy1(dst, src):
            for i in range(dst.shape[0]):
                dst[i] = src[i]
        return copy1
    if dst.ndim == 2:
        def copy2(dst, src):
            for i in range(dst.shape[0]):
                for j in range(dst.shape[1]):
                    dst[i, j] = src[i, j]
        return copy2


_expit = None


def sigmoid_into(x, out) -> None:
    """out = 1 / (1 + exp(-x)) elementwise, without overflow: ``scipy.special.expit``, imported
    at the first call (importing scipy.special is slow, and most processes never need it)."""
    global _expit
    if _expit is None:
        from scipy.special import expit as _expit
    _expit(x, out)


def _sigmoid_into_numba(x, out):
    """numba: ``sigmoid_into`` as one loop of expit's own formula 1 / (1 + exp(-x)) with libm's
    exp, as scipy computes it: the same numbers bit for bit (exp(-x) = inf gives 0, no
    overflow error in compiled code)."""
    def impl(x, out):
        for i in range(x.size):
            out[i] = 1.0 / (1.0 + math.exp(-x[i]))
    return impl


def add_into(a, b, out) -> None:
    """out = a + b elementwise (1-D)."""
    np.add(a, b, out)


def sub_into(a, b, out) -> None:
    """out = a - b elementwise (1-D)."""
    np.subtract(a, b, out)


def mul_into(a, b, out) -> None:
    """out = a * b elementwise (1-D; out may be a or b)."""
    np.multiply(a, b, out)


def scale_into(a, c, out) -> None:
    """out = a * c for a float c (1-D; out may be a)."""
    np.multiply(a, c, out)


def one_minus_into(a, out) -> None:
    """out = 1 - a elementwise (1-D; out may be a)."""
    np.subtract(1.0, a, out)


def tanh_into(a, out) -> None:
    """out = tanh(a) elementwise (1-D)."""
    np.tanh(a, out)


def scale_rows_into(g, a, out) -> None:
    """out = g * a for an (r, 1) column g and an (r, c) matrix a: the rows of a scaled."""
    np.multiply(g, a, out)


def _elementwise_numba(expr: str, nargs: int):
    """numba: a 1-D elementwise operation of ``nargs`` inputs ``a0, a1, ..`` into ``out``, as
    one loop (``expr`` in the loop's ``i``)."""
    names = ", ".join(f"a{k}" for k in range(nargs))
    env = {"math": math, "__name__": __name__}      # a package symbol (inlined in the loop)
    exec(f"def impl({names}, out):\n    for i in range(out.shape[0]):\n"
         f"        out[i] = {expr}\n\n\ndef form({names}, out):\n    return impl\n", env)
    return env["form"]


def _scale_rows_into_numba(g, a, out):
    """numba: ``scale_rows_into`` as plain loops."""
    def impl(g, a, out):
        for i in range(a.shape[0]):
            gi = g[i, 0]
            for j in range(a.shape[1]):
                out[i, j] = gi * a[i, j]
    return impl


def clip_into(x, lower, upper, out) -> None:
    """out = min(max(x, lower), upper) elementwise (1-D; a NaN passes through)."""
    np.maximum(x, lower, out=out)
    np.minimum(out, upper, out=out)

def _clip_into_numba(x, lower, upper, out):
    """numba: ``clip_into`` as plain loops (typed by the arguments' ranks)."""
    def impl(x, lower, upper, out):
        for i in range(x.shape[0]):
            v = x[i]
            lo, hi = lower[i], upper[i]
            out[i] = lo if v < lo else (hi if v > hi else v)
    return impl


def dot_into(a, b, out) -> None:
    """out = a @ b for a matrix and a vector (either order) or two matrices."""
    np.dot(a, b, out)

def _dot_into_numba(a, b, out):
    """numba: ``dot_into`` as plain loops (typed by the arguments' ranks)."""
    if a.ndim == 2 and b.ndim == 1:
        def matvec(a, b, out):
            for i in range(a.shape[0]):
                s = 0.0
                for j in range(a.shape[1]):
                    s += a[i, j] * b[j]
                out[i] = s
        return matvec
    if a.ndim == 1 and b.ndim == 2:
        def vecmat(a, b, out):
            for j in range(b.shape[1]):
                s = 0.0
                for i in range(b.shape[0]):
                    s += a[i] * b[i, j]
                out[j] = s
        return vecmat
    if a.ndim == 2 and b.ndim == 2:
        def matmat(a, b, out):
            for i in range(a.shape[0]):
                for k in range(b.shape[1]):
                    s = 0.0
                    for j in range(a.shape[1]):
                        s += a[i, j] * b[j, k]
                    out[i, k] = s
        return matmat


def inner(a, b) -> float:
    """sum(a * b) over all elements of two arrays of the same shape (1-D or 2-D)."""
    return float(np.vdot(a, b))

def _inner_numba(a, b):
    """numba: ``inner`` as plain loops (typed by the arguments' ranks)."""
    if a.ndim == 1:
        def inner1(a, b):
            s = 0.0
            for i in range(a.shape[0]):
                s += a[i] * b[i]
            return s
        return inner1

    def inner2(a, b):
        s = 0.0
        for i in range(a.shape[0]):
            for j in range(a.shape[1]):
                s += a[i, j] * b[i, j]
        return s
    return inner2


def sub_scaled_into(y, c, x) -> None:
    """y -= c * x for a float c and arrays of the same shape (1-D or 2-D)."""
    y -= c * x

def _sub_scaled_into_numba(y, c, x):
    """numba: ``sub_scaled_into`` as plain loops (typed by the arguments' ranks)."""
    if y.ndim == 1:
        def sub1(y, c, x):
            for i in range(y.shape[0]):
                y[i] -= c * x[i]
        return sub1

    def sub2(y, c, x):
        for i in range(y.shape[0]):
            for j in range(y.shape[1]):
                y[i, j] -= c * x[i, j]
    return sub2


def outer_into(a, b, out) -> None:
    """out = a b^T for vectors a (r,), b (c,) and out (r, c)."""
    np.multiply(a.reshape(-1, 1), b, out)

def _outer_into_numba(a, b, out):
    """numba: ``outer_into`` as plain loops (typed by the arguments' ranks)."""
    def impl(a, b, out):
        for i in range(a.shape[0]):
            ai = a[i]
            for j in range(b.shape[0]):
                out[i, j] = ai * b[j]
    return impl


def outer_rows_into(a, b, g, out) -> None:
    """out = (a b^T) * g, the outer product with its rows scaled: vectors a (r,), b (c,), g an
    (r, 1) column, out (r, c); out[i, j] = (a[i] b[j]) g[i] (one pass compiled)."""
    np.multiply(a.reshape(-1, 1), b, out)
    np.multiply(out, g, out)

def _outer_rows_into_numba(a, b, g, out):
    """numba: ``outer_rows_into`` as plain loops (typed by the arguments' ranks)."""
    def impl(a, b, g, out):
        for i in range(a.shape[0]):
            ai, gi = a[i], g[i, 0]
            for j in range(b.shape[0]):
                out[i, j] = (ai * b[j]) * gi
    return impl


def flat_into(dst, off: int, a) -> int:
    """dst[off:off + a.size] = a in C order (a 1-D or 2-D); returns off + a.size."""
    end = off + a.size
    dst[off:end] = a.reshape(-1)
    return end

def _flat_into_numba(dst, off, a):
    """numba: ``flat_into`` as plain loops (typed by the arguments' ranks)."""
    if a.ndim == 1:
        def flat1(dst, off, a):
            for i in range(a.shape[0]):
                dst[off + i] = a[i]
            return off + a.shape[0]
        return flat1

    def flat2(dst, off, a):
        k = off
        for i in range(a.shape[0]):
            for j in range(a.shape[1]):
                dst[k] = a[i, j]
                k += 1
        return k
    return flat2


def sgn(v: float) -> float:
    """sign(v): 1, -1, 0 for 0 and NaN for NaN (as ``np.sign``)."""
    return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0 * v)


#: the numba form of each operation: a function of the argument types (numba's
#: ``overload``) that returns the implementation; the compiled backend registers them
#: (``runner/engine/compiled/jit.py``), CPython runs the NumPy forms above
def address0(views) -> int:
    """The address of the first array of the tuple ``views`` (0 for an empty tuple): for a
    kernel that hands its state or derivative view to C (``blocks.native``)."""
    return views[0].ctypes.data if len(views) else 0


def _address0_numba(views):
    if len(views) == 0:
        return lambda views: 0
    return lambda views: views[0].ctypes.data


def gather_ports(dst, views, offsets, at) -> None:
    """dst[o:] = views[k] (flattened), o = offsets[at + k], for every view k with o >= 0
    (``at``: where the views' offsets start in ``offsets``, a table of several sections)."""
    for k, v in enumerate(views):
        o = offsets[at + k]
        if o >= 0:
            dst[o:o + v.size] = v.reshape(-1)


def scatter_ports(views, src, offsets, at) -> None:
    """views[k] (flattened) = src[o:], o = offsets[at + k], for every view k with o >= 0."""
    for k, v in enumerate(views):
        o = offsets[at + k]
        if o >= 0:
            v.reshape(-1)[:] = src[o:o + v.size]


def ports_differ(views, ref, offsets, at) -> bool:
    """Whether some view k with o = offsets[at + k] >= 0 differs from ref[o:] (a NaN
    differs from everything, as ``!=`` has it)."""
    for k, v in enumerate(views):
        o = offsets[at + k]
        if o >= 0 and np.any(v.reshape(-1) != ref[o:o + v.size]):
            return True
    return False


def _ports_numba(op: str):
    """numba: the three port operations unrolled over the tuple (it may mix 1-D and 2-D
    views, or be empty), each view by flat index; the indices as unsigned integers (they are
    never negative), which numba does not wrap around as it does a signed one (three
    instructions per element)."""
    def form(a, b, offsets, at):
        views = b if op == "gather" else a
        n = len(views)
        lines = []
        for k in range(n):
            v = f"{'b' if op == 'gather' else 'a'}[{k}]"
            lines.append(f"    o = offsets[_U64(at + {k})]")
            lines.append("    if o >= 0:")
            # a 1-D view as it is: its reshape would call numba's C helper at every call
            flat = v if getattr(views[k], "ndim", 1) == 1 else f"{v}.reshape({v}.size)"
            lines.append(f"        f = {flat}")
            lines.append("        for j in range(f.shape[0]):")
            if op == "gather":
                lines.append("            a[_U64(o + j)] = f[j]")
            elif op == "scatter":
                lines.append("            f[j] = b[_U64(o + j)]")
            else:
                lines.append("            if f[j] != b[_U64(o + j)]:")
                lines.append("                return True")
        lines.append("    return False" if op == "differ" else "    return None")
        env = {"__name__": __name__, "_U64": np.uint64}
        exec("def impl(a, b, offsets, at):\n" + "\n".join(lines) + "\n", env)
        return env["impl"]
    return form


NUMBA_FORMS = {
    sigmoid_into: _sigmoid_into_numba,
    add_into: _elementwise_numba("a0[i] + a1[i]", 2),
    sub_into: _elementwise_numba("a0[i] - a1[i]", 2),
    mul_into: _elementwise_numba("a0[i] * a1[i]", 2),
    scale_into: _elementwise_numba("a0[i] * a1", 2),
    one_minus_into: _elementwise_numba("1.0 - a0[i]", 1),
    tanh_into: _elementwise_numba("math.tanh(a0[i])", 1),
    scale_rows_into: _scale_rows_into_numba,
    copy_into: _copy_into_numba,
    clip_into: _clip_into_numba,
    dot_into: _dot_into_numba,
    inner: _inner_numba,
    sub_scaled_into: _sub_scaled_into_numba,
    outer_into: _outer_into_numba,
    outer_rows_into: _outer_rows_into_numba,
    flat_into: _flat_into_numba,
    address0: _address0_numba,
    gather_ports: _ports_numba("gather"),
    scatter_ports: _ports_numba("scatter"),
    ports_differ: _ports_numba("differ"),
}
