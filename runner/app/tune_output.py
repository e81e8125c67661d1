"""What ``fmuloop tune`` writes: ``history.csv`` (one row per evaluation, appended as each one
completes, read back to resume), ``best.yaml`` (a diagram that ``extends:`` the tuned one),
``tune.json`` and ``convergence.png``."""
from __future__ import annotations

import csv
import io
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from fmuloop.errors import FmuloopError, OutputError
from fmuloop.runner.app.tune_file import Tune
from fmuloop.runner.app.tune_objective import ONLY
from fmuloop.runner.results.atomic import write_text_atomic


@dataclass
class Run:
    """One scenario's run within an evaluation (the only run of a tune without scenarios)."""
    status: str                       # ok | failed | crashed | timeout | error
    message: str
    cells: dict[str, float | None]    # metric cell -> value (None: not available)
    wall: float = 0.0
    objective: float = float("nan")   # J_s (the penalty if it failed)


@dataclass
class Record:
    """One evaluation: parameter values, each scenario's run, the combined objective."""
    values: dict[str, Any]
    runs: dict[str, Run]              # scenario name ("" without scenarios) -> its run
    status: str                       # ok, or the status of the worst run (UNFINISHED first)
    message: str
    wall: float
    number: int = 0                   # evaluation number in the tune's visiting order
    stage: int = 0
    objective: float = float("nan")

    @property
    def cells(self) -> dict[str, float | None]:
        """The metric cells by their history column: ``cell`` without scenarios, else
        ``scenario: cell``."""
        if list(self.runs) == [ONLY]:
            return dict(self.runs[ONLY].cells)
        return {f"{s}: {c}": v for s, r in self.runs.items() for c, v in r.cells.items()}


#: statuses of evaluations that did not finish (a crash, a hang): a resumed tune runs them again
UNFINISHED = ("crashed", "timeout")
#: the order in which a run's status makes its evaluation's (the first that occurs)
SEVERITY = UNFINISHED + ("error", "failed")


def _cell(line: str, col: int) -> str:
    """Cell ``col`` of one CSV line ("" if it has fewer)."""
    cells = next(csv.reader([line]), [])
    return cells[col] if len(cells) > col else ""


def _scenario_columns(tune: Tune) -> list[tuple[str, str, str | None]]:
    """``(column, scenario, cell)`` of the per-scenario part of history.csv (cell None: the
    scenario's objective; "status": its status)."""
    terms = tune.objective.terms
    if tune.scenarios is None:
        return [(c, ONLY, c) for c in terms[ONLY]]
    out = []
    for s in tune.scenarios.names:
        out += [(f"{s}: objective", s, None), (f"{s}: status", s, "status")]
        out += [(f"{s}: {c}", s, c) for c in terms[s]]
    return out


def history_header(tune: Tune) -> list[str]:
    return (["eval", "stage", "method"] + [p.name for p in tune.params]
            + ["objective", "status"] + [c for c, _, _ in _scenario_columns(tune)]
            + ["wall_s", "message"])


def _float(text: str) -> float | None:
    return float(text) if text != "" else None


class History:
    """``history.csv``: a header, then one line per evaluation written (with one ``write`` of
    the whole line, flushed) as soon as it completes, so an interrupted tune keeps every
    finished evaluation. With scenarios, each scenario's objective, status and metric cells
    have columns of their own (``scenario: cell``)."""

    def __init__(self, path: Path, tune: Tune):
        self.path, self.tune = path, tune
        self.header = history_header(tune)
        self.columns = _scenario_columns(tune)

    def read(self) -> list[Record]:
        """The finished evaluations of an earlier run of this tune (a truncated last line is
        ignored, and so are the ``UNFINISHED`` ones: they run again, as in a resumed sweep);
        an error if the file has other columns."""
        if not self.path.exists():
            return []
        with open(self.path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
        if not rows:
            return []
        if rows[0] != self.header:
            raise FmuloopError(f"{self.path} has the columns {', '.join(rows[0])}, not those "
                               f"of this tune ({', '.join(self.header)}); use another --out "
                               "or --fresh")
        out = []
        types = {p.name: (int if p.integer else float) for p in self.tune.params}
        for r in rows[1:]:
            if len(r) != len(self.header):
                continue                  # a line cut short by a kill
            row = dict(zip(self.header, r))
            try:
                values = {k: types[k](row[k]) for k in types}
                wall = float(row["wall_s"])
                runs = self._runs(row, wall)
            except ValueError:
                continue
            if row["status"] not in UNFINISHED:
                out.append(Record(values, runs, row["status"], row["message"], wall))
        return out

    def _runs(self, row: dict, wall: float) -> dict[str, Run]:
        if self.tune.scenarios is None:
            return {ONLY: Run(row["status"], row["message"],
                              {c: _float(row[col]) for col, _, c in self.columns}, wall)}
        runs = {s: Run(row[f"{s}: status"], "", {}) for s in self.tune.scenarios.names}
        for col, s, c in self.columns:
            if c not in (None, "status"):
                runs[s].cells[c] = _float(row[col])
        return runs

    def start(self, fresh: bool) -> None:
        """Create the file with its header (``fresh``: replace an existing one); drop a last
        line that a kill cut short, so the next row starts on a line of its own, and the
        lines of ``UNFINISHED`` evaluations, which run again."""
        try:
            if fresh or not self.path.exists() or self.path.stat().st_size == 0:
                buf = io.StringIO()
                csv.writer(buf, lineterminator="\n").writerow(self.header)
                write_text_atomic(self.path, buf.getvalue())
                return
            text = self.path.read_text(encoding="utf-8")
            lines = text[:text.rfind("\n") + 1].splitlines(keepends=True)
            col = self.header.index("status")
            kept = lines[:1] + [ln for ln in lines[1:] if _cell(ln, col) not in UNFINISHED]
            if len(kept) != len(lines) or not text.endswith("\n"):
                write_text_atomic(self.path, "".join(kept))
        except OSError as err:
            raise OutputError(f"cannot write {self.path}: {err}") from err

    def append(self, rec: Record, method: str) -> None:
        cells = []
        for _, s, c in self.columns:
            run = rec.runs[s]
            v = run.objective if c is None else run.status if c == "status" else run.cells.get(c)
            cells.append(v if isinstance(v, str) else "" if v is None else repr(v))
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(
            [rec.number, rec.stage, method] + [repr(rec.values[p.name]) for p in self.tune.params]
            + [repr(rec.objective), rec.status] + cells
            + [f"{rec.wall:.3f}", (rec.message or "").strip().replace("\n", " | ")])
        data = buf.getvalue().encode("utf-8")
        try:
            fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
            try:
                os.write(fd, data)
            finally:
                os.close(fd)
        except OSError as err:
            raise OutputError(f"cannot append to {self.path}: {err}") from err


# --------------------------------------------------------------------------- best.yaml
def _section_keys(paths: list[str]) -> list[tuple]:
    """The parts of the diagram a set of --set paths touches, as best.yaml must restate them:
    a whole block (extends replaces blocks whole), a simulation or metrics key, or a whole
    top-level entry."""
    out = []
    for p in paths:
        parts = p.split(".")
        key = tuple(parts[:2]) if parts[0] in ("blocks", "simulation", "metrics") and \
            len(parts) > 1 else (parts[0],)
        if key not in out:
            out.append(key)
    return out


def best_diagram_text(tune: Tune, diagram: str, data: dict, base_dir: Path, paths: list[str],
                      out: Path, header: list[str]) -> str:
    """best.yaml: ``extends:`` the tuned diagram (relative to ``out``) and restates, from the
    resolved ``data`` of the best evaluation, every part that a --set of the base or a tuned
    parameter touched. Relative ``path:`` entries of copied blocks (FMUs) are rewritten
    relative to ``out``."""
    doc: dict = {"extends": os.path.relpath(Path(diagram).resolve(), out.resolve())}
    for key in _section_keys(paths):
        node: Any = data
        for k in key:
            node = node[k]
        if key[0] == "blocks" and isinstance(node, dict) and isinstance(node.get("path"), str) \
                and not os.path.isabs(node["path"]):
            node = dict(node, path=os.path.relpath(base_dir / node["path"], out.resolve()))
        if len(key) == 1:
            doc[key[0]] = node
        else:
            doc.setdefault(key[0], {})[key[1]] = node
    body = yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=100)
    return "".join(f"# {h}\n" for h in header) + body


# --------------------------------------------------------------------------- plot
def convergence_plot(records: list[Record], penalty: float, path: Path,
                     methods: list[str] = ()) -> Path:
    """Objective per evaluation (failures at the penalty, crossed) and the best so far."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fmuloop.runner.results.plots import save_figure_atomic

    fig, ax = plt.subplots(figsize=(7, 4))
    try:
        recs = sorted(records, key=lambda r: r.number)
        stages = sorted({r.stage for r in recs})
        for s in stages:
            ok = [r for r in recs if r.stage == s and r.status == "ok"]
            name = f" ({methods[s]})" if s < len(methods) else ""
            ax.plot([r.number for r in ok], [r.objective for r in ok], ".", alpha=0.6,
                    label=f"stage {s}{name}")
        bad = [r for r in recs if r.status != "ok"]
        if bad:
            ax.plot([r.number for r in bad], [penalty] * len(bad), "rx", label="failed "
                    "(penalty)")
        best, xs, ys = float("inf"), [], []
        for r in recs:
            best = min(best, r.objective)
            xs.append(r.number)
            ys.append(best)
        ax.step(xs, ys, "k-", where="post", label="best so far")
        if all(r.objective > 0 for r in recs):
            ax.set_yscale("log")
        ax.set_xlabel("evaluation")
        ax.set_ylabel("objective")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        return save_figure_atomic(fig, path)
    finally:
        plt.close(fig)


# --------------------------------------------------------------------------- the end
def finish(tune: Tune, diagram: str, base, overrides: list[str], out: Path, visited, best,
           fingerprint: str, interrupted: bool) -> tuple[list[Path], str]:
    """Write best.yaml, convergence.png and tune.json; return the files and the summary text."""
    from fmuloop.runner.app.api import load_diagram
    from fmuloop.runner.frontend.loader import override_text
    from fmuloop.runner.results.atomic import write_json_atomic

    files = []
    ok = [r for r in visited if r.status == "ok"]
    lines = [f"tune of {diagram} by {tune.file}: {len(visited)} evaluation(s), "
             f"{len(visited) - len(ok)} failed" + (" (interrupted)" if interrupted else "")]
    if best is not None:
        sets = [override_text(q, best.values[p.name]) for p in tune.params for q in p.paths]
        d = load_diagram(diagram, overrides + sets)
        paths = [o.partition("=")[0].strip() for o in overrides] + \
            [q for p in tune.params for q in p.paths]
        header = [f"best of `fmuloop tune {diagram} {tune.file}`: objective "
                  f"{best.objective:.6g} ({how(tune)}) at evaluation {best.number} of "
                  f"{len(visited)}",
                  "   " + ", ".join(f"{k} = {v!r}" for k, v in best.values.items())]
        text = best_diagram_text(tune, diagram, d.data, base.base_dir, paths, out, header)
        files.append(write_text_atomic(out / "best.yaml", text))
        lines += best_lines(tune, best)
    if visited:
        files.append(convergence_plot(visited, tune.penalty, out / "convergence.png",
                                      [st.method for st in tune.stages]))
    files.append(write_json_atomic(out / "tune.json", {
        "fingerprint": fingerprint, "diagram": diagram, "tune": tune.file,
        "overrides": overrides, "status": "interrupted" if interrupted else "done",
        "evaluations": len(visited), "failed": len(visited) - len(ok),
        "best": None if best is None else {
            "objective": best.objective, "values": best.values, "cells": best.cells,
            "evaluation": best.number, **({} if tune.scenarios is None else {"scenarios": {
                s: {"objective": r.objective, "status": r.status, "cells": r.cells}
                for s, r in best.runs.items()}})}}))
    return files, "\n".join(lines)


def how(tune: Tune) -> str:
    """How the objective is made: ``distance``, or ``worst of 4 scenario(s), distance``."""
    obj = tune.objective
    if tune.scenarios is None:
        return obj.kind
    n = len(tune.scenarios.items)
    weighted = " weighted" if obj.weights else ""
    return f"{obj.combine}{weighted} of {n} scenario(s), {obj.kind}"


def best_lines(tune: Tune, best: Record) -> list[str]:
    """The summary of the best evaluation: its parameters and each scenario's cells."""
    obj = tune.objective
    lines = [f"best objective {best.objective:.6g} at evaluation {best.number} "
             f"(stage {best.stage}, {best.status}; {how(tune)})"]
    w = max(len(p.name) for p in tune.params)
    for p in tune.params:
        lines.append(f"  {p.name:<{w}} = {best.values[p.name]!r}   "
                     f"[{p.lo:g}, {p.hi:g}]{' log' if p.log else ''}")
    cw = max(len(c) for c in obj.cells())
    indent = "  " if tune.scenarios is None else "    "
    for s, run in best.runs.items():
        if tune.scenarios is not None:
            weight = f", weight {obj.weight(s):g}" if obj.weights else ""
            lines.append(f"  scenario {s!r}: objective {run.objective:.6g} ({run.status}"
                         f"{weight})")
        for c, t in obj.terms[s].items():
            v = run.cells.get(c)
            what = "minimised" if obj.kind == "metric" else f"{obj.what} {t:g}"
            lines.append(f"{indent}{c:<{cw}} = {'n/a' if v is None else f'{v:.6g}'}   "
                         f"({what})")
    return lines
