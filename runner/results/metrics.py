"""Streaming metrics of a run (RMS over time windows, maxima, final values, drift); their tables
as text are in metric_tables.py.

The lead resolves each YAML entry ``{kind, signal, reference, window, scale}`` to a ``MetricSpec``
holding flat numpy views into the live signal buffer. ``Metrics.record(t)`` is called every
integration step and updates vectorised accumulators over the components of all metrics at once:
a fixed number of numpy calls per step whatever the number of metrics, no dicts, no allocation.
Window edges are events precomputed at construction; between them only a float comparison runs.

Windows are closed intervals ``[t0, t1]`` with a tolerance of ``1e-9 * max(1, |t|)``, so samples
on a grid ``k*h`` that lands on an edge up to rounding are inside. A metric with no sample in its
window (the run stopped before ``t0``) is reported as ``None`` ("n/a" in the tables).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from fmuloop.errors import DiagramError
from fmuloop.runner.results.metric_kinds import KIND_TABLE, KINDS, Kind, Slices

__all__ = ["KINDS", "KIND_TABLE", "Kind", "CELL", "parse_cell", "MetricSpec", "result_width",
           "Metrics", "check_window",
           "window_pair", "window_notes", "check_tables",
           "format_metrics_table", "format_tables", "format_value"]

# the tables of metrics live in metric_tables.py; these names stay importable from here
from fmuloop.runner.results.metric_tables import (check_tables, format_metrics_table,  # noqa: E402,F401
                                                  format_tables, format_value, text_table)
_TOL = 1e-9


#: a metric cell (a sweep table's column, a tune objective's key): a metric, or metric[i]
CELL = re.compile(r"^([^\[\]]+)(?:\[(\d+)\])?$")


def parse_cell(text: Any) -> tuple[str, int | None] | None:
    """``"rms[1]"`` -> ("rms", 1); ``" rms "`` -> ("rms", None); anything else -> None."""
    m = CELL.match(text.strip()) if isinstance(text, str) else None
    return (m.group(1).strip(), None if m.group(2) is None else int(m.group(2))) if m else None


def result_width(kind: str, size: int) -> int:
    """How many numbers a metric of ``kind`` over a signal of ``size`` elements reports."""
    return 1 if KIND_TABLE[kind].scalar else size


def window_pair(window: Sequence[float], where: str | None = None) -> tuple[float, float]:
    """A window ``[t0, t1]`` as two floats with finite ``t0 <= t1``; ``DiagramError`` naming
    ``where`` otherwise. Where it lies relative to a run is not checked (``window_notes``)."""
    try:
        t0, t1 = (float(v) for v in window)
    except (TypeError, ValueError) as err:
        raise DiagramError(f"window must be a list [t0, t1] of two numbers (seconds), got "
                           f"{window!r}", where=where) from err
    if not (math.isfinite(t0) and math.isfinite(t1)) or t0 > t1:
        raise DiagramError(f"window [{t0:g}, {t1:g}] must have finite t0 <= t1", where=where)
    return t0, t1


def window_notes(window: tuple[float, float], start: float, stop: float,
                 what: str) -> list[str]:
    """Notes for a window reaching outside the run ``[start, stop]``: it is clipped, or
    (no sample in it) its value is null / its panel empty."""
    t0, t1 = window
    slack = _TOL * max(1.0, abs(stop), abs(start))
    if t0 > stop + slack or t1 < start - slack:
        return [f"{what}: window [{t0:g}, {t1:g}] s lies outside the run [{start:g}, "
                f"{stop:g}] s; it holds no sample (a metric is null, a panel empty)"]
    notes = []
    if t1 > stop + slack:
        notes.append(f"{what}: window [{t0:g}, {t1:g}] s extends past stop_time {stop:g} s; "
                     "it is clipped")
    if t0 < start - slack:
        notes.append(f"{what}: window [{t0:g}, {t1:g}] s starts before start_time {start:g} "
                     "s; it is clipped")
    return notes


def check_window(window: Sequence[float] | None, stop_time: float,
                 where: str | None = None) -> tuple[float, float] | None:
    """Validate a metric/plot window ``[t0, t1]`` against the run ``[0, stop_time]``; return it
    as a tuple of floats (None stays None). Raises ``DiagramError`` naming ``where``."""
    if window is None:
        return None
    t0, t1 = window_pair(window, where)
    slack = _TOL * max(1.0, abs(stop_time))
    if t0 < -slack or t1 > stop_time + slack:
        raise DiagramError(f"window [{t0:g}, {t1:g}] is outside the run [0, {stop_time:g}] s; "
                           "expected 0 <= t0 <= t1 <= simulation.stop_time", where=where)
    return (t0, t1)


@dataclass
class MetricSpec:
    """One metric: ``kind`` of ``scale * (signal - reference)`` over ``window``.

    ``signal``/``reference`` are flat float64 views into the live signal buffer (same size);
    ``window=None`` means the whole run. ``signal_name``/``reference_name`` only serve messages.
    """
    name: str
    kind: str
    signal: np.ndarray
    reference: np.ndarray | None = None
    window: tuple[float, float] | None = None
    scale: float = 1.0
    signal_name: str = ""
    reference_name: str = ""

    def __post_init__(self) -> None:
        where = f"metrics.{self.name}"
        if self.kind not in KINDS:
            raise DiagramError(f"unknown kind {self.kind!r}; expected one of "
                               + ", ".join(KINDS), where=where)
        if not isinstance(self.signal, np.ndarray) or self.signal.ndim != 1:
            raise ValueError(f"{where}: signal must be a flat 1-D numpy view")
        if self.reference is not None and self.reference.shape != self.signal.shape:
            raise DiagramError(
                f"reference {self.reference_name or ''} has {self.reference.size} elements but "
                f"signal {self.signal_name or ''} has {self.signal.size}; expected equal widths "
                "(use a slice like block.port[0:2])", where=where)
        self.scale = float(self.scale)
        if not math.isfinite(self.scale):
            raise DiagramError(f"scale must be a finite number, got {self.scale}", where=where)
        if self.window is not None:
            t0, t1 = (float(v) for v in self.window)
            if t0 > t1:
                raise DiagramError(f"window [{t0:g}, {t1:g}] must have t0 <= t1", where=where)
            self.window = (t0, t1)


class Metrics:
    """Streaming accumulators for a list of ``MetricSpec`` (see module docstring).

    ``record(t)`` once per integration step (every step, after the outputs at ``t`` are
    evaluated, including the initial time); ``results()`` at any time after.

    Internally the components of all metrics are laid out grouped by accumulator (sum of
    squares for rms, sum for mean, running max for max_abs, last value for the final kinds), so
    each accumulator updates one contiguous slice: one or two numpy calls per active
    accumulator per step, masked only while the metrics sharing it have different windows open.
    """

    _GROUPS = ("sq", "sum", "max", "last")
    #: per group: pre-transform (0 none, 1 square, 2 abs) and how it combines into its
    #: accumulator (None: the last value replaces it)
    _OPS = {"sq": (1, np.add), "sum": (0, np.add), "max": (2, np.maximum), "last": (0, None)}

    def __init__(self, specs: Sequence[MetricSpec]):
        self.specs = list(specs)
        names = [s.name for s in self.specs]
        if len(set(names)) != len(names):
            raise ValueError("Metrics: duplicate metric names")
        # layout: metrics ordered by accumulator group (stable), each metric one slice
        order = sorted(range(len(self.specs)),
                       key=lambda i: self._GROUPS.index(KIND_TABLE[self.specs[i].kind].group))
        self._slices: list[slice] = [slice(0, 0)] * len(self.specs)
        off = 0
        self._group_range = {g: [None, None] for g in self._GROUPS}
        for i in order:
            w = self.specs[i].signal.size
            self._slices[i] = slice(off, off + w)
            g = self._group_range[KIND_TABLE[self.specs[i].kind].group]
            g[0] = off if g[0] is None else g[0]
            g[1] = off + w
            off += w
        n = self._n = off
        has_ref = any(s.reference is not None for s in self.specs)
        from fmuloop.runner.results.step_rows import merge_views, unique_views
        views = merge_views([self.specs[i].signal for i in order])
        if has_ref:
            self._zeros = np.zeros(n)
            views += merge_views([self.specs[i].reference if self.specs[i].reference is not None
                                  else self._zeros[self._slices[i]] for i in order])
        self._views = tuple(views)
        # record_rows gets the live views only (not the zero references of metrics without
        # one): their columns in the layout of _g
        zeros, keep, off = getattr(self, "_zeros", None), [], 0
        refd: list[int] = []                 # e columns with a live reference, in G's order
        for v in self._views:
            if zeros is None or not np.shares_memory(v, zeros):
                keep.append(v)
                if off >= n:
                    refd.extend(range(off - n, off - n + v.size))
            off += v.size
        # each live value once in a sample (a step row); _gcol: G's column of each of the
        # columns above (None: the same)
        uniq, self._gcol = unique_views(keep)
        self._row_views = tuple(uniq)
        self._refd = np.array(refd, dtype=np.intp)
        self._g = np.zeros(sum(v.size for v in self._views))
        self._e = self._g[:n] if not has_ref else np.zeros(n)
        self._ref = has_ref
        self._g1, self._g2 = self._g[:n], self._g[n:]
        self._tmp = np.zeros(n)
        self.acc_sq = np.zeros(n)
        self.acc_sum = np.zeros(n)
        self.acc_max = np.zeros(n)
        self.first = np.full(n, np.nan)
        self.last = np.full(n, np.nan)
        self._active = np.zeros(n, dtype=bool)
        # per group: (e slice, tmp slice, accumulator slice, active-mask slice)
        acc = {"sq": self.acc_sq, "sum": self.acc_sum, "max": self.acc_max, "last": self.last}
        self._grp = {}
        for g, (lo, hi) in self._group_range.items():
            if lo is None:
                lo = hi = 0
            self._grp[g] = (self._e[lo:hi], self._tmp[lo:hi], acc[g][lo:hi],
                            self._active[lo:hi])
        self._ops: tuple = ()       # (pre, e, tmp, acc, where, combine) of active groups
        self._ops_rows: tuple = ()  # the same with column ranges, for record_rows
        self._any_active = False
        # window events: (threshold, metric index, is_open); t >= threshold fires
        ev = []
        for i, s in enumerate(self.specs):
            t0, t1 = s.window if s.window is not None else (-math.inf, math.inf)
            ev.append((t0 - _TOL * max(1.0, abs(t0)) if math.isfinite(t0) else -math.inf, i, True))
            if math.isfinite(t1):
                ev.append((math.nextafter(t1 + _TOL * max(1.0, abs(t1)), math.inf), i, False))
        ev.sort(key=lambda e: (e[0], not e[2]))
        self._events = ev
        self._ev_i = 0
        self._next = ev[0][0] if ev else math.inf
        self._step = 0                       # number of record() calls
        self._start = [None] * len(self.specs)   # step index at window open
        self._count = [0] * len(self.specs)      # samples of closed windows
        self._open = [False] * len(self.specs)
        self._pending_first: list[slice] = []
        self.t_last = math.nan

    # ---------------------------------------------------------------- hot path
    def record(self, t: float) -> None:
        """Accumulate the current values of all metric signals at time ``t``."""
        if t >= self._next:
            self._advance(t)
        self._step += 1
        self.t_last = t
        if not self._any_active:
            return
        np.concatenate(self._views, out=self._g)
        e = self._e
        if self._ref:
            np.subtract(self._g1, self._g2, out=e)
        if self._pending_first:
            for sl in self._pending_first:
                self.first[sl] = e[sl]
            self._pending_first = []
        # the active accumulators, prepared by _advance: no dict lookups per step
        for pre, es, tmp, acc, where, combine in self._ops:
            if pre == 1:
                np.multiply(es, es, out=tmp)
                v = tmp
            elif pre == 2:
                np.abs(es, out=tmp)
                v = tmp
            else:
                v = es
            if combine is None:
                np.copyto(acc, v, where=where)
            else:
                combine(acc, v, out=acc, where=where)

    def sample_views(self) -> tuple[np.ndarray, ...]:
        """The views whose concatenation is one sample of ``record_rows``."""
        return self._row_views

    def record_rows(self, t: np.ndarray, G: np.ndarray) -> None:
        """Accumulate a chunk of samples at once: ``G[i]`` holds the values of
        ``sample_views()`` concatenated, at time ``t[i]`` (increasing); the same as calling
        ``record(t[i])`` with those values live, row by row."""
        i, m = 0, len(t)
        while i < m:
            if t[i] >= self._next:
                self._advance(float(t[i]))
            j = i + 1 + int(np.searchsorted(t[i + 1:], self._next, side="left"))
            if self._any_active:
                self._accumulate(G[i:j])
            self._step += j - i
            self.t_last = float(t[j - 1])
            i = j

    def _errors(self, G: np.ndarray, lo: int, hi: int) -> np.ndarray:
        """Columns lo:hi of the error e = signal - reference (the reference 0 where a metric
        has none) of the rows ``G``: G holds the n signal columns, then the live reference
        columns of the e columns ``_refd`` (each value once: ``_columns``); a view where no
        column in lo:hi has a reference and no value repeats."""
        n, k = self._n, self._refd
        es = self._columns(G, lo, hi)
        a, b = int(np.searchsorted(k, lo)), int(np.searchsorted(k, hi))
        if a == b:
            return es
        es = es.copy()
        cols = slice(k[a] - lo, k[b - 1] - lo + 1) if k[b - 1] - k[a] == b - a - 1 \
            else k[a:b] - lo                              # one run of columns: a slice
        es[:, cols] -= self._columns(G, n + a, n + b)
        return es

    def _columns(self, G: np.ndarray, lo: int, hi: int) -> np.ndarray:
        """Columns lo:hi of the samples with every value repeated where it belongs (``G``
        holds each once, ``sample_views``): a view where they are one run of ``G``."""
        if self._gcol is None:
            return G[:, lo:hi]
        c = self._gcol[lo:hi]
        if c.size and c[-1] - c[0] == c.size - 1 and bool(np.all(np.diff(c) == 1)):
            return G[:, c[0]:c[0] + c.size]
        return G[:, c]

    def _accumulate(self, G: np.ndarray) -> None:
        """``record``'s accumulation for the rows of ``G`` (the windows do not change)."""
        if self._pending_first:
            for sl in self._pending_first:
                self.first[sl] = self._errors(G[:1], sl.start, sl.stop)[0]
            self._pending_first = []
        for pre, lo, hi, acc, where, combine in self._ops_rows:
            if combine is None:                    # the last value: of the last row only
                np.copyto(acc, self._errors(G[-1:], lo, hi)[0], where=where)
                continue
            es = self._errors(G, lo, hi)
            if pre == 1:
                combine(acc, np.einsum("ij,ij->j", es, es), out=acc, where=where)
            elif pre == 2:
                combine(acc, np.abs(es).max(axis=0), out=acc, where=where)
            else:
                combine(acc, es.sum(axis=0), out=acc, where=where)

    def _advance(self, t: float) -> None:
        """Open/close the windows whose edge ``t`` has passed; refresh the group modes."""
        ev = self._events
        while self._ev_i < len(ev) and t >= ev[self._ev_i][0]:
            _, i, is_open = ev[self._ev_i]
            sl = self._slices[i]
            if is_open:
                self._open[i] = True
                self._start[i] = self._step
                self._active[sl] = True
                self._pending_first.append(sl)
            elif self._open[i]:
                self._open[i] = False
                self._count[i] += self._step - self._start[i]
                self._active[sl] = False
            self._ev_i += 1
        self._next = ev[self._ev_i][0] if self._ev_i < len(ev) else math.inf
        self._refresh_ops()

    def _refresh_ops(self) -> None:
        """The accumulators of the open windows (``_ops`` per step, ``_ops_rows`` per chunk)."""
        ops, rows = [], []
        for g, (es, tmp, acc, act) in self._grp.items():
            if act.size == 0 or not act.any():
                continue
            pre, combine = self._OPS[g]
            ops.append((pre, es, tmp, acc, True if act.all() else act, combine))
            lo, hi = self._group_range[g]
            rows.append((pre, lo, hi, acc, True if act.all() else act, combine))
        self._ops = tuple(ops)
        self._ops_rows = tuple(rows)           # the same for record_rows (column ranges)
        self._any_active = bool(self._active.any())

    # ---------------------------------------------------------------- state
    def state(self) -> np.ndarray:
        """The accumulators and the window bookkeeping as one float64 vector of
        ``state_size()`` values (counts and indices are exact below 2**53; NaN: a window not
        opened yet): ``restore`` continues from there in another process (the parent of a
        supervised run whose child died, which finds it in shared memory, step_rows.py)."""
        m = len(self.specs)
        out = np.empty(self.state_size())
        n = self._n
        for k, a in enumerate((self.acc_sq, self.acc_sum, self.acc_max, self.first, self.last,
                               self._active)):
            out[k * n:(k + 1) * n] = a
        o = 6 * n
        out[o:o + 3] = self._ev_i, self._step, self.t_last
        o += 3
        out[o:o + m] = [math.nan if s is None else s for s in self._start]
        out[o + m:o + 2 * m] = self._count
        out[o + 2 * m:o + 3 * m] = self._open
        out[o + 3 * m:o + 4 * m] = [any(p is sl for p in self._pending_first)
                                    for sl in self._slices]
        return out

    def state_size(self) -> int:
        """Values in ``state()``."""
        return 6 * self._n + 3 + 4 * len(self.specs)

    def restore(self, state: np.ndarray) -> None:
        """Continue from ``state()`` of a ``Metrics`` of the same specs."""
        n, m = self._n, len(self.specs)
        state = np.asarray(state, dtype=np.float64)
        if state.shape != (self.state_size(),):
            raise ValueError(f"Metrics.restore: {state.shape} values, expected "
                             f"({self.state_size()},)")
        for k, a in enumerate((self.acc_sq, self.acc_sum, self.acc_max, self.first, self.last,
                               self._active)):
            a[:] = state[k * n:(k + 1) * n]
        o = 6 * n
        self._ev_i, self._step = int(state[o]), int(state[o + 1])
        self.t_last = float(state[o + 2])
        o += 3
        self._start = [None if math.isnan(v) else int(v) for v in state[o:o + m]]
        self._count = [int(v) for v in state[o + m:o + 2 * m]]
        self._open = [bool(v) for v in state[o + 2 * m:o + 3 * m]]
        self._pending_first = [sl for sl, p in zip(self._slices, state[o + 3 * m:o + 4 * m])
                               if p]
        ev = self._events
        self._next = ev[self._ev_i][0] if self._ev_i < len(ev) else math.inf
        self._refresh_ops()

    # ---------------------------------------------------------------- report
    def samples(self) -> dict[str, int]:
        """Number of samples each metric accumulated so far."""
        return {s.name: self._count[i] + (self._step - self._start[i] if self._open[i] else 0)
                for i, s in enumerate(self.specs)}

    def results(self) -> dict[str, float | list[float] | None]:
        """``{name: value}``: a float for a one-element signal (and for ``drift_norm``), a list
        of floats per component otherwise; ``None`` when the window held no sample."""
        out: dict[str, Any] = {}
        counts = self.samples()
        for i, s in enumerate(self.specs):
            c, sl = counts[s.name], self._slices[i]
            if c == 0:
                out[s.name] = None
                continue
            kind = KIND_TABLE[s.kind]
            v = kind.result(Slices(self.acc_sq[sl], self.acc_sum[sl], self.acc_max[sl],
                                   self.last[sl], self.first[sl]), c, s.scale)
            if kind.scalar:
                out[s.name] = v
                continue
            vals = [float(x) for x in v]
            out[s.name] = vals[0] if len(vals) == 1 else vals
        return out
