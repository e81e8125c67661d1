"""``fmuloop report`` and ``fmuloop compare``: their arguments and what they print.

``compare`` exits like ``diff``: 0 when the runs agree within the tolerance, 1 when they
differ, 2 when they cannot be compared (a missing folder, not a results folder, a malformed
CSV, no signal in common: one ``fmuloop: error:`` line).
"""
from __future__ import annotations

import sys
from pathlib import Path

from fmuloop.errors import FmuloopError, one_line

__all__ = ["add_parsers", "report", "compare", "report_after_run", "run_info_stamp"]


def add_parsers(sub) -> None:
    r = sub.add_parser("report", help="write report.html: a self-contained page of a run's or "
                                      "a sweep's results (diagram, metrics, interactive plots)")
    r.add_argument("results", help="results folder of fmuloop run or fmuloop sweep")
    c = sub.add_parser("compare", help="compare two runs signal by signal; exit 1 when they "
                                       "differ beyond the tolerance, 2 when they cannot be "
                                       "compared")
    c.add_argument("a", help="results folder (or signals CSV/NPZ) A")
    c.add_argument("b", help="results folder (or signals CSV/NPZ) B")
    c.add_argument("--rtol", type=float, default=1e-6,
                   help="relative tolerance (default 1e-6): |a-b| <= max(atol, rtol*max(|a|,|b|))")
    c.add_argument("--atol", type=float, default=1e-9, help="absolute tolerance (default 1e-9)")
    c.add_argument("--window", type=float, nargs=2, metavar=("T0", "T1"),
                   help="compare only t in [T0, T1] (s)")
    c.add_argument("--signals", nargs="+", metavar="PATTERN",
                   help="compare only these signals (glob patterns: 'plant.*', 'ctrl.u[0]')")
    c.add_argument("--top", type=int, default=10, help="rows of the printed table (default 10)")
    c.add_argument("--out", "-o", help="folder for differences.png and differences.csv "
                                       "(default results/compare-<A>-vs-<B>)")


def _name(p: Path) -> str:
    if p.is_dir():
        return p.resolve().name
    return p.resolve().parent.name if p.stem == "signals" else p.stem


def report(a) -> int:
    from fmuloop.runner.app.report import write_report
    pages = write_report(a.results)
    print(f"wrote {pages[0]}" + (f" and {len(pages) - 1} variant reports" if len(pages) > 1
                                 else ""))
    return 0


def run_info_stamp(out: Path) -> tuple | None:
    """What identifies the ``run.json`` now in ``out`` (None if there is none): a run that
    publishes one replaces the file, so a changed stamp means this run wrote it."""
    try:
        st = (out / "run.json").stat()
    except OSError:
        return None
    return (st.st_ino, st.st_mtime_ns, st.st_size)


def report_after_run(out: Path, before: tuple | None = None, failed: bool = False) -> None:
    """``fmuloop run --report``: the report of what the run left in ``out`` (also after a
    failure: only if the run replaced ``run.json``, whose stamp was ``before`` at the start,
    never of an older run's files); a problem writing it is a warning line, never the run's
    error."""
    now = run_info_stamp(out)
    if now is None or (failed and now == before):
        return
    from fmuloop.runner.app.report import write_report
    try:
        print(f"report written to {write_report(out)[0]}")
    except FmuloopError as err:
        print(f"fmuloop: warning: no report: {one_line(err)}", file=sys.stderr)


def compare(a) -> int:
    from fmuloop.runner.app.compare import (compare_tables, difference_plot, differences_csv,
                                            format_comparison)
    from fmuloop.runner.app.results_folder import read_signals
    from fmuloop.runner.results.atomic import write_text_atomic
    try:
        if a.top < 1:
            raise FmuloopError(f"--top {a.top}: expected at least 1")
        pa, pb = Path(a.a), Path(a.b)
        c = compare_tables(read_signals(pa), read_signals(pb), a.rtol, a.atol, a.window,
                           a.signals)
        out = Path(a.out) if a.out else Path("results") / f"compare-{_name(pa)}-vs-{_name(pb)}"
        print(format_comparison(c, a.top))
        png = difference_plot(c, out / "differences.png")
        write_text_atomic(out / "differences.csv", differences_csv(c))
        print(f"wrote {png} and differences.csv")
    except FmuloopError as err:
        print(f"fmuloop: error: {one_line(err)}", file=sys.stderr)
        return 2
    return 0 if c.ok else 1
