"""The time grid of a run: t_n = t0 + n h for n = 0 .. N, where N h = t1 - t0."""
from __future__ import annotations

#: relative tolerance of a span that is a whole number of steps (round-off of the times)
TOL = 1e-9


def whole_steps(span: float, h: float) -> int | None:
    """N with N h = ``span`` to ``TOL * max(1, span)``, else None."""
    n = round(span / h)
    return n if abs(n * h - span) <= TOL * max(1.0, span) else None
