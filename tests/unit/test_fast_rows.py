"""The compiled CSV writer (results/fast_rows.py) writes exactly the bytes of Python's
``%.{d}g``, which the interpreted backend writes: random values of every magnitude, decimal
and binary ties, powers of ten, integers, zeros of both signs, subnormals and specials."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fmuloop.runner.results import fast_rows
from fmuloop.runner.results.signal_files import percent_rows as python_rows


def same(block, digits):
    block = np.asarray(block, dtype=float)
    digits = np.asarray(digits, dtype=np.int64)
    assert fast_rows.format_rows(block, digits) == python_rows(block, digits)


SPECIAL = [0.0, -0.0, np.inf, -np.inf, np.nan, 5e-324, -2.2250738585072014e-308,
           1.7976931348623157e308, 0.5, 1.5, 2.5, 0.125, 0.375, 1e-5, 1e-4, 0.0001, 99999.5,
           9.9999999995, 9.99999999949, 999999.5, 1e22, 1e23, 0.001, 0.1, 0.3, 1 / 3]


@pytest.mark.parametrize("p", range(1, fast_rows.MAX_DIGITS + 1))
def test_every_magnitude_and_the_special_values(p):
    rng = np.random.default_rng(p)
    mags = rng.integers(-60, 60, (3000, 8))
    block = rng.standard_normal((3000, 8)) * 10.0 ** mags
    block[:, 1] = np.arange(3000) * 0.001                        # a time column
    block[:, 2] = np.round(block[:, 2], 3)                       # decimal ties at p digits
    block[:, 3] = rng.integers(-10 ** 7, 10 ** 7, 3000)          # integers
    block[:, 4] = 10.0 ** rng.integers(-30, 30, 3000)            # powers of ten
    block[:, 5] = (rng.integers(0, 10 ** p, 3000) + 0.5) * 10.0 ** rng.integers(-8, 3, 3000)
    block[:len(SPECIAL), 6] = SPECIAL
    same(block, [min(p + 2, fast_rows.MAX_DIGITS)] + [p] * 7)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=1, max_size=40),
       st.integers(1, fast_rows.MAX_DIGITS))
def test_any_double(values, p):
    same(np.array(values).reshape(-1, 1), [p])


def test_a_chunk_of_mixed_columns_and_one_row():
    same([[0.0, -1.5e-7, 3.0]], [12, 10, 1])
    same(np.zeros((0, 3)), [10, 10, 10])


def test_format_rows_takes_the_compiled_writer_only_where_it_applies():
    """``signal_files.format_rows`` (numba is loaded here) gives Python's bytes for digits
    the compiled writer does not take (0, or more than MAX_DIGITS) as well."""
    from fmuloop.runner.results.signal_files import format_rows

    block = np.array([[0.1, 2 / 3, -1e-9], [1e22, 0.5, np.nan]])
    for d in ([10, 10, 10], [0, 3, 5], [17, 17, 17], [12, 13, 1]):
        assert format_rows(block, np.array(d)) == python_rows(block, np.array(d)), d


def test_without_the_compiled_writer_the_bytes_come_from_python(monkeypatch):
    """Where fast_rows cannot load (numba has no folder to cache it in), % writes the CSV."""
    from fmuloop.runner.results import signal_files

    monkeypatch.setattr(signal_files, "_fast_rows", lambda: None)
    block = np.array([[0.1, 2 / 3], [1e22, -0.0]])
    assert signal_files.format_rows(block, np.array([10, 10])) == \
        python_rows(block, np.array([10, 10]))
