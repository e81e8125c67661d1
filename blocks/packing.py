"""One float64 buffer for the arrays of a kernel's ``p`` or ``w`` (blocks/base.py's contract).

A compiled call that numba does not inline copies every array argument through the stack, 7
to 9 machine words each (meminfo, parent, size, itemsize, data, shape, strides): the DNN
observer's 30 parameter and scratch arrays were ~250 words per call. Packed, they are two
arrays, ``buf`` and ``tab``, whatever their number: ``pack(arrays)`` copies the arrays into
one buffer and returns views of it with the same shapes (the block keeps those, so Python and
compiled code see one memory), and ``tab[k] = (offset, rows, cols)`` says where array ``k``
is (cols = 0 for a 1-D array). A numba form rebuilds array k in place (a slice and, for 2-D,
a ``reshape`` of a contiguous slice: a few instructions, nothing allocated), e.g.
``buf[tab[k, 0]:tab[k, 0] + tab[k, 1] * tab[k, 2]].reshape((tab[k, 1], tab[k, 2]))``; it
cannot return the view from a helper (without reference counting numba returns only arrays
it was given).
"""
from __future__ import annotations

import numpy as np


def pack(arrays) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """(buf, tab, views) of the float64 arrays (1-D or 2-D) ``arrays``, in their order."""
    arrays = [np.asarray(a, dtype=np.float64) for a in arrays]
    if any(a.ndim not in (1, 2) for a in arrays):
        raise ValueError("pack takes 1-D and 2-D arrays")
    tab = np.zeros((len(arrays), 3), dtype=np.int64)
    off = 0
    for k, a in enumerate(arrays):
        tab[k] = (off, a.shape[0], a.shape[1] if a.ndim == 2 else 0)
        off += a.size
    buf = np.empty(max(off, 1))
    views = []
    for k, a in enumerate(arrays):
        v = buf[tab[k, 0]:tab[k, 0] + a.size].reshape(a.shape)
        v[...] = a
        views.append(v)
    return buf, tab, views
