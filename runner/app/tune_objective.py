"""The objective of a tune file (``objective:``): what one evaluation scores, per scenario and
combined over the scenarios (tune_scenarios.py).

::

    objective:
      distance: {"rms[0]": 0.2}        # per scenario: sqrt(mean(((m - target) / target)^2))
      # weighted_sum: {"rms[0]": 1}    # per scenario: sum(w m)
      # metric: "cost"                 # per scenario: the value of one metric cell
      combine: worst                   # over the scenarios: sum (default) or worst
      weights: {heavy: 2}              # a scenario's weight (default 1)
      penalty: 1000                    # the objective of a failed run (scenario)

With scenarios, a cell's target (weight) may differ per scenario, ``{"rms[0]": {light: 0.1,
heavy: 0.3}}`` (a scenario it does not name does not use that cell), ``metric`` may name one
cell per scenario (``{light: cost_a, heavy: cost_b}``), and ``distance: reference`` takes the
targets from the reference rows of the scenario sweep file's ``table:`` (its columns, the rows
of the scenarios' labels). The scenarios' objectives J_s combine as ``sum``: sum(w_s J_s), or
``worst``: max(w_s J_s) (minimax: the robust design). A scenario whose run fails, crashes or
times out scores ``penalty`` as its J_s.
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field
from typing import Any

from fmuloop.runner.app.sweep_file import unknown_key
from fmuloop.runner.frontend.loader import LineMap
from fmuloop.runner.results.metrics import parse_cell

OBJECTIVE_KINDS = ("distance", "weighted_sum", "metric")
OBJECTIVE_KEYS = OBJECTIVE_KINDS + ("combine", "weights", "penalty")
COMBINE = ("sum", "worst")
#: ``distance: reference``: the targets are the scenario sweep file's table reference rows
REFERENCE = "reference"
#: the scenario name of a tune without scenarios (its one run)
ONLY = ""


@dataclass
class Objective:
    kind: str                                   # distance | weighted_sum | metric
    terms: dict[str, dict[str, float]]          # scenario -> metric cell -> target | weight
    penalty: float
    combine: str = "sum"
    weights: dict[str, float] = field(default_factory=dict)
    #: (scenario, cell) -> the path in the tune file of the value that names it (its line)
    paths: dict[tuple[str, str], tuple] = field(default_factory=dict, repr=False)

    def cells(self) -> list[str]:
        """Every metric cell the objective reads, in order of first appearance."""
        return list(dict.fromkeys(c for t in self.terms.values() for c in t))

    def weight(self, scenario: str) -> float:
        return self.weights.get(scenario, 1.0)

    def value(self, scenario: str, cells: dict[str, float | None]) -> float | None:
        """J_s from the scenario's metric cells; None if a cell is missing or not finite, or
        J_s is not (a finite but huge metric, e.g. 1e200 squared)."""
        vals = []
        for c, ref in self.terms[scenario].items():
            v = cells.get(c)
            if v is None or not math.isfinite(v):
                return None
            vals.append((v, ref))
        try:
            if self.kind == "distance":
                j = math.sqrt(sum(((v - t) / t) ** 2 for v, t in vals) / len(vals))
            else:
                j = sum(w * v for v, w in vals)
        except OverflowError:
            return None
        return j if math.isfinite(j) else None

    def combined(self, values: dict[str, float]) -> float:
        """The evaluation's objective from each scenario's J_s (``penalty`` for a failed one)."""
        w = [self.weight(s) * j for s, j in values.items()]
        return max(w) if self.combine == "worst" else sum(w)

    @property
    def what(self) -> str:
        """What a term's number is: a target (distance), a weight."""
        return "target" if self.kind == "distance" else "weight"


def number(lm: LineMap, path: tuple, v: Any, what: str) -> float:
    """``v`` as a finite float, else an error at ``path``."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise lm.error(path, f"{what} must be a finite number, got {v!r}")
    return float(v)


def _scenario(lm: LineMap, path: tuple, key: Any, names: list[str], what: str) -> str:
    """``key`` as the name of one of the scenarios ``names``, else an error at ``path``."""
    name = str(key).strip()
    if name not in names:
        close = difflib.get_close_matches(name, names, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise lm.error(path, f"{what}: {key!r} is not a scenario{hint}; scenarios: "
                             + ", ".join(repr(n) for n in names))
    return name


def _cell(lm: LineMap, path: tuple, c: Any) -> str:
    if parse_cell(c) is None:
        raise lm.error(path, f"objective: {c!r} is not a metric cell (a metric name, or "
                             "name[i] for one component)")
    return c.strip()


def _terms(kind: str, spec: Any, lm: LineMap, names: list[str], scenarios) -> tuple[dict, dict]:
    """``{scenario: {cell: number}}`` and the paths of the cells, from ``objective.<kind>``."""
    at = ("objective", kind)
    terms: dict[str, dict[str, float]] = {n: {} for n in names}
    paths: dict[tuple[str, str], tuple] = {}
    if kind == "metric":
        if isinstance(spec, str):
            spec = {n: spec for n in names}
            each = False
        elif isinstance(spec, dict) and spec and scenarios is not None:
            each = True
        else:
            raise lm.error(at, "objective: metric: expects a metric cell (e.g. \"cost[0]\")"
                               + (", or a mapping of scenarios to cells" if scenarios else ""))
        for key, c in spec.items():
            s = _scenario(lm, at + (key,), key, names, "objective: metric") if each else key
            terms[s][_cell(lm, at + ((key,) if each else ()), c)] = 1.0
            paths[(s, c.strip())] = at + ((key,) if each else ())
        return terms, paths
    if spec == REFERENCE and kind == "distance":
        return _reference(lm, names, scenarios)
    if not isinstance(spec, dict) or not spec:
        raise lm.error(at, f"objective: {kind}: expects a mapping of metric cells to numbers, "
                           "e.g. {\"rms_tracking[0]\": 0.2}"
                       + (" (or to {scenario: number}), or reference" if scenarios else ""))
    what = "target" if kind == "distance" else "weight"
    for c, v in spec.items():
        cell = _cell(lm, at + (c,), c)
        if isinstance(v, dict) and scenarios is not None:
            if not v:
                raise lm.error(at + (c,), f"objective: {c}: expects a {what} per scenario")
            per = {_scenario(lm, at + (c, k), k, names, f"objective: {c}"): (k, x)
                   for k, x in v.items()}
        else:
            per = {n: (None, v) for n in names}
        for s, (k, x) in per.items():
            path = at + (c,) + (() if k is None else (k,))
            terms[s][cell] = number(lm, path, x, f"objective: {c}")
            paths[(s, cell)] = path
            if kind == "distance" and terms[s][cell] == 0:
                raise lm.error(path, f"objective: distance: the target of {c} is 0; a "
                                     "relative distance needs a non-zero target")
    return terms, paths


def _reference(lm: LineMap, names: list[str], scenarios) -> tuple[dict, dict]:
    """``distance: reference``: each scenario's targets are its label's reference row of the
    scenario sweep file's ``table:``, one per column."""
    at = ("objective", "distance")
    why = None
    if scenarios is None:
        why = "this tune has no scenarios:"
    elif scenarios.sweep is None:
        why = "inline scenarios have none (name a sweep file with a table: as scenarios:)"
    elif scenarios.sweep.table is None or not scenarios.sweep.table.reference:
        why = f"{scenarios.sweep.file} has no table: with reference: rows"
    if why is not None:
        raise lm.error(at, "objective: distance: reference takes the targets from the reference "
                           f"rows of the scenario sweep file's table:; {why}")
    table = scenarios.sweep.table
    terms: dict[str, dict[str, float]] = {}
    paths: dict[tuple[str, str], tuple] = {}
    for sc in scenarios.items:
        row = table.reference.get(sc.variant.label) if sc.variant.label is not None else None
        if row is None:
            raise lm.error(at, f"objective: distance: reference: scenario {sc.name!r} has no "
                               f"reference row in the table of {scenarios.sweep.file}")
        terms[sc.name] = {}
        for (head, metric, i), target in zip(table.columns, row):
            cell = metric if i is None else f"{metric}[{i}]"
            if target == 0:
                raise lm.error(at, f"objective: distance: reference: the target of {cell} "
                                   f"for scenario {sc.name!r} is 0; a relative distance "
                                   "needs a non-zero target")
            terms[sc.name][cell] = target
            paths[(sc.name, cell)] = at
    return terms, paths


def read_objective(obj: Any, lm: LineMap, scenarios=None) -> Objective:
    """Check ``objective:`` (errors at the tune file's lines) against the scenario names
    (``scenarios``: a ``tune_scenarios.Scenarios``, or None: one run of the diagram)."""
    if not isinstance(obj, dict):
        raise lm.error(("objective",), "objective: expects a mapping with distance:, "
                                       "weighted_sum: or metric: (and optionally penalty:)")
    for k in obj:
        if k not in OBJECTIVE_KEYS:
            raise unknown_key(lm, ("objective", k), k, OBJECTIVE_KEYS, "objective")
    kinds = [k for k in OBJECTIVE_KINDS if k in obj]
    if len(kinds) != 1:
        raise lm.error(("objective",), "objective: give exactly one of distance: (relative "
                                       "distance of metric cells to targets), weighted_sum: "
                                       "or metric:")
    names = [ONLY] if scenarios is None else [s.name for s in scenarios.items]
    for k in ("combine", "weights"):
        if k in obj and scenarios is None:
            raise lm.error(("objective", k), f"objective: {k}: combines scenarios; this tune "
                                             "has no scenarios:")
    combine = obj.get("combine", "sum")
    if combine not in COMBINE:
        raise unknown_key(lm, ("objective", "combine"), combine, COMBINE, "objective: combine")
    weights = {}
    ws = obj.get("weights")
    if ws is not None:
        if not isinstance(ws, dict) or not ws:
            raise lm.error(("objective", "weights"), "objective: weights: expects a mapping of "
                                                     "scenarios to weights > 0")
        for k, w in ws.items():
            path = ("objective", "weights", k)
            s = _scenario(lm, path, k, names, "objective: weights")
            weights[s] = number(lm, path, w, f"objective: weights: {k}")
            if weights[s] <= 0:
                raise lm.error(path, f"objective: weights: {k}: a weight must be > 0, got "
                                     f"{w!r}")
    terms, paths = _terms(kinds[0], obj[kinds[0]], lm, names, scenarios)
    for s in names:
        if not terms[s]:
            raise lm.error(("objective", kinds[0]), f"objective: scenario {s!r} has no metric "
                                                    "cell to score; name one for it")
    penalty = number(lm, ("objective", "penalty"), obj.get("penalty", 1000.0),
                      "objective: penalty")
    return Objective(kinds[0], terms, penalty, combine, weights, paths)
