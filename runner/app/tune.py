"""``fmuloop tune``: choose diagram parameters by optimisation over runs of the diagram.

The optimisers of ``scipy.optimize`` search the unit cube (each parameter mapped to [0, 1] of
its bounds, log-scaled where asked). Every point they ask for becomes one run of the diagram
with the parameters' ``--set`` values, executed by the sweep's worker (``run_variant``) on the
sweep's local process pool or Dask cluster: ``differential_evolution`` evaluates a whole
population per call (``workers=`` map), Nelder-Mead its first simplex at once, then one point
at a time. A run that fails or diverges costs the objective's ``penalty`` and is logged; so
does one that crashes (an FMU's SIGSEGV, ``exit()``, the worker killed) or exceeds its
``timeout`` (``--timeout``, ``simulation.wall_timeout``): evaluations with an FMU or a
timeout are supervised runs (supervise.py), and a worker that dies is replaced (LocalPool).

Scenarios (tune_scenarios.py): with ``scenarios:`` a point is one run per scenario, all of a
batch's runs in parallel; each run's J_s and their combination are tune_objective.py's
(``score``), a failed scenario scoring the penalty; the evaluation's status is that of its
worst run, so one whose scenario crashed or timed out has not finished and runs again whole.

Resuming: every evaluation goes to ``history.csv`` as it completes. Rerunning the same tune
into the same folder replays the (deterministic) optimisers; points already in the history
are not run again (but those that crashed or timed out, which had not finished: tune_output's
``UNFINISHED``), so the tune continues where it stopped. The budget counts distinct points
visited, replayed ones included, so a replay stops where the original would have.
"""
from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from fmuloop.errors import FmuloopError
from fmuloop.runner.frontend.loader import override_text
from fmuloop.runner.app.sweep import warm_compiled
from fmuloop.runner.app.sweep_workers import open_pool
from fmuloop.runner.app.tune_file import Tune, parse_cell
from fmuloop.runner.app.tune_objective import ONLY
from fmuloop.runner.app.tune_output import SEVERITY, History, Record, Run
from fmuloop.runner.app.tune_scenarios import ScenarioRun
from fmuloop.runner.results.atomic import write_json_atomic

#: evaluations never record anything but metrics (no signals kept, no plots)
EVAL_OVERRIDES = ["log=[]"]


class _Exhausted(Exception):
    """The stage's budget is spent."""


class TuneInterrupted(FmuloopError):
    """Ctrl-C: the finished evaluations are in history.csv."""


def metric_cells(cells, metrics: dict | None) -> dict[str, float | None]:
    """The values of the metric ``cells`` (``name`` or ``name[i]``) in a run's ``metrics``."""
    out = {}
    for c in cells:
        name, i = parse_cell(c)
        v = None if not metrics else metrics.get(name)
        if isinstance(v, list):
            v = v[i] if i is not None and i < len(v) else None
        out[c] = None if v is None else float(v)
    return out


def score(tune: Tune, rec: Record) -> None:
    """Each run's J_s (``penalty`` for a failed one; an ok run whose cells are not all finite
    becomes failed), the evaluation's status (its worst run's), message and objective."""
    obj = tune.objective
    for run in rec.runs.values():
        run.objective = obj.penalty
    for s, run in rec.runs.items():
        if run.status != "ok":
            continue
        j = obj.value(s, run.cells)
        if j is None:
            bad = [c for c in obj.terms[s] if run.cells.get(c) is None
                   or not math.isfinite(run.cells[c])]
            run.status = "failed"
            run.message = f"metric cell(s) {', '.join(bad)} n/a" if bad else \
                "the objective of its metric cells is not finite"
        else:
            run.objective = j
    rec.objective = obj.combined({s: r.objective for s, r in rec.runs.items()})
    worst = [st for st in SEVERITY if any(r.status == st for r in rec.runs.values())]
    rec.status = worst[0] if worst else "ok"
    if tune.scenarios is None:
        rec.message = rec.runs[ONLY].message
    elif any(r.message for r in rec.runs.values()):      # the worst runs first
        rank = {st: i for i, st in enumerate(SEVERITY)}
        order = sorted(rec.runs.items(), key=lambda sr: rank.get(sr[1].status, len(rank)))
        rec.message = "; ".join(f"{r.status}: in scenario {s!r}: {_without_status(r)}"
                                for s, r in order if r.message)


def _without_status(run: Run) -> str:
    """A run's message without its leading ``status:`` (a crash's and a timeout's have one)."""
    text = run.message.strip()
    return text[len(run.status) + 1:].strip() if text.startswith(run.status + ":") else text


@dataclass
class Evaluator:
    """Runs batches of points through the sweep's pools, with the history as a cache: each
    point is one run per scenario (``runs``; one run without scenarios), all in parallel."""
    tune: Tune
    runs: list[ScenarioRun]
    overrides: list[str]
    history: History
    pool: Any = None
    report: Callable[[Record, "Evaluator"], None] | None = None
    cache: dict[tuple, Record] = field(default_factory=dict)
    visited: list[Record] = field(default_factory=list)
    seen: set = field(default_factory=set)
    stage: int = 0
    method: str = ""
    stage_left: int = 0
    timeout: float | None = None

    def key(self, values: dict) -> tuple:
        return tuple(override_text(q, values[p.name]) for p in self.tune.params for q in p.paths)

    def values(self, unit) -> dict[str, Any]:
        return {p.name: p.value(u) for p, u in zip(self.tune.params, unit)}

    def restore(self, records: list[Record]) -> None:
        for r in records:
            self.cache[self.key(r.values)] = r

    @property
    def best(self) -> Record | None:
        return min(self.visited, key=lambda r: r.objective, default=None)

    def batch(self, units) -> list[float]:
        """The objective at each point (rows of unit-cube coordinates); raises _Exhausted
        after running what the budget allows."""
        pts = [self.values(u) for u in units]
        keys = [self.key(v) for v in pts]
        todo: dict[tuple, tuple[int, dict]] = {}
        exhausted = False
        for k, v in zip(keys, pts):
            if k in self.seen:
                continue
            if self.stage_left <= 0:
                exhausted = True
                break
            self.seen.add(k)
            self.stage_left -= 1
            number = len(self.visited) + len(todo) + 1
            if k in self.cache:
                rec = self.cache[k]
                rec.number, rec.stage = number, self.stage
                score(self.tune, rec)
                self.visited.append(rec)
            else:
                todo[k] = (number, v)
        if todo:
            self._run(todo)
        if exhausted:
            raise _Exhausted
        return [self.cache[k].objective for k in keys]

    def _run(self, todo: dict[tuple, tuple[int, dict]]) -> None:
        """Run every scenario of every point in ``todo`` on the pool; an evaluation is scored,
        cached, written to the history and reported once all its runs are in (one that was
        interrupted or cancelled is not: it has not finished)."""
        order = list(todo)
        tasks, of = [], []
        for k in order:
            sets = [override_text(q, todo[k][1][p.name]) for p in self.tune.params
                    for q in p.paths]
            for run in self.runs:
                of.append((k, run.name))
                tasks.append((len(tasks), (run.diagram, self.overrides + run.overrides + sets
                                           + EVAL_OVERRIDES, None, False, self.timeout)))
        parts: dict[tuple, dict[str, Run | None]] = {k: {} for k in order}
        pending = []

        def done(i: int, r: dict) -> None:
            k, name = of[i]
            cells = self.tune.objective.terms[name]
            parts[k][name] = None if r["status"] in ("interrupted", "cancelled") else \
                Run(r["status"], r["message"] or "", metric_cells(cells, r["metrics"]), r["wall"])
            if len(parts[k]) < len(self.runs) or None in parts[k].values():
                return
            number, values = todo[k]
            runs = {run.name: parts[k][run.name] for run in self.runs}
            rec = Record(values, runs, "ok", "", sum(x.wall for x in runs.values()), number,
                         self.stage)
            score(self.tune, rec)
            self.cache[k] = rec
            pending.append(rec)
            self.history.append(rec, self.method)
            if self.report is not None:
                self.report(rec, self)

        interrupted = self.pool.run(tasks, done)
        self.visited += sorted(pending, key=lambda r: r.number)
        if interrupted:
            raise TuneInterrupted(f"tune interrupted; {len(self.visited)} evaluation(s) are "
                                  f"in {self.history.path} (rerun the same command to resume)")


# --------------------------------------------------------------------------- optimisers
def _start_unit(tune: Tune, base_data: dict, best: Record | None) -> np.ndarray:
    """A local stage's first point: the best so far, else each parameter's start:, else its
    current diagram value (if a number inside the bounds), else the middle."""
    if best is not None:
        return np.array([p.unit(best.values[p.name]) for p in tune.params])
    out = []
    for p in tune.params:
        v = p.start if p.start is not None else current_value(base_data, p.paths[0])
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and p.lo <= v <= p.hi
        out.append(p.unit(v) if ok else 0.5)
    return np.array(out)


def current_value(data: Any, path: str) -> Any:
    node = data
    for part in path.split("."):
        try:
            node = node[int(part)] if isinstance(node, list) else node[part]
        except (KeyError, IndexError, ValueError, TypeError):
            return None
    return node


def _run_stage(ev: Evaluator, st, base_data: dict) -> None:
    from scipy import optimize

    d = len(ev.tune.params)
    opts = dict(st.options)
    bounds = [(0.0, 1.0)] * d
    if st.method == "differential_evolution":
        seed = opts.pop("seed", 0)
        opts.setdefault("polish", False)
        starts = [p.start for p in ev.tune.params]
        x0 = None if None in starts else np.array([p.unit(s) for p, s in
                                                   zip(ev.tune.params, starts)])
        optimize.differential_evolution(lambda x: ev.batch([x])[0], bounds, rng=seed,
                                        maxiter=10 ** 6, updating="deferred", x0=x0,
                                        workers=lambda f, xs: ev.batch(list(xs)), **opts)
        return
    x0 = _start_unit(ev.tune, base_data, ev.best)
    if st.method == "nelder_mead":
        step = float(opts.pop("step", 0.1))
        simplex = [x0]
        for i in range(d):
            v = x0.copy()
            v[i] = v[i] + step if v[i] + step <= 1.0 else v[i] - step
            simplex.append(v)
        ev.batch(simplex)                                  # the first simplex in parallel
        optimize.minimize(lambda x: ev.batch([x])[0], x0, method="Nelder-Mead", bounds=bounds,
                          options={"initial_simplex": np.array(simplex), "maxfev": 10 ** 6,
                                   **opts})
    else:
        optimize.minimize(lambda x: ev.batch([x])[0], x0, method="Powell", bounds=bounds,
                          options={"maxfev": 10 ** 6, **opts})


#: parts of a diagram that do not change an evaluation's metrics (evaluations empty ``log``
#: and make no plots), left out of the fingerprint so editing them keeps the history valid
NOT_EVALUATED = ("log", "plots", "tables", "description")


def _evaluated(data: dict) -> dict:
    """A resolved diagram without ``NOT_EVALUATED`` and the backend (whose runs agree to
    1e-10)."""
    data = {k: v for k, v in data.items() if k not in NOT_EVALUATED}
    if isinstance(data.get("simulation"), dict) and "backend" in data["simulation"]:
        data["simulation"] = {k: v for k, v in data["simulation"].items() if k != "backend"}
    return data


def fingerprint(tune: Tune, base_data: dict, runs: list[ScenarioRun] | None = None) -> str:
    """What the history depends on: the resolved base diagram (``_evaluated``), the
    parameters' paths and, with scenarios, each scenario's name and resolved diagram."""
    doc = {"diagram": _evaluated(base_data),
           "params": [[p.name, p.paths, p.integer] for p in tune.params]}
    if tune.scenarios is not None and runs is not None:
        doc["scenarios"] = [[r.name, _evaluated(r.data)] for r in runs]
    text = yaml.safe_dump(doc, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def run_tune(tune: Tune, diagram: str, overrides: list[str], base_data: dict, out: Path, *,
             runs: list[ScenarioRun] | None = None, workers: int | None = None,
             scheduler: str | None = None, fresh: bool = False, report: Callable | None = None,
             timeout: float | None = None, retries: int = 1) -> tuple[Evaluator, int, bool]:
    """Run the stages into ``out`` (resuming from its history unless ``fresh``); return the
    evaluator (``visited``, ``best``), how many evaluations came from the history, and
    whether the tune was interrupted. ``runs`` are what each evaluation runs (check_tune's;
    default: one run of ``diagram``). ``timeout`` limits each run's wall time; a run whose
    worker died runs again at most ``retries`` times."""
    import json

    from fmuloop.errors import OutputError

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"cannot create {out}: {err}") from err
    runs = runs or [ScenarioRun(ONLY, diagram, [], base_data, {})]
    fp = fingerprint(tune, base_data, runs)
    info = out / "tune.json"
    if not fresh and info.exists():
        try:
            old = json.loads(info.read_text()).get("fingerprint")
        except (OSError, ValueError):
            old = None
        if old != fp:
            raise FmuloopError(f"{out} holds the history of another tune (a different diagram, "
                               "--set or parameter paths); use another --out, or --fresh to "
                               "start over")
    if scheduler is not None:                      # Dask workers: paths from anywhere
        runs = [replace(r, diagram=os.path.abspath(r.diagram)) for r in runs]
    hist = History(out / "history.csv", tune)
    ev = Evaluator(tune, runs, overrides, hist, None, report, timeout=timeout)
    previous = [] if fresh else hist.read()
    ev.restore(previous)
    hist.start(fresh)
    write_json_atomic(info, {"fingerprint": fp, "diagram": diagram, "tune": tune.file,
                             "overrides": overrides, "status": "running"})
    interrupted = False
    if scheduler is None:        # the compiled loop built once, before the workers fork
        warm_compiled(runs[0].diagram, overrides + runs[0].overrides + EVAL_OVERRIDES)
    with open_pool(workers, scheduler, retries=retries) as pool:
        ev.pool = pool
        try:
            for j, (st, budget) in enumerate(zip(tune.stages, tune.budgets())):
                ev.stage, ev.method, ev.stage_left = j, st.method, budget
                try:
                    _run_stage(ev, st, base_data)
                except _Exhausted:
                    pass
        except TuneInterrupted:
            interrupted = True
    ids = {id(r) for r in previous}
    restored = sum(1 for r in ev.visited if id(r) in ids)
    return ev, restored, interrupted
