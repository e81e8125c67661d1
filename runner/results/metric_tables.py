"""The metrics as text: one value (``format_value``), the metric table of a run
(``format_metrics_table``) and the diagram's ``tables:`` (``check_tables``, ``format_tables``)."""
from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from fmuloop.errors import DiagramError

__all__ = ["format_value", "text_table", "format_metrics_table", "check_tables",
           "format_tables"]


def format_value(v: Any, digits: int = 6) -> str:
    """A metric value as text: ``%.{digits}g``; lists as ``a / b``; None as ``n/a``."""
    if v is None:
        return "n/a"
    if isinstance(v, (list, tuple, np.ndarray)):
        return " / ".join(format_value(x, digits) for x in v)
    return f"{float(v):.{digits}g}"


def text_table(header: list[str], rows: list[list[str]], right: bool = True) -> str:
    """An aligned text table: ``header``, a rule, ``rows`` (first column left-aligned, the
    others right-aligned unless ``right`` is False)."""
    cols = list(zip(header, *rows))
    w = [max(len(c) for c in col) for col in cols]
    def line(cells):
        return " | ".join((c.ljust(w[0]) if j == 0 else (c.rjust(w[j]) if right else
                           c.ljust(w[j]))) for j, c in enumerate(cells)).rstrip()
    return "\n".join([line(header), "-+-".join("-" * x for x in w)] + [line(r) for r in rows])


def format_metrics_table(metrics: Mapping[str, Any], digits: int = 6) -> str:
    """The metrics as an aligned text table ``metric | value`` (or ``metric | [0] | [1] ...``
    when some metric has several components, one column per component)."""
    if not metrics:
        return "(no metrics)"
    width = max((len(v) if isinstance(v, (list, tuple)) else 1) for v in metrics.values())
    header = ["metric"] + (["value"] if width == 1 else [f"[{j}]" for j in range(width)])
    rows = []
    for name, v in metrics.items():
        vals = list(v) if isinstance(v, (list, tuple)) else [v]
        cells = [format_value(x, digits) for x in vals] + [""] * (width - len(vals))
        if v is None:
            cells = ["n/a"] + [""] * (width - 1)
        rows.append([name] + cells)
    text = text_table(header, rows)
    if any(v is None for v in metrics.values()):
        text += "\nn/a: no sample in the metric's window (did the run stop early?)"
    return text


def _get(obj: Any, key: str, default: Any = None) -> Any:
    if isinstance(obj, Mapping):
        return obj.get(key, default)
    return getattr(obj, key, default)


def check_tables(tables_spec: Sequence[Any] | None, metric_names: Sequence[str]) -> None:
    """Raise ``DiagramError`` if a table cell ``<row>.<col>`` names no metric."""
    known = set(metric_names)
    for i, tab in enumerate(tables_spec or []):
        rows, cols = _get(tab, "rows") or {}, _get(tab, "columns") or {}
        missing = [f"{r}.{c}" for r in rows.values() for c in cols.values()
                   if f"{r}.{c}" not in known]
        title = _get(tab, "title") or f"#{i}"
        if missing:
            raise DiagramError(
                f"table {title!r}: cells need metrics named '<row>.<column>'; not defined in "
                f"metrics: {', '.join(missing)}", where=f"tables[{i}]")
        for label, vals in (_get(tab, "reference") or {}).items():
            if label not in rows or len(vals) != len(cols):
                raise DiagramError(
                    f"table {title!r}: reference {label!r} must name a row ({', '.join(rows)}) "
                    f"and give one number per column ({len(cols)}), got {len(vals)}",
                    where=f"tables[{i}].reference")


def format_tables(tables_spec: Sequence[Any] | None, metrics: Mapping[str, Any],
                  digits: int = 4) -> str:
    """The YAML ``tables:`` as text. Each table has ``title``, ``rows: {label: row_key}`` and
    ``columns: {label: col_key}``; the cell (row, col) shows metric ``"<row_key>.<col_key>"``
    (per-component values as ``a / b``; a missing metric as ``?``). A row with published
    numbers in ``reference: {row label: [one per column]}`` is followed by a line named
    ``reference_label`` (default ``paper``), as in the sweep tables."""
    out = []
    for tab in tables_spec or []:
        rows, cols = _get(tab, "rows") or {}, _get(tab, "columns") or {}
        refs = _get(tab, "reference") or {}
        body = []
        for rlabel, rkey in rows.items():
            body.append([str(rlabel)] + [
                format_value(metrics[f"{rkey}.{ckey}"], digits)
                if f"{rkey}.{ckey}" in metrics else "?" for ckey in cols.values()])
            if rlabel in refs:
                body.append(["  " + (_get(tab, "reference_label") or "paper")]
                            + [format_value(v, digits) for v in refs[rlabel]])
        text = text_table([""] + [str(c) for c in cols], body)
        title = _get(tab, "title")
        out.append((f"{title}\n" if title else "") + text)
    return "\n\n".join(out)
