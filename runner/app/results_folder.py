"""Reading what a run left, for ``fmuloop report`` and ``fmuloop compare``: a run's results
folder (``run.json``, ``metrics.json``, ``diagram.resolved.yaml``, the signals: the exact
``signals.npz`` where the run wrote one, else ``signals.csv``), a sweep's folder
(``summary.json``, a run folder per variant), and a signal table written by another tool (a CSV
whose first column is time, quoted names allowed, as FMPy's ``write_csv`` writes them).

Every problem is a ``ResultsError`` naming the file (and the line of a CSV) and what was
expected; nothing is written.
"""
from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fmuloop.errors import InputFileError, ResultsError
from fmuloop.input_files import read_input

__all__ = ["SignalTable", "RunFolder", "folder_kind", "read_run_folder", "read_sweep_rows",
           "read_signal_file", "read_signals"]

MAX_TABLE_BYTES = 4 << 30          # a signal file larger than this is refused


@dataclass
class SignalTable:
    """Signals on one time grid: ``t`` (N,), ``data`` (N, C) for ``columns`` (``block.port[i]``
    names, or a CSV's own); ``exact``: float64 as computed (NPZ) rather than rounded text."""

    source: Path
    columns: list[str]
    t: np.ndarray
    data: np.ndarray
    exact: bool

    def column(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]


@dataclass
class RunFolder:
    path: Path
    run: dict[str, Any] | None
    metrics: dict[str, Any] | None
    tree: dict[str, Any] | None
    signals: SignalTable | None
    plots: list[Path] = field(default_factory=list)


#: a results JSON file larger than this is refused unread
MAX_JSON_BYTES = 64_000_000


def _json(path: Path) -> Any:
    try:
        return json.loads(read_input(path, "a results", max_bytes=MAX_JSON_BYTES))
    except InputFileError as err:
        raise ResultsError(str(err)) from err
    except (UnicodeDecodeError, ValueError) as err:
        raise ResultsError(f"{path}: cannot be read as JSON: {err}") from err


def folder_kind(path: str | Path) -> str:
    """``run`` (a ``run.json`` or ``signals.csv``) or ``sweep`` (a ``summary.json``); a
    ``ResultsError`` for anything else."""
    p = Path(path)
    if not p.exists():
        raise ResultsError(f"{p}: no such folder")
    if not p.is_dir():
        raise ResultsError(f"{p}: not a folder; expected a results folder of fmuloop run or "
                           "fmuloop sweep")
    if (p / "summary.json").is_file():
        return "sweep"
    if (p / "run.json").is_file() or (p / "signals.csv").is_file():
        return "run"
    raise ResultsError(f"{p}: not a results folder (no run.json, signals.csv or summary.json); "
                       "expected the --out folder of fmuloop run or fmuloop sweep")


def read_run_folder(path: str | Path, signals: bool = True) -> RunFolder:
    """The files of a run's results folder; those it lacks are None."""
    p = Path(path)
    if folder_kind(p) != "run":
        raise ResultsError(f"{p}: a sweep folder (summary.json); expected one run's folder")
    run = _json(p / "run.json") if (p / "run.json").is_file() else None
    metrics = _json(p / "metrics.json") if (p / "metrics.json").is_file() else None
    tree = None
    if (p / "diagram.resolved.yaml").is_file():
        from fmuloop.errors import FmuloopError
        from fmuloop.runner.frontend.safe_yaml import load_yaml, read_text
        try:
            text = read_text(p / "diagram.resolved.yaml", "resolved diagram")
            tree = load_yaml(text, str(p / "diagram.resolved.yaml"))[0]
        except FmuloopError:
            tree = None                  # the page then has no picture, and says so
    table = None
    if signals and ((p / "signals.npz").is_file() or (p / "signals.csv").is_file()):
        table = read_signals(p)
    plots = sorted(f for f in p.glob("*.png") if f.is_file())
    return RunFolder(p, run, metrics, tree if isinstance(tree, dict) else None, table, plots)


def read_sweep_rows(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a sweep's ``summary.json`` (variant, label, values, metrics, status,
    message)."""
    rows = _json(Path(path) / "summary.json")
    if not isinstance(rows, list) or not all(isinstance(r, dict) and "variant" in r
                                             for r in rows):
        raise ResultsError(f"{Path(path) / 'summary.json'}: expected a list of variant rows "
                           "as fmuloop sweep writes them")
    return rows


def read_signals(path: str | Path) -> SignalTable:
    """The signals of a results folder (its NPZ if it has one, else its CSV) or of a file."""
    p = Path(path)
    if p.is_dir():
        folder_kind(p)
        if (p / "signals.npz").is_file() and (p / "signals.csv").is_file():
            return _read_npz(p / "signals.npz", _csv_header(p / "signals.csv"))
        if not (p / "signals.csv").is_file():
            raise ResultsError(f"{p}: a results folder without signals.csv")
        return read_signal_file(p / "signals.csv")
    return read_signal_file(p)


def _check_file(p: Path) -> None:
    if not p.exists():
        raise ResultsError(f"{p}: no such file or folder")
    if not p.is_file():
        raise ResultsError(f"{p}: not a regular file")
    if p.stat().st_size > MAX_TABLE_BYTES:
        raise ResultsError(f"{p}: larger than {MAX_TABLE_BYTES >> 30} GiB")


def _csv_header(p: Path) -> list[str]:
    _check_file(p)
    try:
        with open(p, encoding="utf-8", newline="") as f:
            first = f.readline()
    except (OSError, UnicodeDecodeError) as err:
        raise ResultsError(f"{p}: cannot be read as text: {err}") from err
    if not first.strip():
        raise ResultsError(f"{p}:1: empty; expected a header line 't,block.port[0],...' "
                           "(time first)")
    names = [c.strip() for c in next(csv.reader([first]))]
    if len(names) < 2 or any(not n for n in names):
        raise ResultsError(f"{p}:1: header {first.strip()!r}: expected time and at least one "
                           "signal, every column named")
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ResultsError(f"{p}:1: column(s) {', '.join(dup)} appear more than once")
    return names


def read_signal_file(path: str | Path) -> SignalTable:
    """A CSV (header, then one row of numbers per time, time first and non-decreasing) or an
    NPZ written by fmuloop."""
    p = Path(path)
    if p.suffix.lower() == ".npz":
        _check_file(p)
        return _read_npz(p, None)
    names = _csv_header(p)
    try:
        rows = np.loadtxt(p, delimiter=",", skiprows=1, ndmin=2, dtype=float, encoding="utf-8")
    except (ValueError, UnicodeDecodeError):
        _locate_bad_row(p, names)
        raise
    except OSError as err:
        raise ResultsError(f"{p}: cannot be read: {err}") from err
    if rows.size == 0:
        rows = np.zeros((0, len(names)))
    _check_times(p, rows[:, 0], names[0])
    return SignalTable(p, names[1:], rows[:, 0].copy(), rows[:, 1:], exact=False)


def _locate_bad_row(p: Path, names: list[str]) -> None:
    """Raise the ``ResultsError`` of the first row numpy could not read."""
    with open(p, encoding="utf-8", errors="replace", newline="") as f:
        for lineno, line in enumerate(f, start=1):
            if lineno == 1 or not line.strip():
                continue
            cells = line.rstrip("\r\n").split(",")
            if len(cells) != len(names):
                raise ResultsError(f"{p}:{lineno}: {len(cells)} values; the header has "
                                   f"{len(names)} columns")
            for name, cell in zip(names, cells):
                try:
                    float(cell)
                except ValueError:
                    raise ResultsError(f"{p}:{lineno}: column {name!r}: {cell.strip()!r} is "
                                       "not a number") from None
    raise ResultsError(f"{p}: cannot be read as numbers")


def _check_times(p: Path, t: np.ndarray, name: str) -> None:
    if t.size and not np.all(np.isfinite(t)):
        i = int(np.nonzero(~np.isfinite(t))[0][0])
        raise ResultsError(f"{p}:{i + 2}: time {name!r} is {t[i]}; expected a finite number")
    back = np.nonzero(np.diff(t) < 0)[0]
    if back.size:
        i = int(back[0]) + 1
        raise ResultsError(f"{p}:{i + 2}: time {t[i]:g} is before the previous row's "
                           f"{t[i - 1]:g}; expected non-decreasing times")


def _read_npz(p: Path, header: list[str] | None) -> SignalTable:
    """fmuloop's NPZ: ``t`` and one (N, width) array per ``block.port``, columns named as the
    CSV header ``header`` names them (else ``block.port[i]``)."""
    from fmuloop.runner.results.signal_files import group_columns
    try:
        with np.load(p, allow_pickle=False) as z:
            arrays = {k: np.asarray(z[k], dtype=float) for k in z.files}
    except (OSError, ValueError) as err:
        raise ResultsError(f"{p}: cannot be read as NPZ: {err}") from err
    if "t" not in arrays:
        raise ResultsError(f"{p}: no array 't'; expected fmuloop's signals.npz")
    t = arrays.pop("t").reshape(-1)
    if header is not None:
        cols = header[1:]
        groups = group_columns(cols)
        if set(groups) != set(arrays):
            raise ResultsError(f"{p}: its arrays do not match the columns of signals.csv")
        data = np.zeros((len(t), len(cols)))
        for key, idx in groups.items():
            data[:, idx] = arrays[key].reshape(len(t), -1)
    else:
        cols, parts = [], []
        for key, a in arrays.items():
            a = a.reshape(len(t), -1)
            cols += [f"{key}[{i}]" for i in range(a.shape[1])]
            parts.append(a)
        data = np.column_stack(parts) if parts else np.zeros((len(t), 0))
    _check_times(p, t, "t")
    return SignalTable(p, cols, t, data, exact=True)
