"""Result files of a run: the streaming signal recorder, its CSV format, read-back and exports.

``Recorder`` takes one *step row* per grid step: the time, the logged values and the samples
of the metrics (``samples``), copied from the live signal views into a preallocated chunk of
rows (``step_rows.StepRows``; in memory shared with a supervising parent for a supervised run).
A full chunk is *flushed*: its logged rows (every ``log_interval``-th step) are formatted in one
formatting call and appended to ``signals.csv.part``, and then the metrics accumulate all of
its samples (``on_samples``), so the metrics always cover exactly the steps whose rows reached
the file (a write that fails, e.g. on a full disk, adds neither). Memory stays flat (one chunk)
whatever the run length. ``close`` flushes and publishes with ``os.replace``, also after a
failure (``close(ok=False)``), so a published file always holds complete rows only; ``last_t``
and ``last_step`` then say which step the published files end at (``run.json``'s end time).

Rows also reach the ``.part`` file (the kernel, not a Python buffer) at least every
``flush_interval`` seconds of wall time (default 0.5 s): a ticker thread asks for a flush at the
next row by lowering the chunk limit, so ``record`` does no clock call and no extra test. A
process that dies (an FMU's SIGSEGV) leaves complete rows up to its last flush in the file and
every later completed step in the chunk (its committed rows), which its supervisor publishes
(``publish_partial`` with the rows of ``StepRows.after``).

The CSV layout is in :mod:`fmuloop.runner.results.signal_files` (with the read-back, the NPZ/MAT
exports and ``publish_partial``). Numbers are written like C's ``%.10g`` (10 significant digits,
shortest of fixed/scientific, trailing zeros removed), time like ``%.12g``; ``precision=``
changes both (time keeps two more digits).

The atomic writers live in :mod:`fmuloop.runner.results.atomic`, the file helpers in
``signal_files``; both stay importable from here.
"""
from __future__ import annotations

import os
import signal
import threading
import weakref
from pathlib import Path
from typing import Iterable

import numpy as np

from fmuloop.runner.results.atomic import (STOP_SIGNALS, create_new, sigint_deferred, temp_next_to,
                                           unlink_quiet, write_bytes_atomic, write_json_atomic,
                                           write_text_atomic)
from fmuloop.runner.results.signal_files import (cut_to_complete_rows, export_binary,
                                                 format_rows, group_columns, publish_partial,
                                                 read_back, read_signals_csv, row_digits,
                                                 split_rows)
from fmuloop.runner.results.step_rows import StepRows, gather_index, logged_mask, merge_views

__all__ = ["Recorder", "write_json_atomic", "write_text_atomic", "write_bytes_atomic",
           "read_signals_csv", "group_columns", "format_rows", "merge_views", "temp_next_to",
           "publish_partial", "read_back", "split_rows"]

FORMATS = ("csv", "npz", "mat")
#: steps per chunk of the recorder (default ``flush_every``): the memory bound, and the rows a
#: supervisor may find in a dead child's chunk
CHUNK_STEPS = 2000


# --------------------------------------------------------------------------- recorder
class Recorder:
    """Streams logged signals to ``out_dir/signals.csv`` as the run goes, memory flat, atomically.

    Parameters
    ----------
    out_dir : folder of the result files, or None to keep the rows in memory only.
    columns : one name ``block.port[i]`` per logged scalar (matrix ports flattened in C order).
    views : flat 1-D float64 numpy views into the live signal buffer; their concatenation, in
        order, is one row (its length must equal ``len(columns)``).
    log_interval : a step's row goes to the file when ``step_index % log_interval == 0``.
    fmt : ``"csv"`` (default), ``"npz"``, ``"mat"`` or a list of them. The CSV is always
        streamed (it is what an interrupted run leaves); ``npz``/``mat`` are written in addition
        at ``close`` from a raw binary spill of the same rows (exact float64 values).
    flush_every : steps per chunk (the memory bound: ``flush_every`` step rows).
    precision : significant digits of the signal columns (time gets ``precision + 2``).
    keep_in_memory : also keep every logged row in memory for ``arrays()`` (default: when
        ``out_dir`` is None). When False, ``arrays()`` reads the published files back after
        ``close``.
    flush_interval : seconds of wall time between forced flushes (None: only full chunks);
        active when rows go to a file or to ``on_flush``.
    on_flush : ``on_flush(rec)`` after every flush, before the chunk's rows are reused (a
        supervised run's heartbeat).
    samples : more flat float64 views, copied into every step row after the logged values
        (``Metrics.sample_views()``).
    on_samples : ``on_samples(t, G)`` at every flush with the times (n,) and the sample
        columns (n, width) of the flushed steps (``Metrics.record_rows``).
    rows : the ``StepRows`` chunk to record into (``flush_every`` rows of ``1 + len(columns)
        + samples`` values), e.g. one shared with a supervising process; default a new one.

    Use as a context manager (``close(ok=exc is None)`` on exit) or call ``close`` yourself.
    """

    def __init__(self, out_dir: Path | str | None, columns: list[str], views: list[np.ndarray],
                 log_interval: int = 1, fmt: str | Iterable[str] = "csv",
                 flush_every: int = CHUNK_STEPS, *, precision: int = 10,
                 keep_in_memory: bool | None = None, filename: str = "signals.csv",
                 flush_interval: float | None = 0.5, on_flush=None, samples=(),
                 on_samples=None, rows: StepRows | None = None):
        self.columns = list(columns)
        self.views = list(views)
        self.samples = list(samples)
        widths = [int(np.asarray(v).size) for v in self.views]
        for j, v in enumerate(self.views + self.samples):
            if not isinstance(v, np.ndarray) or v.ndim != 1 or v.dtype != np.float64:
                raise ValueError(f"Recorder view {j} must be a 1-D float64 numpy view")
        if sum(widths) != len(self.columns):
            raise ValueError(f"Recorder: {len(self.columns)} column names for "
                             f"{sum(widths)} logged scalars")
        if int(log_interval) < 1:
            raise ValueError("Recorder: log_interval must be >= 1")
        fmts = (fmt,) if isinstance(fmt, str) else tuple(fmt)
        for f in fmts:
            if f not in FORMATS:
                raise ValueError(f"Recorder: unknown format {f!r}; expected one of {FORMATS}")
        self.formats = fmts
        self.log_interval = int(log_interval)
        self.out_dir = None if out_dir is None else Path(out_dir)
        self.keep_in_memory = (self.out_dir is None) if keep_in_memory is None \
            else bool(keep_in_memory)
        self.precision = int(precision)
        self.rows_written = 0          # logged rows flushed (in the file, or kept in memory)
        self.steps = 0                 # step rows flushed
        self.last_t: float | None = None      # time and index of the last flushed step
        self.last_step = 0
        self.closed = False
        self.ok: bool | None = None
        self.path: Path | None = None
        self.paths: dict[str, Path] = {}

        cap = max(1, int(flush_every))
        ncol = len(self.columns)
        width = 1 + ncol + sum(v.size for v in self.samples)
        self._ncol = ncol
        self._max = self._cap = cap                    # _cap: rows that trigger a flush
        self.on_flush, self.on_samples = on_flush, on_samples
        self._ticker: threading.Event | None = None
        if rows is None:
            rows = StepRows(cap, width)
        elif (rows.cap, rows.width) != (cap, width):
            raise ValueError(f"Recorder: rows of shape ({rows.cap}, {rows.width}), expected "
                             f"({cap}, {width})")
        self.step_rows = rows
        self._buf = rows.array                          # column 0 = t (the commit), NaN: free
        self._tcol = self._buf[:, 0]
        self._nl = np.zeros(cap, dtype=np.int64)        # step index of each row
        self._n = 0
        self._digits = row_digits(ncol, self.precision)
        # per-row destination views, built once: record() does no slicing
        self._rows = [self._buf[i, 1:] for i in range(cap)]
        runs = merge_views(self.views + self.samples)   # per-scalar views of a port -> one view
        widths = [v.size for v in runs]
        offs = np.concatenate([[0], np.cumsum(widths)]).astype(int) + 1
        self._take = None
        if len(runs) == 0:
            self.record = self._record_none              # type: ignore[method-assign]
        elif len(runs) == 1:
            self._v0 = runs[0]
            self.record = self._record_one              # type: ignore[method-assign]
        elif len(runs) <= 4:
            self._dst = [tuple(self._buf[i, offs[k]:offs[k + 1]] for k in range(len(widths)))
                         for i in range(cap)]
            self._pairs_views = tuple(runs)
            self.record = self._record_few              # type: ignore[method-assign]
        else:
            self._vtuple = tuple(runs)
            self._take = gather_index(runs)
            if self._take is not None:
                self.record = self._record_take         # type: ignore[method-assign]
        self._mem: list[np.ndarray] = []
        self._f = None
        self._raw = None
        self._good = 0                                 # bytes of complete rows in the .part
        self._dirty = False                            # a chunk write is (or broke off) midway
        if self.out_dir is not None:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            self.path = self.out_dir / filename
            self._part = self.path.with_name(self.path.name + ".part")
            self._f = create_new(self._part)
            head = (",".join(["t"] + self.columns) + "\n").encode("ascii")
            self._f.write(head)
            self._f.flush()
            self._good = len(head)
            if "npz" in fmts or "mat" in fmts:
                self._raw_path = self.path.with_name(self.path.name + ".raw.part")
                self._raw = create_new(self._raw_path)
        if flush_interval is not None and (self._f is not None or on_flush is not None):
            self._ticker = _start_ticker(self, float(flush_interval))

    # ---------------------------------------------------------------- hot path
    def record(self, step_index: int, t: float) -> None:
        """Take the current values of the views as the row of step ``step_index`` at time
        ``t``. Called every integration step; costs ~1 us."""
        n = self._n
        np.concatenate(self._vtuple, out=self._rows[n])
        self._commit_row(n, step_index, t)

    # variants of record() chosen in __init__; only the copy into row n differs
    def _record_none(self, step_index: int, t: float) -> None:
        self._commit_row(self._n, step_index, t)

    def _record_one(self, step_index: int, t: float) -> None:
        n = self._n
        self._rows[n][:] = self._v0
        self._commit_row(n, step_index, t)

    def _record_few(self, step_index: int, t: float) -> None:
        n = self._n
        for d, v in zip(self._dst[n], self._pairs_views):
            d[:] = v
        self._commit_row(n, step_index, t)

    def _record_take(self, step_index: int, t: float) -> None:
        n = self._n
        np.take(self._take[0], self._take[1], out=self._rows[n])
        self._commit_row(n, step_index, t)

    def _commit_row(self, n: int, step_index: int, t: float) -> None:
        """Row ``n`` is filled: its time commits it (the last write); a full chunk (or one
        the ticker asked for by lowering ``_cap``) is flushed."""
        self._nl[n] = step_index
        self._tcol[n] = t
        self._n = n = n + 1
        if n >= self._cap:
            self._flush()

    def record_rows(self, first: int, t: np.ndarray, rows: np.ndarray) -> None:
        """Take a chunk of consecutive steps at once: ``rows[i]`` (the values of the views and
        the samples, concatenated) at time ``t[i]`` of step ``first + i``."""
        i, m = 0, len(t)
        while i < m:                       # fill whole chunks (``_max``, the buffer's size)
            n = self._n
            j = min(m, i + self._max - n)
            self._buf[n:n + j - i, 1:] = rows[i:j]
            self._nl[n:n + j - i] = np.arange(first + i, first + j)
            self._tcol[n:n + j - i] = t[i:j]
            self._n = n + j - i
            i = j
            if self._n == self._max:
                self._flush()
        if self._n and self._n >= self._cap:   # the flush ticker lowered _cap: flush now
            self._flush()

    def free_rows(self) -> np.ndarray:
        """The free rows of the chunk, from the next one on: a producer of whole step rows
        (the compiled loop) writes them there in place, each row's time last (free rows hold
        NaN there: the time commits the row for whoever reads a dead writer's chunk), then
        hands them over with ``commit_rows``; no copy."""
        return self._buf[self._n:]

    def commit_rows(self, first: int, m: int) -> None:
        """The first ``m`` rows of ``free_rows()`` hold steps ``first .. first + m - 1``."""
        n = self._n
        if m > self._max - n:
            raise ValueError(f"Recorder.commit_rows: {m} rows, {self._max - n} free")
        self._nl[n:n + m] = np.arange(first, first + m)
        self._n = n + m
        if self._n >= self._cap:           # full, or the flush ticker lowered _cap
            self._flush()

    # ---------------------------------------------------------------- chunks
    def _flush(self) -> None:
        """Write the chunk's logged rows, then let the metrics take its samples, then free
        it; Ctrl-C and SIGTERM wait, so the file, the metrics and the counts move together."""
        self._cap = self._max
        n = self._n
        if n == 0:
            return
        block = self._buf[:n]
        with sigint_deferred():
            steps = self._nl[:n]
            logged = self._logged(block, steps)
            if self._f is not None and len(logged):
                data = format_rows(logged, self._digits)
                if self._dirty:                    # an earlier write broke off: drop its tail
                    self._f.seek(self._good)
                    self._f.truncate()
                    if self._raw is not None:
                        self._raw.seek(8 * (1 + self._ncol) * self.rows_written)
                        self._raw.truncate()
                self._dirty = True
                if self._raw is not None:          # binary first: the CSV bounds the rows
                    logged.tofile(self._raw)
                    self._raw.flush()
                self._f.write(data)
                self._f.flush()                    # into the kernel: survives a crash
                self._good += len(data)
                self._dirty = False
            if self.keep_in_memory:
                self._mem.append(logged.copy())
            if self.on_samples is not None:
                self.on_samples(block[:, 0], block[:, 1 + self._ncol:])
            self.rows_written += len(logged)
            self.steps += n
            self.last_t, self.last_step = float(block[n - 1, 0]), int(steps[-1])
            if self.on_flush is not None:
                self.on_flush(self)
            self.step_rows.free(n)
            self._n = 0

    def _logged(self, block: np.ndarray, steps: np.ndarray) -> np.ndarray:
        """The logged rows (time and columns, no samples) of the step rows ``block`` of steps
        ``steps``, C-contiguous: a slice where every step is logged (no mask, no gather)."""
        if self.log_interval == 1:
            return np.ascontiguousarray(block[:, :1 + self._ncol])
        return block[logged_mask(steps, self.log_interval), :1 + self._ncol]

    def close(self, ok: bool = True) -> None:
        """Flush the buffered rows and publish the files atomically (``.part`` -> final name).

        ``ok=False`` (after an error or Ctrl-C) still publishes every complete row recorded so
        far; a chunk whose write was cut off is truncated to its last complete row first.
        Idempotent."""
        if self.closed:
            return
        self.closed = True
        self.ok = bool(ok)
        if self._ticker is not None:
            self._ticker.set()
        if self._f is None:
            self._flush()
            return
        err: BaseException | None = None
        try:
            self._flush()
            self._f.flush()
            os.fsync(self._f.fileno())
        except BaseException as e:       # disk full, Ctrl-C during the last write, ...
            err = e
        try:
            self._f.close()
        except OSError:
            pass                          # unflushed tail lost: cut back to complete rows below
        try:
            cut_to_complete_rows(self._part, self._good)
            os.replace(self._part, self.path)
            self.paths["csv"] = self.path
            if self._raw is not None:
                self._raw.close()
                if err is None:
                    self._export_binary()
        except BaseException:
            unlink_quiet(self._part)
            raise
        finally:
            if self._raw is not None:
                if not self._raw.closed:
                    self._raw.close()
                unlink_quiet(self._raw_path)
        if err is not None and ok:
            raise err

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(ok=exc_type is None)

    # ---------------------------------------------------------------- exports and read-back
    def _raw_rows(self) -> np.ndarray:
        raw = np.fromfile(self._raw_path, dtype=np.float64)
        ncol = len(self.columns) + 1
        return raw[: (raw.size // ncol) * ncol].reshape(-1, ncol)[: self.rows_written]

    def _export_binary(self) -> None:
        self.paths.update(export_binary(self._raw_rows(), self.path, self.columns,
                                         self.formats))

    def arrays(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """``t`` (N,) and ``{"block.port": (N, width)}`` of the logged rows (columns of one port
        grouped back in column order). In memory if kept, else read back from the published
        NPZ (exact) or CSV (``precision`` digits) after ``close``."""
        if self.keep_in_memory:
            parts = self._mem + ([self._snapshot()] if self._n else [])
            data = np.concatenate(parts) if parts else np.zeros((0, len(self.columns) + 1))
            return split_rows(data, self.columns)
        if not self.closed:
            raise RuntimeError("Recorder.arrays(): call close() first (rows are on disk)")
        return read_back(self.paths, self.columns)

    def _snapshot(self) -> np.ndarray:
        return self._logged(self._buf[: self._n], self._nl[: self._n]).copy()


def _start_ticker(rec: Recorder, interval: float) -> threading.Event:
    """A daemon thread that, every ``interval`` s, asks ``rec`` to flush at its next row when
    rows are pending (``_cap = 1``: the test ``record`` makes anyway). It blocks SIGINT,
    SIGTERM and SIGHUP, so they reach the main thread (and ``sigint_deferred`` holds there). Returns the
    event that stops it."""
    stop, ref = threading.Event(), weakref.ref(rec)

    def tick() -> None:
        if hasattr(signal, "pthread_sigmask"):
            signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
        while not stop.wait(interval):
            r = ref()
            if r is None:
                return
            if r._n:
                r._cap = 1
            del r
    threading.Thread(target=tick, name="fmuloop-flush", daemon=True).start()
    return stop


