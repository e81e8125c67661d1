"""Signal files: the CSV format of ``signals.csv``, reading it back, the NPZ / MAT exports, and
publishing what a recorder whose process died had flushed (``publish_partial``).

CSV layout: header ``t,plant.x[0],plant.x[1],...`` (one column per logged scalar, matrix ports
flattened in C order), then one row per logged step, every row ending with a newline (a file
cut anywhere is cut back to its last newline: complete rows only).
"""
from __future__ import annotations

import functools
import os
import re
import stat
import sys
from pathlib import Path
from typing import Any

import numpy as np

from fmuloop.runner.results.atomic import (create_new, unlink_quiet, write_atomic,
                                           write_text_atomic)

__all__ = ["format_rows", "group_columns", "split_rows", "read_signals_csv", "read_back",
           "export_binary", "publish_partial", "cut_to_complete_rows", "row_digits"]

_COL = re.compile(r"^(?P<prefix>.+?)(\[(?P<index>[0-9]+)\])?$")


def format_rows(block: np.ndarray, digits: np.ndarray) -> bytes:
    """CSV text (ASCII bytes) of the rows of ``block`` (n, c): column j written with C's
    ``%.{digits[j]}g``, comma separated, one line per row. One ``%`` call formats the whole
    chunk (a vectorised numpy formatter is no faster). Where numba is loaded already (the
    compiled backend) and no column has more than ``fast_rows.MAX_DIGITS`` digits,
    ``fast_rows`` writes the same bytes faster."""
    if block.shape[0] == 0:
        return b""
    fast = _fast_rows() if "numba" in sys.modules else None
    if fast is not None and 1 <= int(np.min(digits)) and int(np.max(digits)) <= fast.MAX_DIGITS:
        return fast.format_rows(block, digits)
    return percent_rows(block, digits)


def percent_rows(block: np.ndarray, digits: np.ndarray) -> bytes:
    """``format_rows`` by Python's ``%`` alone (what ``fast_rows`` must equal)."""
    row = ",".join(f"%.{int(d)}g" for d in digits) + "\n"
    return ((row * block.shape[0]) % tuple(block.ravel().tolist())).encode("ascii")


@functools.cache
def _fast_rows():
    """``fast_rows``, or None where it cannot load (numba found no folder to cache it in)."""
    try:
        from fmuloop.runner.results import fast_rows
    except (ImportError, RuntimeError, OSError):
        return None
    return fast_rows


def warm_up_fast_rows() -> None:
    """Load (or compile) ``fast_rows``' machine code now, where it can load (a sweep's parent
    before it forks)."""
    fast = _fast_rows()
    if fast is not None:
        fast.warm_up()


def group_columns(columns: list[str]) -> dict[str, list[int]]:
    """Group column names ``block.port[i]`` by their ``block.port`` prefix, keeping the column
    order: ``{"plant.x": [0, 1, 2, 3], ...}`` (indices into ``columns``)."""
    groups: dict[str, list[int]] = {}
    for j, c in enumerate(columns):
        groups.setdefault(_COL.match(c).group("prefix"), []).append(j)
    return groups


def split_rows(data: np.ndarray, columns: list[str]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Rows ``(N, 1 + len(columns))`` (time first) as ``t`` (N,) and ``{block.port: (N, w)}``."""
    return data[:, 0].copy(), {k: data[:, [j + 1 for j in idx]]
                               for k, idx in group_columns(columns).items()}


def read_signals_csv(path: str | os.PathLike) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Read a ``signals.csv`` back: ``t`` (N,) and ``{block.port: (N, width)}``."""
    path = Path(path)
    with open(path, encoding="ascii") as f:
        header = f.readline().strip().split(",")
        empty = not f.readline().strip()
    data = np.zeros((0, len(header))) if empty else \
        np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, dtype=float)
    return split_rows(data, header[1:])


def read_back(paths: dict[str, Path], columns: list[str]) -> tuple[np.ndarray, dict]:
    """The published signals (``paths`` as ``Recorder.paths``): from the NPZ (exact) if there
    is one, else from the CSV."""
    if "npz" in paths:
        with np.load(paths["npz"]) as z:
            return z["t"], {k: z[k] for k in group_columns(columns)}
    return read_signals_csv(paths["csv"])


def export_binary(data: np.ndarray, path: Path, columns: list[str],
                   formats: tuple[str, ...]) -> dict[str, Path]:
    """Write the NPZ / MAT exports of ``data`` (rows, time first) next to ``path``."""
    t, groups = split_rows(data, columns)
    paths = {}
    if "npz" in formats:
        p = path.with_suffix(".npz")
        write_atomic(p, lambda f: np.savez(f, t=t, **groups))
        paths["npz"] = p
    if "mat" in formats:
        from scipy.io import savemat
        p = path.with_suffix(".mat")
        mdict = _mat_dict(t, groups, columns)
        write_atomic(p, lambda f: savemat(f, mdict, do_compression=True,
                                          long_field_names=True))
        paths["mat"] = p
    return paths


def row_digits(ncol: int, precision: int = 10) -> np.ndarray:
    """Significant digits of each column of a signals CSV: ``precision + 2`` for the time,
    ``precision`` for the ``ncol`` signal columns."""
    digits = np.full(ncol + 1, precision, dtype=np.int64)
    digits[0] = precision + 2
    return digits


def publish_partial(out_dir: Path, columns: list[str], formats: tuple[str, ...] = ("csv",),
                    filename: str = "signals.csv", extra: np.ndarray | None = None,
                    first_row: int = 0, precision: int = 10
                    ) -> tuple[dict[str, Path], int, float | None]:
    """Publish what a ``Recorder`` whose process died had written: ``signals.csv.part`` cut
    to its last complete row, then the rows of ``extra`` (time first, the logged columns: the
    completed steps it had not flushed, rows ``first_row, first_row + 1, ...`` of the file)
    that the file does not hold yet, renamed (a header-only file if there is none); the
    NPZ/MAT exports of the same rows from the binary spill, which is removed. Return the
    paths, the number of rows and the time of the last row (None without rows)."""
    path = Path(out_dir) / filename
    part = path.with_name(path.name + ".part")
    raw = path.with_name(path.name + ".raw.part")
    ncol = len(columns) + 1
    if _is_file(part):
        cut_to_complete_rows(part, os.path.getsize(part), exact=False)
        if os.path.getsize(part) == 0:          # died before its header reached the file
            unlink_quiet(part)
    if extra is not None and len(extra):
        _append_rows(part, raw, columns, extra, first_row, precision)
    if _is_file(part):
        os.replace(part, path)
    if not _is_file(path):
        write_text_atomic(path, ",".join(["t"] + list(columns)) + "\n")
    rows, last = _count_rows(path)
    paths = {"csv": path}
    if _is_file(raw):
        try:
            if rows and ("npz" in formats or "mat" in formats):
                data = np.fromfile(raw, dtype=np.float64)
                data = data[: (data.size // ncol) * ncol].reshape(-1, ncol)[:rows]
                paths.update(export_binary(data, path, list(columns), formats))
        finally:
            unlink_quiet(raw)
    return paths, rows, last


def _is_file(p: Path) -> bool:
    """A regular file, not a symbolic link (whatever it points to)."""
    try:
        return stat.S_ISREG(os.lstat(p).st_mode)
    except OSError:
        return False


def _append_rows(part: Path, raw: Path, columns: list[str], extra: np.ndarray,
                 first_row: int, precision: int) -> None:
    """Append the rows of ``extra`` (rows ``first_row, ...``) that ``part`` (created with its
    header if missing) does not hold yet, and make the binary spill ``raw`` hold the same
    rows."""
    if not _is_file(part):
        with create_new(part) as f:
            f.write((",".join(["t"] + list(columns)) + "\n").encode("ascii"))
    rows, _ = _count_rows(part)
    new = extra[max(0, rows - first_row):]
    if not len(new):
        return
    flags = os.O_WRONLY | os.O_APPEND | getattr(os, "O_NOFOLLOW", 0)
    with os.fdopen(os.open(part, flags), "wb") as f:
        f.write(format_rows(np.ascontiguousarray(new), row_digits(len(columns), precision)))
    if _is_file(raw):
        with os.fdopen(os.open(raw, os.O_WRONLY | getattr(os, "O_NOFOLLOW", 0)), "wb") as f:
            f.truncate(8 * len(new[0]) * rows)
            f.seek(0, os.SEEK_END)
            np.ascontiguousarray(new).tofile(f)


def _count_rows(path: Path) -> tuple[int, float | None]:
    """Data rows of a signals CSV and the time of the last one."""
    lines, tail = 0, b""
    with open(path, "rb") as f:
        while chunk := f.read(1 << 20):
            lines += chunk.count(b"\n")
            tail = (tail + chunk)[-4096:]
    rows = max(0, lines - 1)
    last = float(tail.rstrip(b"\n").rsplit(b"\n", 1)[-1].split(b",", 1)[0]) if rows else None
    return rows, last


def cut_to_complete_rows(path: Path, good: int, exact: bool = True) -> None:
    """Truncate ``path`` to at most ``good`` bytes, ending at a newline (complete rows only);
    ``exact=False``: ``good`` is only the file size, the end is found from the last newline.
    A symbolic link at ``path`` is never followed."""
    size = os.path.getsize(path)
    cut = min(size, good)
    if cut < size or cut < good or not exact:
        with os.fdopen(os.open(path, os.O_RDWR | getattr(os, "O_NOFOLLOW", 0)), "r+b") as f:
            if cut < good or not exact:             # cut back to the last newline
                back = min(cut, 1 << 20)
                f.seek(cut - back)
                tail = f.read(back)
                cut -= back - (tail.rfind(b"\n") + 1)
            f.truncate(cut)


def _mat_name(s: str) -> str:
    s = re.sub(r"\W", "_", s)
    return s if s[:1].isalpha() else "b_" + s


def _mat_dict(t: np.ndarray, groups: dict[str, np.ndarray], columns: list[str]) -> dict:
    """MATLAB layout: ``t`` (N,1) and one struct per block, ``plant.x`` (N, width), so MATLAB
    reads ``plant.x(:, 1)``; ``columns`` lists the CSV column names."""
    out: dict[str, Any] = {"t": t.reshape(-1, 1),
                           "columns": np.array(["t"] + columns, dtype=object)}
    for key, arr in groups.items():
        blk, _, port = key.partition(".")
        b = _mat_name(blk)
        if b in ("t", "columns"):
            b += "_"
        out.setdefault(b, {})[_mat_name(port or "value")] = arr
    return out
