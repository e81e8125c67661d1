"""A sweep's summary: the columns of summary.csv/summary.json (``write_summary``), the
printed table of every variant (``format_summary``) and a paper's layout (``format_table``)."""
from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

from fmuloop.runner.results.atomic import write_json_atomic, write_text_atomic
from fmuloop.runner.frontend.loader import yaml_text
from fmuloop.runner.app.sweep_file import TableSpec
from fmuloop.runner.results.metric_tables import format_value


def summary_columns(rows: list[dict], metric_names: list[str]) -> list[tuple[str, str, int | None]]:
    """``(column, metric, component)``: ``name`` for a one-number metric, ``name[i]`` per
    component of a list-valued one (as many as the widest result)."""
    cols = []
    for m in metric_names:
        widths = [len(r["metrics"][m]) if isinstance(r["metrics"].get(m), list) else 0
                  for r in rows if r["metrics"]]
        n = max(widths, default=0)
        cols += [(m, m, None)] if n == 0 else [(f"{m}[{j}]", m, j) for j in range(n)]
    return cols


def _cell(metrics: dict | None, m: str, j: int | None) -> str:
    if not metrics or metrics.get(m) is None:
        return ""
    v = metrics[m]
    if j is None:
        return repr(float(v)) if not isinstance(v, list) else ""
    return repr(float(v[j])) if isinstance(v, list) and j < len(v) else ""


#: first characters that make a spreadsheet read a cell as a formula (OWASP, CSV injection)
_FORMULA = ("=", "+", "-", "@", "\t", "\r")


def csv_text(cell: str) -> str:
    """A text cell of summary.csv / table.csv that a spreadsheet shows as text: one starting
    like a formula (``=``, ``+``, ``-``, ``@``, tab, CR) gets a leading ``'``, unless it is a
    number (``-0.5`` stays a number)."""
    if not cell or not cell.startswith(_FORMULA):
        return cell
    try:
        float(cell)
        return cell
    except ValueError:
        return "'" + cell


def write_summary(out: Path, rows: list[dict], keys: list[str], metric_names: list[str],
                  table: TableSpec | None = None) -> list[Path]:
    """``summary.csv`` (variant, label, swept keys, one column per metric component, status,
    message) and ``summary.json`` (the rows), and with a ``table:`` also ``table.csv`` (the
    printed table's cells at full precision, with the reference rows), all written
    atomically."""
    cols = summary_columns(rows, metric_names)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([csv_text(c) for c in ["variant", "label"] + keys + [c for c, _, _ in cols]
                + ["status", "message"]])
    for r in rows:
        w.writerow([r["variant"], csv_text(r.get("label") or "")]
                   + [csv_text(yaml_text(r["values"][k])) if k in r["values"] else ""
                      for k in keys]
                   + [_cell(r["metrics"], m, j) for _, m, j in cols]
                   + [r["status"], csv_text(r["message"] or "")])
    json_rows = [{"variant": r["variant"], "label": r.get("label"), "values": r["values"],
                  "metrics": None if r["metrics"] is None
                  else {m: r["metrics"].get(m) for m in metric_names},
                  "status": r["status"], "message": r["message"]} for r in rows]
    files = [write_text_atomic(out / "summary.csv", buf.getvalue()),
             write_json_atomic(out / "summary.json", json_rows)]
    if table is not None:
        tbuf = io.StringIO()
        tw = csv.writer(tbuf, lineterminator="\n")
        tw.writerow(["row"] + [csv_text(h) for h, _, _ in table.columns] + ["status"])
        for name, cells, status in _table_rows(rows, table, full=True):
            tw.writerow([csv_text(name)] + cells + [csv_text(status)])
        files.append(write_text_atomic(out / "table.csv", tbuf.getvalue()))
    return files


def _short_names(keys: list[str]) -> list[str]:
    """The shortest trailing dotted part of each key that tells the keys apart."""
    parts = [k.split(".") for k in keys]
    out = []
    for p in parts:
        for n in range(1, len(p) + 1):
            tail = p[-n:]
            if sum(q[-n:] == tail for q in parts) == 1:
                break
        out.append(".".join(tail))
    return out


def _status_text(r: dict) -> str:
    """``ok``, or the status and the message's gist: a traceback's last line, or the part of
    a message before its first ``"; "`` (where and what; the full text is in the CSV)."""
    lines = (r["message"] or "").strip().splitlines()
    if r["status"] == "ok" or not lines:
        return r["status"]
    text = lines[-1] if r["status"] == "error" else lines[0].split("; ")[0]
    return text if text.startswith(r["status"]) else f"{r['status']}: {text}"


def _table(header: list[str], rows: list[list[str]], right: set[int]) -> str:
    """An aligned text table; the columns in ``right`` right-justified, the others left."""
    w = [max(len(c) for c in col) for col in zip(header, *rows)]

    def line(cells):
        return " | ".join(c.rjust(w[j]) if j in right else c.ljust(w[j])
                          for j, c in enumerate(cells)).rstrip()
    return "\n".join([line(header), "-+-".join("-" * x for x in w)] + [line(r) for r in rows])


def format_summary(rows: list[dict], keys: list[str], metric_names: list[str],
                   digits: int = 4) -> str:
    """The summary as one text table: variant, swept values, one column per metric (lists as
    ``a / b``), status (with the gist of the message of a variant that did not finish)."""
    header = ["variant"] + _short_names(keys) + list(metric_names) + ["status"]
    body = []
    for r in rows:
        vals = [yaml_text(r["values"][k]) if k in r["values"] else "" for k in keys]
        if r["metrics"] is None:
            cells = ["-"] * len(metric_names)
        else:
            cells = [format_value(r["metrics"].get(m), digits) for m in metric_names]
        body.append([r["variant"]] + vals + cells + [_status_text(r)])
    text = _table(header, body, right=set(range(1, len(header) - 1)))
    if any(r["metrics"] and any(r["metrics"].get(m) is None for m in metric_names)
           for r in rows):
        text += "\nn/a: no sample in the metric's window (did the run stop early?)"
    return text


def _table_value(metrics: dict | None, m: str, i: int | None) -> Any:
    if not metrics or metrics.get(m) is None:
        return None
    v = metrics[m]
    if i is None:
        return v
    if isinstance(v, list):
        return v[i] if i < len(v) else None
    return v if i == 0 else None


def _table_rows(rows: list[dict], table: TableSpec, full: bool = False
                ) -> list[tuple[str, list[str], str]]:
    """``(row name, cells, status)`` of the table, each variant's row followed by its
    reference row (published numbers) when the table has one for its label; ``full`` gives
    the cells at full precision (CSV) instead of ``digits`` significant digits."""
    fmt = (lambda v: "" if v is None else (repr(float(v)) if not isinstance(v, list)
                                            else " / ".join(repr(float(x)) for x in v))) \
        if full else (lambda v: format_value(v, table.digits))
    out = []
    for j, r in enumerate(rows):
        cells = [fmt(_table_value(r["metrics"], m, i)) if r["metrics"] is not None else
                 ("" if full else "-") for _, m, i in table.columns]
        name = r.get("label") or ", ".join(f"{k.split('.')[-1]}={yaml_text(x)}"
                                           for k, x in r["values"].items()) or r["variant"]
        out.append((name, cells,
                    "ok" if r["status"] == "ok" else _status_text(r)))
        key = r.get("label_key")
        ref = table.reference.get(key)
        last_of_label = j + 1 == len(rows) or rows[j + 1].get("label_key") != key
        if ref is not None and last_of_label:
            out.append(((table.reference_label if full else "  " + table.reference_label),
                        [fmt(v) for v in ref], ""))
    return out


def format_table(rows: list[dict], table: TableSpec) -> str:
    """The summary in the ``table:`` layout: title, one row per variant named by its label,
    a reference row (the published numbers) under each row that has one, and a status column
    only when some variant did not finish."""
    body = _table_rows(rows, table)
    failed = any(r["status"] != "ok" for r in rows)
    header = [""] + [h for h, _, _ in table.columns] + (["status"] if failed else [])
    lines = [[name] + cells + ([status] if failed else []) for name, cells, status in body]
    text = _table(header, lines, right=set(range(1, len(table.columns) + 1)))
    if table.title:
        text = table.title + "\n" + text
    if any(r["metrics"] and any(_table_value(r["metrics"], m, i) is None
                                for _, m, i in table.columns) for r in rows):
        text += "\nn/a: no sample in the metric's window (did the run stop early?)"
    return text

