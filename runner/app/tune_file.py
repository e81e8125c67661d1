"""Tune files: which diagram values ``fmuloop tune`` varies, what it minimises, and how.

::

    parameters:                         # name -> what to vary
      k1:
        set: [blocks.filter.params.k.0, blocks.ctrl.params.k.0]   # --set paths, one value
        bounds: [5, 300]
        log: true                       # optional: search log(value) (bounds > 0)
        integer: false                  # optional: round to a whole number
        start: 60                       # optional: the local optimisers' first point
    scenarios: table.yaml               # optional: run every evaluation in each variant of
                                        # a sweep file (or inline variants; tune_scenarios.py)
    objective:                          # one of distance / weighted_sum / metric, plus penalty
      distance: {"rms_tracking[0]": 0.2278, "rms_tracking[1]": 0.3024}
      penalty: 1000                     # value of a failed or diverging evaluation
      # combine: worst                  # with scenarios: sum (default) or worst; weights:
    optimizer:                          # one stage or a list; later stages start from the best
      - {method: differential_evolution, budget: 60, options: {popsize: 5, seed: 1}}
      - {method: nelder_mead, budget: 30}
    budget: 90                          # evaluations in all (default: the stages' sum)

``load_tune`` checks the structure (errors at the file's lines; the objective's keys are
tune_objective.py's); ``check_tune`` checks it against the diagram (every scenario built, every
path set at both bounds, every metric cell) before anything runs.
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fmuloop.errors import DiagramError, FmuloopError
from fmuloop.runner.frontend.loader import (LineMap, is_set_path, override_text,
                                            read_mapping_file)
from fmuloop.runner.frontend.parameters import NAME
from fmuloop.runner.results.metrics import parse_cell
from fmuloop.runner.app.sweep_file import unknown_key
from fmuloop.runner.app.tune_objective import ONLY, Objective, number, read_objective
from fmuloop.runner.app.tune_scenarios import (ScenarioRun, Scenarios, check_scenarios,
                                               read_scenarios)

TUNE_KEYS = ("parameters", "scenarios", "objective", "optimizer", "budget")
PARAM_KEYS = ("set", "bounds", "log", "integer", "start")
#: method -> the options a tune file may pass to it (scipy's names; see its docs)
METHODS = {
    "differential_evolution": ("popsize", "seed", "strategy", "mutation", "recombination",
                               "tol", "atol", "init", "polish"),
    "nelder_mead": ("step", "xatol", "fatol", "adaptive"),
    "powell": ("xtol", "ftol"),
}


@dataclass
class Param:
    name: str
    paths: list[str]
    lo: float
    hi: float
    log: bool = False
    integer: bool = False
    start: float | None = None
    line: int | None = None

    def value(self, unit: float) -> float | int:
        """The parameter value at ``unit`` in [0, 1] of the (log) search interval."""
        u = min(1.0, max(0.0, float(unit)))
        if self.log:
            v = math.exp(math.log(self.lo) + u * (math.log(self.hi) - math.log(self.lo)))
        else:
            v = self.lo + u * (self.hi - self.lo)
        if self.integer:
            return int(min(self.hi, max(self.lo, round(v))))
        return min(self.hi, max(self.lo, v))

    def unit(self, value: float) -> float:
        """The inverse of ``value``."""
        if self.log:
            return (math.log(value) - math.log(self.lo)) / (math.log(self.hi) - math.log(self.lo))
        return (value - self.lo) / (self.hi - self.lo)


@dataclass
class Stage:
    method: str
    budget: int | None
    options: dict
    line: int | None


@dataclass
class Tune:
    file: str
    params: list[Param]
    objective: Objective
    stages: list[Stage]
    budget: int
    lines: LineMap = field(repr=False)
    scenarios: Scenarios | None = None      # None: each evaluation is one run of the diagram

    @property
    def penalty(self) -> float:
        return self.objective.penalty

    def budgets(self) -> list[int]:
        """Each stage's budget: given ones first, the rest of the total shared equally."""
        fixed = sum(s.budget for s in self.stages if s.budget is not None)
        free = [s for s in self.stages if s.budget is None]
        left = max(0, self.budget - fixed)
        out = []
        for s in self.stages:
            if s.budget is not None:
                out.append(s.budget)
            else:
                share = left // len(free)
                out.append(share + (1 if len(out) < left % len(free) else 0))
        return out


def _param(name: Any, spec: Any, lm: LineMap) -> Param:
    path = ("parameters", name)
    if not isinstance(name, str) or not NAME.fullmatch(name):
        raise lm.error(path, f"parameter name {name!r} must be an identifier (letters, digits, _)")
    if not isinstance(spec, dict):
        raise lm.error(path, f"parameter {name}: expects a mapping with set: and bounds:")
    for k in spec:
        if k not in PARAM_KEYS:
            raise unknown_key(lm, path + (k,), k, PARAM_KEYS, "a parameter")
    for k in ("set", "bounds"):
        if k not in spec:
            raise lm.error(path, f"parameter {name}: missing {k}:")
    paths = spec["set"] if isinstance(spec["set"], list) else [spec["set"]]
    for i, p in enumerate(paths):
        at = path + ("set",) + ((i,) if isinstance(spec["set"], list) else ())
        if not is_set_path(p):
            raise lm.error(at, f"parameter {name}: set: {p!r} is not a --set path, e.g. "
                               "blocks.ctrl.params.k or blocks.ctrl.params.k.0")
    b = spec["bounds"]
    if not isinstance(b, list) or len(b) != 2:
        raise lm.error(path + ("bounds",), f"parameter {name}: bounds: expects [low, high]")
    lo, hi = (number(lm, path + ("bounds", i), x, f"parameter {name}: bound") for i, x in
              enumerate(b))
    if not lo < hi:
        raise lm.error(path + ("bounds",), f"parameter {name}: bounds [{lo:g}, {hi:g}] need "
                                           "low < high")
    flags = {}
    for k in ("log", "integer"):
        v = spec.get(k, False)
        if not isinstance(v, bool):
            raise lm.error(path + (k,), f"parameter {name}: {k}: expects true or false")
        flags[k] = v
    if flags["log"] and lo <= 0:
        raise lm.error(path + ("bounds",), f"parameter {name}: log: true needs bounds > 0, "
                                           f"got [{lo:g}, {hi:g}]")
    start = spec.get("start")
    if start is not None:
        start = number(lm, path + ("start",), start, f"parameter {name}: start")
        if not lo <= start <= hi:
            raise lm.error(path + ("start",), f"parameter {name}: start {start:g} is outside "
                                              f"the bounds [{lo:g}, {hi:g}]")
    return Param(name, [p.strip() for p in paths], lo, hi, flags["log"], flags["integer"],
                 start, lm.line(path))


def _stages(opt: Any, lm: LineMap) -> list[Stage]:
    items = opt if isinstance(opt, list) else [opt]
    if not items:
        raise lm.error(("optimizer",), "optimizer: expects a stage or a list of stages")
    out = []
    for j, st in enumerate(items):
        path = ("optimizer", j) if isinstance(opt, list) else ("optimizer",)
        if not isinstance(st, dict) or "method" not in st:
            raise lm.error(path, "optimizer: each stage is a mapping with method: (one of "
                                 + ", ".join(METHODS) + "), budget: and options:")
        for k in st:
            if k not in ("method", "budget", "options"):
                raise unknown_key(lm, path + (k,), k, ("method", "budget", "options"),
                               "an optimizer stage")
        m = st["method"]
        if not isinstance(m, str) or m not in METHODS:
            raise unknown_key(lm, path + ("method",), m, tuple(METHODS), "optimizer: method")
        budget = st.get("budget")
        if budget is not None and (isinstance(budget, bool) or not isinstance(budget, int)
                                   or budget < 1):
            raise lm.error(path + ("budget",), f"optimizer: budget: expects a whole number >= "
                                               f"1 of evaluations, got {budget!r}")
        opts = {} if st.get("options") is None else st["options"]     # null: no options
        if not isinstance(opts, dict):
            raise lm.error(path + ("options",), "optimizer: options: expects a mapping")
        for k in opts:
            if k not in METHODS[m]:
                raise unknown_key(lm, path + ("options", k), k, METHODS[m], f"{m} options")
        out.append(Stage(m, budget, dict(opts), lm.line(path)))
    return out


def load_tune(path: str | Path) -> Tune:
    """Read and check the structure of a tune file (not yet against the diagram)."""
    file = str(path)
    data, lm = read_mapping_file(path, "tune", "parameters:, objective: and optimizer:")
    for k in data:
        if k not in TUNE_KEYS:
            raise unknown_key(lm, (k,), k, TUNE_KEYS, "a tune file")
    for k in ("parameters", "objective", "optimizer"):
        if k not in data:
            raise DiagramError(f"the tune file has no {k}:", file, 1)
    ps = data["parameters"]
    if not isinstance(ps, dict) or not ps:
        raise lm.error(("parameters",), "parameters: expects a mapping of names to {set:, "
                                        "bounds:}")
    params = [_param(n, s, lm) for n, s in ps.items()]
    seen: dict[str, str] = {}
    for p in params:
        for q in p.paths:
            if q in seen:
                raise lm.error(("parameters", p.name, "set"), f"parameter {p.name}: {q} is "
                                                              f"already set by {seen[q]}")
            seen[q] = p.name
    scenarios = None if data.get("scenarios") is None else \
        read_scenarios(data["scenarios"], lm, file)
    objective = read_objective(data["objective"], lm, scenarios)
    stages = _stages(data["optimizer"], lm)
    given = [s.budget for s in stages if s.budget is not None]
    budget = data.get("budget")
    if budget is None:
        if len(given) != len(stages):
            raise lm.error(("optimizer",), "give budget: (evaluations in all) or a budget: "
                                           "for every optimizer stage")
        budget = sum(given)
    elif isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise lm.error(("budget",), f"budget: expects a whole number >= 1 of evaluations, got "
                                    f"{budget!r}")
    elif sum(given) > budget or (len(given) == len(stages) and sum(given) != budget):
        raise lm.error(("budget",), f"budget: {budget} does not match the stages' budgets "
                                    f"(sum {sum(given)})")
    return Tune(file, params, objective, stages, budget, lm, scenarios)


# --------------------------------------------------------------------------- against the diagram
def check_tune(tune: Tune, diagram: str, overrides: list[str]) -> tuple[Any, list[ScenarioRun]]:
    """Load and check (as ``fmuloop validate`` does, plots aside) the diagram, every scenario,
    every parameter at both bounds (on each diagram file the scenarios run) and the metric
    cells; return the base diagram and what each evaluation runs. Errors name the tune file's
    line (a scenario's: the line of its file)."""
    from fmuloop.runner.app.api import check_diagram, load_diagram
    from fmuloop.runner.results.metrics import result_width

    base = load_diagram(diagram, overrides)
    widths = {m.name: result_width(m.kind, m.signal.size)
              for m in check_diagram(base, plots=False).metric_specs}
    runs = [ScenarioRun(ONLY, diagram, [], base.data, widths)] if tune.scenarios is None else \
        check_scenarios(tune.scenarios, diagram, overrides, tune.params)
    obj = tune.objective
    for run in runs:
        for c in obj.terms[run.name]:
            _check_cell(tune, run, c)
    firsts = {}                               # each diagram file with the first scenario on it
    for run in runs:
        firsts.setdefault(run.diagram, run)
    for p in tune.params:
        for v in sorted({p.value(0.0), p.value(1.0)}):
            texts = [override_text(q, v) for q in p.paths]
            for run in firsts.values():
                try:
                    check_diagram(load_diagram(run.diagram, overrides + run.overrides + texts),
                                  plots=False)
                except FmuloopError as err:
                    where = f" (scenario {run.name!r})" if run.name != ONLY else ""
                    raise DiagramError(f"parameter {p.name} = {v!r}{where}: {err}", tune.file,
                                       p.line) from err
    return base, runs


def _check_cell(tune: Tune, run: ScenarioRun, c: str) -> None:
    """The objective's cell ``c`` names a metric (and component) of the scenario's diagram."""
    name, i = parse_cell(c)
    widths = run.widths
    path = tune.objective.paths[(run.name, c)]
    of = run.diagram + (f" (scenario {run.name!r})" if run.name != ONLY else "")
    if name not in widths:
        close = difflib.get_close_matches(name, widths, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise tune.lines.error(path, f"objective: {name!r} is not a metric of {of}{hint}; its "
                                     f"metrics: {', '.join(widths) or 'none'}")
    if i is None and widths[name] != 1:
        raise tune.lines.error(path, f"objective: metric {name} has {widths[name]} "
                                     f"components; name one, e.g. {name}[0]")
    if i is not None and i >= widths[name]:
        raise tune.lines.error(path, f"objective: {c}: metric {name} has {widths[name]} "
                                     f"component(s) (0 ... {widths[name] - 1})")
