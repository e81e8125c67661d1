"""Min/max decimation of long traces for plots (PNG panels, the HTML report): each bucket of
samples keeps its smallest and its largest value at their own times, in time order, so peaks,
spikes and the envelope of noise survive while a million samples become a few thousand."""
from __future__ import annotations

import numpy as np

__all__ = ["minmax_decimate"]


def minmax_decimate(t: np.ndarray, y: np.ndarray, points: int = 4000
                    ) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y)`` of at most about ``points`` samples: unchanged when ``len(t) <= points``,
    else ``points // 2`` buckets of equal sample count, each giving its minimum and maximum
    (NaN-aware: a bucket of NaN only stays NaN), plus the last samples that fill no bucket."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    n = len(t)
    if n <= points:
        return t, y
    b = n // max(points // 2, 1)
    m = (n // b) * b
    yb = y[:m].reshape(-1, b)
    filled = np.where(np.isnan(yb), np.inf, yb)
    lo = np.argmin(filled, axis=1)
    hi = np.argmax(np.where(np.isnan(yb), -np.inf, yb), axis=1)
    first, second = np.minimum(lo, hi), np.maximum(lo, hi)
    base = np.arange(yb.shape[0]) * b
    idx = np.column_stack([base + first, base + second]).ravel()
    idx = np.concatenate([idx, np.arange(m, n)])
    return t[idx], y[idx]
