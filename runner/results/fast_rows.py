"""``signals.csv`` rows formatted in compiled code, byte for byte as ``%.{d}g`` writes them.

``signal_files.format_rows`` formats a chunk with one Python ``%``, which is a large share of a
compiled run's time. When numba is
already loaded (the compiled backend), it uses this instead, for columns of at most
:data:`MAX_DIGITS` significant digits:

* the ``P`` significant digits of ``|v|`` are ``round(|v| 10^(P-1-e))`` with
  ``e = floor(log10 |v|)``, computed in floating point with one or two roundings (exact powers
  of ten up to 1e22, ``|P-1-e| <= 44``): the scaled value, below 1e12 < 2^53, is off by at
  most one unit in its last place, far inside what decides the rounding;
* a value whose scaled fraction lies within four such units of one half (a near tie, where
  only exact arithmetic decides), that is not finite, or whose scale is out of that range, is
  formatted by Python's ``%`` (about 2e-5 of the values with 10 digits): the compiled
  writer stops before it and goes on after it;
* the digits are then laid out as C's ``%g`` does: exponent form when the exponent (after
  rounding) is below -4 or at least ``P``, trailing zeros and a trailing point removed, an
  exponent of at least two digits.

numba caches the machine code next to this module (in its user cache folder where that is
read-only): the first compiled run on a machine compiles it.

The tests compare it with ``%`` on random values of every magnitude, near ties, powers of ten,
integers, zeros of both signs and the special values.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

#: columns with more significant digits are formatted by Python (the floating-point scaling
#: above is exact enough to round ``P <= 12`` digits)
MAX_DIGITS = 12
_POW10 = np.array([10.0 ** k for k in range(23)])          # exact in binary64
_TIES = 2.0 ** -50                      #: four units in the last place, relative
_SCALE = 44                             #: largest |P-1-e| (two roundings)
#: longest text of one number: sign, P digits, point, "e-" and three exponent digits
_WIDTH = MAX_DIGITS + 7


@njit(cache=True, nogil=True, error_model="numpy")
def _decimal(v, p):
    """(ok, mantissa, exponent) of finite nonzero ``v`` to ``p`` significant digits; ok is
    False where floating point cannot decide (see the module docstring)."""
    a = abs(v)
    e = int(math.floor(math.log10(a)))
    lo, hi = _POW10[p - 1], _POW10[p]
    for _ in range(2):
        k = p - 1 - e
        if k > _SCALE or k < -_SCALE:
            return False, np.uint64(0), 0
        if k > 22:
            s = (a * _POW10[22]) * _POW10[k - 22]
        elif k >= 0:
            s = a * _POW10[k]
        elif k >= -22:
            s = a / _POW10[-k]
        else:
            s = (a / _POW10[22]) / _POW10[-k - 22]
        if s >= hi:
            e += 1
        elif s < lo:
            e -= 1
        else:
            break
    if not (lo <= s < hi):
        return False, np.uint64(0), 0
    r = math.floor(s)
    f = s - r
    if abs(f - 0.5) < s * _TIES:
        return False, np.uint64(0), 0
    m = np.uint64(r) + np.uint64(1 if f > 0.5 else 0)
    if m == np.uint64(hi):
        m = np.uint64(lo)
        e += 1
    return True, m, e


@njit(cache=True, nogil=True, error_model="numpy")
def _put_digits(out, k, m, nd, point):
    """Write the ``nd`` digits of ``m`` at ``out[k:]``, a point after the first ``point`` of
    them when ``0 < point < nd``; return the new end."""
    end = k + nd + (1 if 0 < point < nd else 0)
    i = end - 1
    ten = np.uint64(10)
    for d in range(nd - 1, -1, -1):
        out[i] = np.uint8(48) + np.uint8(m % ten)
        m //= ten
        i -= 1
        if d == point and 0 < point < nd:
            out[i] = 46                                      # '.'
            i -= 1
    return end


@njit(cache=True, nogil=True, error_model="numpy")
def _put_number(out, k, v, m, e, p):
    """Write ``v`` (``p`` digits ``m``, exponent ``e``) as ``%.{p}g`` at ``out[k:]``; return
    the new end."""
    if v < 0 or (v == 0.0 and math.copysign(1.0, v) < 0):
        out[k] = 45                                          # '-'
        k += 1
    if v == 0.0:
        out[k] = 48                                          # '0'
        return k + 1
    nd = p                                                   # digits kept: no trailing 0
    ten = np.uint64(10)
    while nd > 1 and m % ten == 0:
        m //= ten
        nd -= 1
    if e < -4 or e >= p:                                     # d[.ddd]e+XX
        k = _put_digits(out, k, m, nd, 1)
        out[k] = 101                                         # 'e'
        out[k + 1] = 45 if e < 0 else 43                     # '-' / '+'
        k += 2
        x = -e if e < 0 else e
        if x >= 100:
            out[k] = 48 + x // 100
            k += 1
        out[k] = 48 + (x // 10) % 10
        out[k + 1] = 48 + x % 10
        return k + 2
    if e < 0:                                                # 0.000ddd
        out[k] = 48
        out[k + 1] = 46
        k += 2
        for _ in range(-e - 1):
            out[k] = 48
            k += 1
        return _put_digits(out, k, m, nd, 0)
    if nd <= e + 1:                                          # ddd000 (an integer)
        k = _put_digits(out, k, m, nd, 0)
        for _ in range(e + 1 - nd):
            out[k] = 48
            k += 1
        return k
    return _put_digits(out, k, m, nd, e + 1)                 # ddd.ddd


@njit(cache=True, nogil=True, error_model="numpy")
def _write(block, digits, out, k, pos):
    """Write the values of ``block`` from flat index ``pos`` on into ``out`` from ``k``, each
    with the comma before it or the newline after it; stop before a value that Python must
    format (its comma written). Return the end in ``out`` and where it stopped (``block.size``
    when it wrote everything)."""
    n, c = block.shape
    i0 = pos // c
    for i in range(i0, n):
        for j in range(pos - i0 * c if i == i0 else 0, c):
            if j:
                out[k] = 44                                  # ','
                k += 1
            v = block[i, j]
            p = digits[j]
            if v == 0.0:
                k = _put_number(out, k, v, np.uint64(0), 0, p)
            else:
                ok = False
                if math.isfinite(v):
                    ok, m, e = _decimal(v, p)
                if not ok:
                    return k, i * c + j
                k = _put_number(out, k, v, m, e, p)
            if j == c - 1:
                out[k] = 10                                  # '\n'
                k += 1
    return k, n * c


def format_rows(block: np.ndarray, digits: np.ndarray) -> bytes:
    """What ``signal_files.format_rows`` returns, for ``digits`` of at most ``MAX_DIGITS``."""
    block = np.ascontiguousarray(block, dtype=np.float64)
    digits = np.ascontiguousarray(digits, dtype=np.int64)
    n, c = block.shape
    out = np.empty(n * (c * (_WIDTH + 1) + 1), dtype=np.uint8)
    k, pos = _write(block, digits, out, 0, 0)
    while pos < n * c:                                       # a value only Python decides
        i, j = divmod(pos, c)
        text = b"%.*g" % (int(digits[j]), block[i, j]) + (b"\n" if j == c - 1 else b"")
        out[k:k + len(text)] = np.frombuffer(text, dtype=np.uint8)
        k, pos = _write(block, digits, out, k + len(text), pos + 1)
    return out[:k].tobytes()


def warm_up() -> None:
    """Load (or compile) the machine code now, as a sweep's parent does before it forks."""
    format_rows(np.array([[0.5, -1.25e-7]]), np.array([12, 10]))
