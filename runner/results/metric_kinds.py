"""The metric kinds: what each computes from the streaming accumulators of ``metrics.py``.

A new kind is one entry in ``KIND_TABLE``: its meaning, the accumulator group that collects
it and how its result is formed from the accumulated slices; the schema, the docs and
``Metrics`` read the table.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Mapping

import numpy as np


@dataclass(frozen=True)
class Kind:
    """A metric kind: its ``meaning`` (the JSON schema and the docs show it), the accumulator
    ``group`` that collects it (``sq``: sum of squares, ``sum``, ``max``: running max of |e|,
    ``last``: the last value, with the first one kept), and ``result(acc, count, scale)`` of
    the accumulated slices ``acc`` (``Slices``) over ``count`` samples; ``scalar``: one number
    whatever the signal's width."""

    meaning: str
    group: str
    result: Callable[["Slices", int, float], Any]
    scalar: bool = False


#: the metric kinds: a new kind is one entry here
KIND_TABLE = {
    "rms": Kind("root mean square over the window, per component", "sq",
                lambda a, c, s: np.sqrt(a.sq / c) * abs(s)),
    "max_abs": Kind("maximum of |s| over the window, per component", "max",
                    lambda a, c, s: a.max * abs(s)),
    "mean": Kind("mean over the window, per component", "sum", lambda a, c, s: a.sum / c * s),
    "final": Kind("value at the last sample of the window, per component", "last",
                  lambda a, c, s: a.last * s),
    "final_abs": Kind("|value| at the last sample of the window, per component", "last",
                      lambda a, c, s: np.abs(a.last * s)),
    "drift_norm": Kind("Euclidean norm ||s(t_last) - s(t_first)|| over the window (one number)",
                       "last", lambda a, c, s: float(abs(s) * np.linalg.norm(a.last - a.first)),
                       scalar=True),
    # sqrt(mean ||e||^2) = sqrt(sum of the per-component mean squares)
    "rms_norm": Kind("root mean square of the Euclidean norm ||s(t)|| over the window (one "
                     "number)", "sq",
                     lambda a, c, s: float(math.sqrt(float(np.sum(a.sq)) / c) * abs(s)),
                     scalar=True),
}
class _Meanings(Mapping):
    """kind -> meaning, read from ``KIND_TABLE`` (so an entry added there is a kind here)."""

    def __getitem__(self, kind: str) -> str:
        return KIND_TABLE[kind].meaning

    def __iter__(self) -> Iterator[str]:
        return iter(KIND_TABLE)

    def __len__(self) -> int:
        return len(KIND_TABLE)


#: kind -> meaning (the same text goes into the JSON schema / docs)
KINDS: Mapping[str, str] = _Meanings()


@dataclass(frozen=True)
class Slices:
    """One metric's slices of the accumulators."""

    sq: np.ndarray
    sum: np.ndarray
    max: np.ndarray
    last: np.ndarray
    first: np.ndarray
