"""A sweep's report page: the summary table (swept values, metrics, status and message), each
variant linked to its own report (``<variant>/report.html``), and the sweep's files."""
from __future__ import annotations

from html import escape
from pathlib import Path
from typing import Any

from fmuloop.runner.app.report.run_page import ASSETS
from fmuloop.runner.results.metrics import format_value

__all__ = ["sweep_page"]


def _value(v: Any) -> str:
    from fmuloop.runner.frontend.loader import yaml_text
    return yaml_text(v)


def sweep_page(folder: Path, rows: list[dict], linked: set[str], title: str) -> str:
    """The HTML text of the sweep in ``folder`` with its ``summary.json`` ``rows``; the
    variants in ``linked`` have a report of their own."""
    keys = list(dict.fromkeys(k for r in rows for k in (r.get("values") or {})))
    metrics = list(dict.fromkeys(m for r in rows for m in (r.get("metrics") or {})))
    head = ["variant", "label"] + keys + metrics + ["status", "message"]
    body = []
    for r in rows:
        v = str(r["variant"])
        name = f"<a href='{escape(v)}/report.html'>{escape(v)}</a>" if v in linked \
            else escape(v)
        cells = [name, escape(str(r.get("label") or ""))]
        cells += [escape(_value((r.get("values") or {})[k])) if k in (r.get("values") or {})
                  else "" for k in keys]
        cells += [escape(format_value((r.get("metrics") or {}).get(m), 4))
                  if r.get("metrics") is not None else "-" for m in metrics]
        status = str(r.get("status"))
        cells += [f"<span class='status {'ok' if status == 'ok' else 'bad'}'>"
                  f"{escape(status)}</span>", escape(str(r.get("message") or ""))]
        cls = "" if status == "ok" else " class='failed'"
        body.append(f"<tr{cls}>" + "".join(
            f"<td class='num'>{c}</td>" if 1 < j < len(head) - 2 else f"<td>{c}</td>"
            for j, c in enumerate(cells)) + "</tr>")
    table = "<table><tr>" + "".join(f"<th>{escape(h)}</th>" for h in head) + "</tr>" + \
        "".join(body) + "</table>"
    files = [n for n in ("summary.csv", "summary.json", "table.csv")
             if (folder / n).is_file()]
    failed = sum(1 for r in rows if r.get("status") != "ok")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>fmuloop sweep report: {escape(title)}</title>
<style>{(ASSETS / "report.css").read_text()}</style>
</head><body>
<h1>{escape(title)} <span class="status {'ok' if not failed else 'bad'}">{len(rows)} variants,
{failed} not ok</span></h1>
<div class="sub">fmuloop sweep report of {escape(str(folder))}. A variant's name opens its
own report.</div>
<h2>Summary</h2>{table}
<h2>Files</h2><p>{", ".join(f"<a href='{n}'>{n}</a>" for n in files)}</p>
</body></html>
"""
