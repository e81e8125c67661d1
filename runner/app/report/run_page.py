"""One run's report page: the diagram picture (a click on a block shows its logged signals),
what happened (run.json: status, backend, versions, time; the message and the stack of a
failed, crashed, timed-out or terminated run), the metrics, and an interactive plot per logged
port (plotly.js inlined: the page opens with no server and no network).

Traces longer than ``POINTS`` samples are drawn min/max decimated (results/decimate.py); the
page links the full data (``signals.csv``, ``.npz``, ``.mat``) beside it.
"""
from __future__ import annotations

import base64
import json
from html import escape
from pathlib import Path
from typing import Any

import numpy as np

from fmuloop.runner.app.results_folder import RunFolder
from fmuloop.runner.results.decimate import minmax_decimate
from fmuloop.runner.results.metrics import format_value
from fmuloop.runner.results.signal_files import group_columns

__all__ = ["run_page", "POINTS"]

POINTS = 3000                       # samples per trace at most (min/max pairs beyond)
ASSETS = Path(__file__).with_name("assets")
MAX_EMBEDDED_PNG = 3 << 20          # PNG plots larger than this are linked, not embedded


def _numbers(a: np.ndarray) -> str:
    """A JSON array of ``a`` at 7 significant digits, non-finite values as null."""
    text = np.char.mod("%.7g", a)
    text[~np.isfinite(a)] = "null"
    return "[" + ",".join(text.tolist()) + "]"


def _groups_json(rf: RunFolder) -> tuple[str, list[dict]]:
    """The plot data as JSON text, and per plot its key (``block.port``) and block."""
    tab = rf.signals
    groups, meta = [], []
    for key, idx in group_columns(tab.columns).items():
        traces = []
        for j in idx:
            t, y = minmax_decimate(tab.t, tab.data[:, j], POINTS)
            traces.append('{"name":%s,"x":%s,"y":%s}' % (json.dumps(tab.columns[j]),
                                                       _numbers(t), _numbers(y)))
        groups.append('{"key":%s,"samples":%d,"decimated":%s,"traces":[%s]}' % (
            json.dumps(key), len(tab.t), "true" if len(tab.t) > POINTS else "false",
            ",".join(traces)))
        meta.append({"key": key, "block": key.split(".", 1)[0]})
    blocks = sorted({m["block"] for m in meta})
    text = '{"groups":[%s],"blocks":%s}' % (",".join(groups), json.dumps(blocks))
    return text.replace("</", "<\\/"), meta


def _status_class(status: str) -> str:
    return "ok" if status == "ok" else "warn" if status == "terminated" else "bad"


def _dl(rows: list[tuple[str, Any]]) -> str:
    body = "".join(f"<tr><th>{escape(k)}</th><td>{v}</td></tr>" for k, v in rows)
    return f"<table>{body}</table>"


def _run_section(run: dict | None) -> str:
    if run is None:
        return "<p>No run.json in this folder: how the run went is not recorded.</p>"
    status = str(run.get("status", "?"))
    backend = run.get("backend") or {}
    how = escape(str(backend.get("backend", "interpreted")))
    if backend.get("cache"):
        how += f" (machine code {escape(str(backend['cache']))}"
        how += f" in {backend['prepare_s']:.2f} s)" if "prepare_s" in backend else ")"
    rows = [("status", f'<span class="status {_status_class(status)}">{escape(status)}</span>'),
            ("diagram", escape(str(run.get("diagram", "")))), ("backend", how)]
    for key, fmt in (("t_end", "{:g} s"), ("steps", "{}"), ("wall_time_s", "{:.3g} s"),
                     ("rows", "{}")):
        if run.get(key) is not None:
            rows.append((key.replace("_s", "").replace("_", " "), escape(fmt.format(run[key]))))
    if run.get("events"):
        rows.append(("events", escape(", ".join(f"{e.get('kind')} at {e.get('t'):g} s"
                                                for e in run["events"][:20]))))
    out = [_dl(rows), _happened(run, status)]
    if run.get("versions"):
        out.append("<details><summary>versions</summary>" + _dl(
            [(k, escape(str(v))) for k, v in run["versions"].items()]) + "</details>")
    return "".join(out)


def _happened(run: dict, status: str) -> str:
    """The box saying what happened to a run that did not end ``ok``."""
    if status == "ok":
        return ""
    term = run.get("terminated")
    lines = []
    if term:
        lines.append(f"Ended at t = {term.get('t'):g} s at the request of block "
                     f"{term.get('block')!r}" + (f": {term['message']}" if term.get("message")
                                                  else ""))
    if run.get("message"):
        lines.append(str(run["message"]))
    for key, what in (("signal", "signal"), ("exit_code", "exit code"),
                      ("fmu_blocks", "FMU blocks"), ("metrics_up_to_t", "metrics cover t <=")):
        v = run.get(key)
        if v not in (None, [], ""):
            lines.append(f"{what}: {', '.join(map(str, v)) if isinstance(v, list) else v}")
    stack = run.get("fault_traceback")
    body = "".join(f"<div>{escape(str(x))}</div>" for x in lines)
    if stack:
        text = "\n".join(stack) if isinstance(stack, list) else str(stack)
        body += f"<details open><summary>Python stack at the fault</summary><pre>" \
                f"{escape(text)}</pre></details>"
    kind = "terminated" if status == "terminated" else ""
    return f'<div class="happened {kind}"><b>What happened: {escape(status)}</b>{body}</div>'


def _metrics_section(rf: RunFolder) -> str:
    if not rf.metrics:
        return "<p>No metrics.</p>"
    specs = (rf.tree or {}).get("metrics") or {}
    rows = []
    for name, v in rf.metrics.items():
        spec = specs.get(name) if isinstance(specs, dict) else None
        what = ""
        if isinstance(spec, dict):
            what = f"{spec.get('kind', '')} of {spec.get('signal', '')}"
            if spec.get("reference"):
                what += f" - {spec['reference']}"
            if spec.get("window"):
                what += f" over {spec['window']}"
        rows.append(f"<tr><td>{escape(name)}</td><td class='num'>{escape(format_value(v))}"
                    f"</td><td>{escape(what)}</td></tr>")
    out = "<table><tr><th>metric</th><th>value</th><th>of</th></tr>" + "".join(rows) + \
        "</table>"
    tables = (rf.tree or {}).get("tables")
    if tables:
        from fmuloop.runner.results.metrics import format_tables
        try:
            out += f"<pre class='block'>{escape(format_tables(tables, rf.metrics))}</pre>"
        except (KeyError, TypeError, ValueError, AttributeError):
            pass
    return out


def _diagram_section(rf: RunFolder) -> str:
    if rf.tree is None:
        return "<p>No readable diagram.resolved.yaml: no picture.</p>"
    from fmuloop.runner.app.diagram_picture import tree_structure
    from fmuloop.runner.results.drawing import diagram_svg
    from fmuloop.runner.results.routing import layout_diagram
    blocks, wires = tree_structure(rf.tree)
    if not blocks:
        return "<p>The diagram has no blocks.</p>"
    svg = diagram_svg(layout_diagram(blocks, wires))
    return ("<p class='sub'>Click a block (or a wire) to show its logged signals below; "
            "blocks with logged signals are shaded.</p>"
            f"<div class='diagram'>{svg}</div>")


def _files_section(rf: RunFolder) -> str:
    names = ["signals.csv", "signals.npz", "signals.mat", "metrics.json", "run.json",
             "diagram.resolved.yaml"]
    links = [f"<a href='{n}'>{n}</a>" for n in names if (rf.path / n).is_file()]
    out = "<p>Full data: " + ", ".join(links) + " (beside this page).</p>"
    for png in rf.plots:
        if png.stat().st_size <= MAX_EMBEDDED_PNG:
            src = "data:image/png;base64," + base64.b64encode(png.read_bytes()).decode()
        else:
            src = png.name
        out += f"<figure><img src='{src}' alt='{escape(png.name)}' style='max-width:100%'>" \
               f"<figcaption>{escape(png.name)}</figcaption></figure>"
    return out


def run_page(rf: RunFolder, title: str, back: str | None = None) -> str:
    """The HTML text of ``rf``'s report; ``back`` links a sweep's page."""
    from plotly.offline import get_plotlyjs

    status = str((rf.run or {}).get("status", "no run.json"))
    if rf.signals is not None and rf.signals.columns:
        data, meta = _groups_json(rf)
        n = len(rf.signals.t)
        note = f"{len(meta)} logged ports, {n} samples each"
        if n > POINTS:
            note += f"; traces drawn as the min and max of buckets ({POINTS} points at most)"
    else:
        data, meta, note = '{"groups":[],"blocks":[]}', [], "nothing logged"
    plots = "".join(f"<div class='plot' id='plot-{i}' data-index='{i}' "
                    f"data-key='{escape(m['key'])}' data-block='{escape(m['block'])}'></div>"
                    for i, m in enumerate(meta))
    nav = f"<p><a href='{escape(back)}'>&larr; the sweep</a></p>" if back else ""
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>fmuloop report: {escape(title)}</title>
<style>{(ASSETS / "report.css").read_text()}</style>
<script>{get_plotlyjs()}</script>
</head><body>
{nav}<h1>{escape(title)} <span class="status {_status_class(status)}">{escape(status)}</span></h1>
<div class="sub">fmuloop report of {escape(str(rf.path))}</div>
<h2 id="run">Run</h2>{_run_section(rf.run)}
<h2 id="diagram">Diagram</h2>{_diagram_section(rf)}
<h2 id="metrics">Metrics</h2>{_metrics_section(rf)}
<h2 id="signals">Signals</h2>
<div class="sub">{escape(note)}. Zoom: drag; pan: shift-drag; double-click: reset.</div>
<div id="selection"><span id="selection-text"></span><button id="show-all">show all</button></div>
<div class="plots">{plots}</div>
<h2 id="files">Files</h2>{_files_section(rf)}
<script type="application/json" id="fmuloop-data">{data}</script>
<script>{(ASSETS / "report.js").read_text()}</script>
</body></html>
"""
