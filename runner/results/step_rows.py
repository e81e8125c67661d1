"""The recorder's chunk of step rows: one row per completed grid step, in memory that a
supervising parent process may share.

A row is ``[t, logged values..., metric samples...]``. The recorder fills rows in order and
commits each one by writing its time last; a free row holds NaN as its time. When the rows are
written out (a flush), the recorder marks them free again. So whoever reads the chunk after its
writer died (supervise.py: the parent of a child killed by SIGSEGV) finds every completed step
that was not flushed yet: the rows with a time after the last flush, in order (``after``).

``StepRows.shared`` maps the rows into memory shared with child processes forked after it
(an anonymous ``MAP_SHARED`` mapping): the child records into it, the parent reads it post
mortem; nothing crosses a pipe per step.
"""
from __future__ import annotations

import math
import mmap

import numpy as np

__all__ = ["StepRows", "gather_index", "logged_mask", "merge_views"]


class StepRows:
    """``cap`` rows of ``width`` float64 (column 0 the time, NaN in a free row)."""

    def __init__(self, cap: int, width: int, *, shared: bool = False):
        self.cap, self.width = int(cap), int(width)
        self._map = None
        if shared:
            self._map = mmap.mmap(-1, max(1, self.cap * self.width) * 8)
            self.array = np.frombuffer(self._map, dtype=np.float64,
                                       count=self.cap * self.width).reshape(self.cap, self.width)
        else:
            self.array = np.empty((self.cap, self.width))
        self.array[:, 0] = math.nan

    @classmethod
    def shared(cls, cap: int, width: int) -> "StepRows":
        """Rows in memory shared with the children forked after this call."""
        return cls(cap, width, shared=True)

    def free(self, n: int) -> None:
        """Mark rows ``0..n-1`` free (after they were flushed)."""
        self.array[:n, 0] = math.nan

    def after(self, t_last: float | None) -> np.ndarray:
        """A copy of the committed rows whose time is after ``t_last`` (None: all of them),
        in recording order: the steps a dead writer completed and had not flushed."""
        t = self.array[:, 0]
        done = ~np.isnan(t)
        if t_last is not None:
            done &= t > t_last
        idx = np.flatnonzero(done)
        # rows are committed in order from row 0: keep the first run of committed rows
        if idx.size and idx[-1] - idx[0] + 1 != idx.size:
            idx = idx[:int(np.argmax(np.diff(idx) != 1)) + 1]
        return self.array[idx].copy()

    def close(self) -> None:
        """Release the shared mapping (the array is unusable afterwards)."""
        if self._map is not None:
            self.array = np.zeros((0, self.width))
            try:
                self._map.close()
            except BufferError:        # a view is still alive: the mapping goes with it
                pass
            self._map = None


def logged_mask(steps: np.ndarray, log_interval: int) -> np.ndarray:
    """Which step rows go to the signal file: step index ``n`` with ``n % log_interval ==
    0``."""
    if log_interval == 1:
        return np.ones(len(steps), dtype=bool)
    return np.asarray(steps, dtype=np.int64) % log_interval == 0


# ------------------------------------------------------------------ copying views into rows
def _root(a: np.ndarray) -> np.ndarray:
    while isinstance(a.base, np.ndarray):
        a = a.base
    return a


def _addr(a: np.ndarray) -> int:
    return a.__array_interface__["data"][0]


def _flat_offset(v: np.ndarray) -> tuple[np.ndarray, int] | None:
    """(flat root, element offset) of a contiguous float64 view, if its root is contiguous."""
    r = _root(v)
    if r.dtype != np.float64 or not r.flags.c_contiguous or (v.size > 1 and v.strides != (8,)):
        return None
    return r.reshape(-1), (_addr(v) - _addr(r)) // 8


def merge_views(views: list[np.ndarray]) -> list[np.ndarray]:
    """Coalesce views that are adjacent in one contiguous buffer (e.g. one view per scalar of
    a port) into single views, so a row is copied with as few numpy calls as possible."""
    out: list[np.ndarray] = []
    last = None                                    # (flat root, start, stop) of out[-1]
    for v in views:
        if v.size == 0:
            continue
        fo = _flat_offset(v)
        if last is not None and fo is not None and fo[0].base is last[0].base \
                and _root(fo[0]) is _root(last[0]) and fo[1] == last[2]:
            last = (last[0], last[1], fo[1] + v.size)
            out[-1] = last[0][last[1]:last[2]]
            continue
        out.append(v)
        last = None if fo is None else (fo[0], fo[1], fo[1] + v.size)
    return out


def gather_index(views: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray] | None:
    """(flat root, indices) when all views live in one contiguous buffer: a row is then one
    ``np.take``."""
    fos = [_flat_offset(v) for v in views]
    if any(f is None for f in fos) or len({id(_root(f[0])) for f in fos}) != 1:
        return None
    idx = np.concatenate([np.arange(o, o + v.size) for (_, o), v in zip(fos, views)])
    return fos[0][0], idx.astype(np.intp)
