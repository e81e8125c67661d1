"""``fmuloop report RESULTS_DIR``: a self-contained HTML page of a run (run_page.py) or of a
sweep (sweep_page.py, with a page per variant), written atomically as ``report.html`` inside
the folder it describes; nothing else is written."""
from __future__ import annotations

from pathlib import Path

from fmuloop.runner.app.results_folder import folder_kind, read_run_folder, read_sweep_rows
from fmuloop.runner.results.atomic import write_text_atomic
from fmuloop.runner.results.paths import inside

__all__ = ["write_report", "REPORT_NAME"]

REPORT_NAME = "report.html"


def _run_report(folder: Path, back: str | None = None) -> Path:
    from fmuloop.runner.app.report.run_page import run_page
    rf = read_run_folder(folder)
    title = Path((rf.run or {}).get("diagram") or folder.name).stem
    if back:
        title += f" (variant {folder.name})"
    return write_text_atomic(inside(folder, REPORT_NAME), run_page(rf, title, back))


def write_report(folder: str | Path) -> list[Path]:
    """Write the report of the results folder ``folder`` (a run's or a sweep's); return the
    pages written (a sweep's first, then one per variant that has results)."""
    from fmuloop.runner.app.report.sweep_page import sweep_page
    folder = Path(folder)
    if folder_kind(folder) == "run":
        return [_run_report(folder)]
    rows = read_sweep_rows(folder)
    pages, linked = [], set()
    for r in rows:
        sub = folder / str(r["variant"])
        if sub.is_dir() and ((sub / "run.json").is_file() or (sub / "signals.csv").is_file()) \
                and sub.resolve().parent == folder.resolve():
            pages.append(_run_report(sub, back=f"../{REPORT_NAME}"))
            linked.add(str(r["variant"]))
    title = folder.name
    page = write_text_atomic(inside(folder, REPORT_NAME), sweep_page(folder, rows, linked, title))
    return [page] + pages
