"""The file format of a saved LTI system: ``.npz`` (NumPy) or ``.mat`` (MATLAB), read by the
``lti`` block and written by ``fmuloop linearize -o``.

Keys (arrays):

* a state-space system: ``A`` (n, n), ``B`` (n, m), ``C`` (p, n), ``D`` (p, m) (``D`` may be
  left out: zeros);
* or a transfer function: ``num`` and ``den``, coefficient vectors highest power first (SISO),
  or (p, m, k) arrays padded with leading zeros (MIMO; a 1-D ``den`` is a common denominator;
  a MATLAB cell array from ``tfdata`` also works);
* ``dt`` (or MATLAB's ``Ts``): the sample period of a discrete-time system; absent or 0 means
  continuous time;
* optional, ignored when read: ``states``, ``inputs``, ``outputs`` (names, as written by
  ``linearize``), ``t``, ``x0``, ``u0``, ``y0`` (its operating point).

Reading executes nothing: ``.npz`` files are read with ``allow_pickle=False`` and ``.mat`` files
with scipy's reader, which holds only data.
"""
from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np

from fmuloop.archives import Archive
from fmuloop.errors import InputFileError
from fmuloop.input_files import open_input

SUFFIXES = (".npz", ".mat")
MAX_STATES = 5_000


class LTIFileError(ValueError):
    """A saved system that is missing, unreadable or inconsistent; the message says which."""


def read_lti_file(path: Path) -> dict:
    """``{"A", "B", "C", "D", "dt"}`` or ``{"num", "den", "dt"}`` from a saved system."""
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise LTIFileError(f"{path}: expected a .npz or .mat file, got {path.suffix or 'no'} "
                           "suffix")
    try:
        if suffix == ".npz":
            with Archive(path, "an LTI data"):    # a regular file, its members within limits
                pass
        with open_input(path, "an LTI data") as f:
            if suffix == ".npz":
                with np.load(f, allow_pickle=False) as z:
                    data = {k: z[k] for k in z.files}
            else:
                from scipy.io import loadmat
                data = {k: v for k, v in loadmat(f).items() if not k.startswith("__")}
    except InputFileError as err:
        if err.problem.startswith("is not an LTI data file (not a zip"):
            raise LTIFileError(f"{path}: cannot be read as a {suffix} file (not a zip "
                               "archive)") from err
        raise LTIFileError(str(err)) from err
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, NotImplementedError) as err:
        raise LTIFileError(f"{path}: cannot be read as a {suffix} file ({err})") from err
    return _system_arrays(path, data)


def _system_arrays(path: Path, data: dict) -> dict:
    dt = data.get("dt", data.get("Ts", 0.0))
    try:
        dt = float(np.asarray(dt, dtype=float).reshape(()))
    except (TypeError, ValueError) as err:
        raise LTIFileError(f"{path}: dt must be one number, got {np.shape(dt)}") from err
    if not (np.isfinite(dt) and dt >= 0):
        raise LTIFileError(f"{path}: dt must be 0 (continuous) or a positive period, got {dt}")
    if "A" in data:
        return dict(_state_space(path, data), dt=dt)
    if "num" in data and "den" in data:
        return {"num": _coefficients(path, "num", data["num"]),
                "den": _coefficients(path, "den", data["den"]), "dt": dt}
    keys = ", ".join(sorted(data)) or "none"
    raise LTIFileError(f"{path}: has keys {keys}; expected A, B, C, D (a state-space system) "
                       "or num, den (a transfer function)")


def _matrix(path: Path, key: str, v) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError) as err:
        raise LTIFileError(f"{path}: {key} is not a numeric array") from err
    if a.ndim > 2:
        raise LTIFileError(f"{path}: {key} must be a matrix, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise LTIFileError(f"{path}: {key} has entries that are not finite")
    return a.reshape(1, -1) if a.ndim == 1 else a.reshape(1, 1) if a.ndim == 0 else a


def _state_space(path: Path, data: dict) -> dict:
    missing = [k for k in ("B", "C") if k not in data]
    if missing:
        raise LTIFileError(f"{path}: a state-space system needs A, B, C (and D); "
                           f"{', '.join(missing)} missing")
    A = _matrix(path, "A", data["A"])
    n = A.shape[0] if A.size else 0
    if A.size and A.shape != (n, n):
        raise LTIFileError(f"{path}: A must be square, got shape {A.shape}")
    if n > MAX_STATES:
        raise LTIFileError(f"{path}: {n} states is more than {MAX_STATES}")
    B, C = _matrix(path, "B", data["B"]), _matrix(path, "C", data["C"])
    A = A.reshape(n, n)
    if n and B.shape[0] != n:
        raise LTIFileError(f"{path}: B has shape {B.shape}; it needs {n} rows (A is {n} x {n})")
    if n and C.shape[1] != n:
        raise LTIFileError(f"{path}: C has shape {C.shape}; it needs {n} columns (A is {n} x {n})")
    m, p = B.shape[1], C.shape[0]
    D = _matrix(path, "D", data["D"]) if "D" in data else np.zeros((p, m))
    if D.shape != (p, m):
        raise LTIFileError(f"{path}: D has shape {D.shape}; it needs ({p}, {m}) (rows of C, "
                           "columns of B)")
    return {"A": A, "B": B.reshape(n, m), "C": C.reshape(p, n), "D": D}


def _coefficients(path: Path, key: str, v):
    """A coefficient vector, a (p, m, k) array, or a MATLAB cell array (object array of
    vectors), as nested lists."""
    a = np.asarray(v)
    if a.dtype == object:
        return [[_vector(path, f"{key}[{i}][{j}]", a[i, j]) for j in range(a.shape[1])]
                for i in range(a.shape[0])] if a.ndim == 2 else \
            _vector(path, key, a.reshape(-1)[0])
    a = _numeric(path, key, a)
    if a.ndim <= 1 or (a.ndim == 2 and a.shape[0] == 1):
        return a.reshape(-1).tolist()
    if a.ndim == 3:
        return [[row.tolist() for row in plane] for plane in a]
    raise LTIFileError(f"{path}: {key} must be a vector or a (p, m, k) array, got shape "
                       f"{a.shape}")


def _vector(path: Path, key: str, v) -> list:
    return _numeric(path, key, np.asarray(v)).reshape(-1).tolist()


def _numeric(path: Path, key: str, a: np.ndarray) -> np.ndarray:
    try:
        a = a.astype(float)
    except (TypeError, ValueError) as err:
        raise LTIFileError(f"{path}: {key} is not numeric") from err
    if not np.all(np.isfinite(a)):
        raise LTIFileError(f"{path}: {key} has entries that are not finite")
    return a


def lti_file_bytes(suffix: str, arrays: dict) -> bytes:
    """The bytes of a ``.npz`` or ``.mat`` file holding ``arrays`` (names as string arrays)."""
    buf = io.BytesIO()
    if suffix == ".npz":
        np.savez(buf, **arrays)
    elif suffix == ".mat":
        from scipy.io import savemat
        savemat(buf, {k: (np.array(v, dtype=object) if _is_names(v) else v)
                      for k, v in arrays.items()})
    else:
        raise LTIFileError(f"expected a .npz or .mat file name, got suffix {suffix!r}")
    return buf.getvalue()


def _is_names(v) -> bool:
    a = np.asarray(v)
    return a.dtype.kind == "U"
