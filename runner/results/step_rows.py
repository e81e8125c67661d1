"""The recorder's chunk of step rows: one row per completed grid step, in memory that a
supervising parent process may share.

A row is ``[t, logged values..., metric samples...]``. The recorder fills rows in order and
commits each one by writing its time last; a free row holds NaN as its time. When the rows are
written out (a flush), the recorder marks them free again. So whoever reads the chunk after its
writer died (supervise.py: the parent of a child killed by SIGSEGV) finds every completed step
that was not flushed yet: the rows with a time after the last flush, in order (``after``).

``StepRows.shared`` maps the rows into memory shared with child processes forked after it
(an anonymous ``MAP_SHARED`` mapping): the child records into it, the parent reads it post
mortem; nothing crosses a pipe per step or per flush. Beside the rows, the same memory holds
the *flush mark* (``mark`` / ``flushed``): what the last flush wrote (steps, index and time of
its last step, logged rows) and the state of the metrics over exactly those steps, as raw
floats (``Metrics.state``). It is double-buffered: a flush fills the slot not in use, then
names it in one aligned 8-byte store, so a writer killed at any point leaves the previous mark
whole (whose rows the chunk still holds: they are freed only after the mark).
"""
from __future__ import annotations

import math
import mmap

import numpy as np

__all__ = ["StepRows", "gather_index", "logged_mask", "merge_views", "unique_views"]

_MARK = 4          #: values of a flush mark before the metrics state: steps, last step, t, rows


class StepRows:
    """``cap`` rows of ``width`` float64 (column 0 the time, NaN in a free row), and a flush
    mark with ``state`` values of metrics state."""

    def __init__(self, cap: int, width: int, *, shared: bool = False, state: int = 0):
        self.cap, self.width = int(cap), int(width)
        self._map = None
        rows, mark = self.cap * self.width, 2 * (_MARK + int(state))
        if shared:
            self._map = mmap.mmap(-1, (1 + rows + mark) * 8)
            whole = np.frombuffer(self._map, dtype=np.float64)
        else:
            whole = np.empty(1 + rows + mark)
        self._which = whole[:1]                  # the slot of the last mark; -1: none yet
        self._which[0] = -1.0
        self._marks = whole[1 + rows:].reshape(2, -1)
        self.array = whole[1:1 + rows].reshape(self.cap, self.width)
        self.array[:, 0] = math.nan

    @classmethod
    def shared(cls, cap: int, width: int, state: int = 0) -> "StepRows":
        """Rows (and a flush mark of ``state`` values of metrics state) in memory shared with
        the children forked after this call."""
        return cls(cap, width, shared=True, state=state)

    def mark(self, steps: int, last_step: int, t: float, rows: int, state: np.ndarray) -> None:
        """After a flush: ``steps`` step rows flushed so far, the last one step ``last_step``
        at time ``t``, ``rows`` logged rows in the file, ``state`` (``Metrics.state()``) the
        metrics over those steps."""
        k = 1 if self._which[0] == 0.0 else 0
        slot = self._marks[k]
        slot[:_MARK] = steps, last_step, t, rows
        slot[_MARK:] = state
        self._which[0] = k                       # the commit: one aligned store

    def flushed(self) -> dict | None:
        """The last ``mark`` (None before the first): ``steps``, ``last_step``, ``t``,
        ``rows`` and ``metrics`` (a copy of the state)."""
        k = int(self._which[0])
        if k < 0:
            return None
        slot = self._marks[k]
        return {"steps": int(slot[0]), "last_step": int(slot[1]), "t": float(slot[2]),
                "rows": int(slot[3]), "metrics": slot[_MARK:].copy()}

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
            self._which, self._marks = np.full(1, -1.0), np.zeros((2, 0))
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


def unique_views(views) -> tuple[list[np.ndarray], np.ndarray | None]:
    """The views with every scalar that an earlier one holds already (the same memory) left
    out, adjacent ones merged, and for each scalar of ``concatenate(views)`` its column in
    ``concatenate(unique)`` (None when no scalar repeats: the identity). A step row then
    holds each live value once, e.g. a Chapter 4 study whose 18 metrics compare four
    estimates with one velocity and whose five drift metrics cover one weight vector (336
    samples, 148 values)."""
    seen: dict[int, int] = {}
    cols: list[int] = []
    out: list[np.ndarray] = []
    for v in views:
        base = _addr(v)
        step = v.strides[0] if v.ndim == 1 and v.size > 1 else v.itemsize
        start = None                                 # the run of new scalars of v
        for j in range(v.size):
            a = base + j * step
            if a in seen:
                if start is not None:
                    out.append(v[start:j])
                    start = None
                cols.append(seen[a])
                continue
            seen[a] = len(seen)
            cols.append(seen[a])
            if start is None:
                start = j
        if start is not None:
            out.append(v[start:] if start else v)
    if len(seen) == len(cols):
        return list(views), None
    return merge_views(out), np.asarray(cols, dtype=np.intp)
