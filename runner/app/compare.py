"""``fmuloop compare A B``: two runs' signals, signal by signal, within tolerances.

A value pair agrees when ``|a - b| <= max(atol, rtol * max(|a|, |b|))`` (symmetric, as
OMSimulator's ``compareSimulationResults`` and Python's ``math.isclose``; NaN agrees only with
NaN). Signals are matched by name; those on one side only are listed and not compared.

Time grids: on the same grid the rows are compared one by one. On different grids both sides
are linearly interpolated onto the union of their sample times (as OMSimulator does), so a
jump (an event, a sampled output) shows a difference of up to its height near the jump;
FMPy's ``validate_result`` instead draws a band around the reference, 10 % of its range wide,
too loose for 1e-10. The compared span is ``--window T0 T1``, else from the earlier start to
the later end of the two runs: a side that does not cover it (a run that stopped early) is a
difference too.
"""
from __future__ import annotations

import csv
import fnmatch
import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fmuloop.errors import ResultsError
from fmuloop.runner.app.results_folder import SignalTable

__all__ = ["SignalDiff", "Comparison", "compare_tables", "format_comparison", "difference_plot",
           "differences_csv"]


@dataclass
class SignalDiff:
    """One signal's comparison: the largest ``|A - B|`` (``max_abs``) and its worst point
    (farthest beyond, or nearest to, the tolerance): time, values, difference, tolerance."""

    name: str
    max_abs: float
    t: float
    a: float
    b: float
    diff: float
    tol: float
    ok: bool

    @property
    def ratio(self) -> float:
        if self.diff == 0:
            return 0.0
        return self.diff / self.tol if self.tol > 0 else float("inf")


@dataclass
class Comparison:
    a: SignalTable
    b: SignalTable
    rtol: float
    atol: float
    span: tuple[float, float]
    times: np.ndarray
    diffs: list[SignalDiff]
    only_a: list[str]
    only_b: list[str]
    interpolated: bool
    uncovered: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    curves: dict[str, np.ndarray] = field(default_factory=dict)   # A - B on ``times``

    @property
    def failed(self) -> list[SignalDiff]:
        return [d for d in self.diffs if not d.ok]

    @property
    def ok(self) -> bool:
        return not self.failed and not self.uncovered


def _dedupe(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Keep the last of rows that share a time (an event's two rows) for interpolation."""
    keep = np.append(np.diff(t) > 0, True)
    return t[keep], y[keep]


def _covers(tab: SignalTable, span: tuple[float, float]) -> str | None:
    t0, t1 = span
    eps = 1e-9 * max(1.0, abs(t0), abs(t1))
    if tab.t[0] > t0 + eps:
        return f"starts at t = {tab.t[0]:g} s, after the compared span starts ({t0:g} s)"
    if tab.t[-1] < t1 - eps:
        return f"ends at t = {tab.t[-1]:g} s, before the compared span ends ({t1:g} s)"
    return None


def compare_tables(a: SignalTable, b: SignalTable, rtol: float = 1e-6, atol: float = 1e-9,
                   window: tuple[float, float] | None = None,
                   signals: list[str] | None = None) -> Comparison:
    """Compare ``a`` and ``b`` (module docstring); ``signals``: fnmatch patterns of the names
    to compare (default all)."""
    if not (np.isfinite(rtol) and rtol >= 0 and np.isfinite(atol) and atol >= 0):
        raise ResultsError(f"--rtol {rtol:g} --atol {atol:g}: expected finite numbers >= 0")
    for tab, side in ((a, "A"), (b, "B")):
        if len(tab.t) == 0:
            raise ResultsError(f"{tab.source}: no rows ({side} holds no sample to compare)")
    pick = (lambda n: any(fnmatch.fnmatchcase(n, p) for p in signals)) if signals else \
        (lambda n: True)
    names_a = [n for n in a.columns if pick(n)]
    names_b = set(n for n in b.columns if pick(n))
    common = [n for n in names_a if n in names_b]
    only_a = [n for n in names_a if n not in names_b]
    only_b = [n for n in b.columns if pick(n) and n not in set(names_a)]
    if not common:
        what = f" matching {' '.join(signals)}" if signals else ""
        raise ResultsError(f"{a.source} and {b.source} have no signal{what} in common "
                           f"(A: {', '.join(a.columns[:5]) or 'none'}...; B: "
                           f"{', '.join(b.columns[:5]) or 'none'}...)")
    if window is not None:
        t0, t1 = float(window[0]), float(window[1])
        if not (np.isfinite(t0) and np.isfinite(t1) and t0 < t1):
            raise ResultsError(f"--window {t0:g} {t1:g}: expected finite T0 < T1")
        span = (t0, t1)
    else:
        span = (min(a.t[0], b.t[0]), max(a.t[-1], b.t[-1]))
    uncovered = [f"{side} ({tab.source}) {why}" for tab, side in ((a, "A"), (b, "B"))
                 if (why := _covers(tab, span))]
    lo, hi = max(span[0], a.t[0], b.t[0]), min(span[1], a.t[-1], b.t[-1])
    eps = 1e-9 * max(1.0, abs(lo), abs(hi))
    ia = np.nonzero((a.t >= lo - eps) & (a.t <= hi + eps))[0]
    ib = np.nonzero((b.t >= lo - eps) & (b.t <= hi + eps))[0]
    if lo > hi + eps or not len(ia) or not len(ib):
        raise ResultsError(f"no common times: A covers [{a.t[0]:g}, {a.t[-1]:g}] s, B "
                           f"[{b.t[0]:g}, {b.t[-1]:g}] s, the compared span is "
                           f"[{span[0]:g}, {span[1]:g}] s")
    ta, tb = a.t[ia], b.t[ib]
    same = len(ta) == len(tb) and np.allclose(ta, tb, rtol=0, atol=1e-9 * max(1.0, abs(hi)))
    times = ta if same else np.unique(np.concatenate([ta, tb]))
    out = []
    curves = {}
    for n in common:
        ya, yb = a.column(n)[ia], b.column(n)[ib]
        if not same:
            ya = np.interp(times, *_dedupe(ta, ya))
            yb = np.interp(times, *_dedupe(tb, yb))
        both_nan = np.isnan(ya) & np.isnan(yb)
        diff = np.where(both_nan, 0.0, np.abs(ya - yb))
        diff = np.where(np.isnan(diff), np.inf, diff)
        tol = np.maximum(atol, rtol * np.maximum(np.abs(ya), np.abs(yb)))
        tol = np.where(np.isnan(tol), atol, tol)
        k = int(np.argmax(diff - tol))
        out.append(SignalDiff(n, float(np.max(diff)), float(times[k]), float(ya[k]),
                              float(yb[k]), float(diff[k]), float(tol[k]),
                              bool(diff[k] <= tol[k])))
        curves[n] = ya - yb
    out.sort(key=lambda d: (d.ok, -d.ratio, -d.diff))
    cmp = Comparison(a, b, rtol, atol, span, times, out, only_a, only_b, not same, uncovered,
                     curves=curves)
    for tab, side in ((a, "A"), (b, "B")):
        if not tab.exact and rtol < 1e-9 and atol < 1e-8:
            cmp.notes.append(f"{side} is read from {tab.source.name}, which holds 10 "
                             "significant digits (rounding up to 5e-10 relative); "
                             "simulation.format: npz gives the exact values")
    return cmp


def _g(v: float) -> str:
    return f"{v:.6g}" if np.isfinite(v) else str(v)


def format_comparison(c: Comparison, top: int = 10) -> str:
    """The table of the ``top`` largest differences and the lines that say what was
    compared and what was not."""
    from fmuloop.runner.results.metrics import text_table
    rows = [[d.name, f"{d.diff:.3e}", _g(d.t), _g(d.a), _g(d.b), f"{d.tol:.3g}",
             "ok" if d.ok else "OUTSIDE"] for d in c.diffs[:top]]
    how = "interpolated onto the union of both grids" if c.interpolated else "row by row"
    lines = [f"A: {c.a.source}  B: {c.b.source}",
             f"compared {len(c.diffs)} signals at {len(c.times)} times in "
             f"[{c.times[0]:g}, {c.times[-1]:g}] s ({how}); rtol {c.rtol:g}, atol {c.atol:g}",
             text_table(["signal", "|A - B|", "t (s)", "A", "B", "tolerance", ""], rows)]
    if len(c.diffs) > top:
        lines.append(f"... {len(c.diffs) - top} more signals (all in the CSV)")
    for side, names in (("A", c.only_a), ("B", c.only_b)):
        if names:
            shown = ", ".join(names[:8]) + (f", ... ({len(names)} in all)" if len(names) > 8
                                            else "")
            lines.append(f"only in {side} (not compared): {shown}")
    lines += [f"not covered: {u}" for u in c.uncovered]
    lines += [f"note: {n}" for n in c.notes]
    worst = max(c.diffs, key=lambda d: d.max_abs)
    if c.ok:
        lines.append(f"A and B agree: {len(c.diffs)} signals within the tolerance (largest "
                     f"|A - B| {worst.max_abs:.3g}, {worst.name})")
    else:
        f = c.failed
        what = [f"{len(f)} of {len(c.diffs)} signals outside the tolerance"] if f else []
        what += ["a run does not cover the compared span"] if c.uncovered else []
        lead = f"; largest: {f[0].name}, |A - B| = {f[0].diff:.3g} at t = {f[0].t:g} s" \
            if f else ""
        lines.append("A and B differ: " + " and ".join(what) + lead)
    return "\n".join(lines)


def differences_csv(c: Comparison) -> str:
    """Every compared signal's worst point, and the one-sided signals, as CSV text."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["signal", "status", "max_abs_diff", "t", "a", "b", "diff", "tolerance"])
    for d in c.diffs:
        w.writerow([d.name, "ok" if d.ok else "outside", repr(d.max_abs), repr(d.t),
                    repr(d.a), repr(d.b), repr(d.diff), repr(d.tol)])
    for side, names in (("A", c.only_a), ("B", c.only_b)):
        for n in names:
            w.writerow([n, f"only in {side}", "", "", "", "", "", ""])
    return buf.getvalue()


def difference_plot(c: Comparison, path: Path, panels: int = 6) -> Path:
    """``A - B`` of the worst ``panels`` signals against time, with the tolerance band and
    the worst point marked, written atomically to ``path`` (PNG)."""
    from matplotlib.figure import Figure

    from fmuloop.runner.results.decimate import minmax_decimate
    from fmuloop.runner.results.plots import save_figure_atomic
    shown = c.diffs[:panels]
    fig = Figure(figsize=(9, 0.8 + 2.2 * len(shown)), layout="constrained")
    axes = fig.subplots(len(shown), 1, squeeze=False)[:, 0]
    for ax, d in zip(axes, shown):
        ax.plot(*minmax_decimate(c.times, c.curves[d.name], 8000), lw=1.0,
                color="#1f77b4" if d.ok else "#d62728", label=f"{d.name}: A - B")
        ax.axhline(d.tol, color="#888", lw=0.8, ls="--", label="tolerance at the worst point")
        ax.axhline(-d.tol, color="#888", lw=0.8, ls="--")
        ax.plot([d.t], [d.a - d.b], "o", color="k", ms=4)
        ax.set_ylabel("A - B")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    axes[-1].set_xlabel("t (s)")
    fig.suptitle(f"A: {c.a.source}   B: {c.b.source}", fontsize=9)
    return save_figure_atomic(fig, path, dpi=110)
