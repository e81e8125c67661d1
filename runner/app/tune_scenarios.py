"""Scenarios of a tune (``scenarios:`` of a tune file): the operating conditions that every
evaluation runs, each a variant of the diagram as a sweep file writes it (sweep_file.py), so
that a robust design is tuned over all of them at once (the objective combines them,
tune_objective.py).

::

    scenarios: ch6_table6_1.yaml        # a sweep file (relative to the tune file): its variants
    scenarios:                          # or inline: a sweep file's grid: and/or variants:
      variants:
        - {label: light, blocks.plant.params.B: [[1.0]]}
        - {label: heavy, blocks.plant.params.B: [[4.0]]}
    scenarios: [{label: light, ...}, {label: heavy, ...}]     # a list: the variants: alone

A scenario is named by its ``label`` (with the grid's values when a grid expands under it),
else by its number (``000``, ...), and runs its own ``diagram:`` if it names one. It may not set
what a tuned parameter sets. ``check_scenarios`` loads and builds each one before anything
runs (errors at the line of the value to blame, in the sweep file or the tune file).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fmuloop.errors import DiagramError
from fmuloop.runner.app.sweep_file import (SubLines, Sweep, Variant, load_sweep, unknown_key,
                                           variants_of)
from fmuloop.runner.frontend.loader import LineMap

#: keys of an inline ``scenarios:`` mapping
SCENARIO_KEYS = ("grid", "variants")


@dataclass
class Scenario:
    name: str                         # label (with grid values), else the variant's number
    variant: Variant
    file: str                         # the file its lines are in (sweep file or tune file)


@dataclass
class Scenarios:
    items: list[Scenario]
    sweep: Sweep | None               # the sweep file named by scenarios: (None: inline)

    @property
    def names(self) -> list[str]:
        return [s.name for s in self.items]


@dataclass
class ScenarioRun:
    """What every evaluation runs for one scenario (the one run of a tune without any)."""
    name: str
    diagram: str
    overrides: list[str]              # the scenario's values, applied after the command's
    data: dict                        # its resolved diagram (the history's fingerprint)
    widths: dict[str, int]            # metric name -> number of values


def read_scenarios(value: Any, lm: LineMap, tune_file: str) -> Scenarios:
    """``scenarios:`` of a tune file: a sweep file's name, or an inline sweep (a mapping of
    grid:/variants:, or a list of variants)."""
    at = ("scenarios",)
    base = Path(tune_file).parent
    sweep = None
    if isinstance(value, str) and value.strip():
        path = base / value.strip()
        if not path.is_file():
            raise lm.error(at, f"scenarios: no such sweep file {value!r} (looked for {path})")
        sweep = load_sweep(path)
        items = [Scenario("", v, sweep.file) for v in sweep.variants]
    else:
        data = {"variants": value} if isinstance(value, list) else value
        if not isinstance(data, dict) or not data:
            raise lm.error(at, "scenarios: expects a sweep file (relative to the tune file), "
                               "a list of variants, or a mapping with grid: and/or variants:")
        sub = at if not isinstance(value, list) else ()
        lines = SubLines(lm, sub) if sub else _ListLines(lm)
        for k in data:
            if k not in SCENARIO_KEYS:
                raise unknown_key(lm, at + (k,), k, SCENARIO_KEYS, "scenarios:")
        items = [Scenario("", v, tune_file) for v in
                 variants_of(data, lines, base, tune_file, lm.line(at), "scenarios:")]
    seen: dict[str, Scenario] = {}
    for s in items:
        s.name = s.variant.row_name() if s.variant.label is not None else s.variant.name
        if s.name in seen:
            raise DiagramError(f"scenarios: two scenarios are named {s.name!r}; give each its "
                               "own label:", s.file, s.variant.line)
        seen[s.name] = s
    return Scenarios(items, sweep)


class _ListLines(SubLines):
    """The lines of ``scenarios: [...]`` read as ``variants:`` (a list of variants)."""

    def __init__(self, lm: LineMap):
        super().__init__(lm, ())

    def _path(self, path: tuple) -> tuple:
        path = tuple(path)
        return ("scenarios",) + path[1:] if path[:1] == ("variants",) else ("scenarios",) + path

    def line(self, path: tuple) -> int | None:
        return self.lm.line(self._path(path))

    def error(self, path: tuple, msg: str, where: str | None = None) -> DiagramError:
        return self.lm.error(self._path(path), msg, where)


def _norm(path: str) -> tuple[str, ...]:
    return tuple(p.strip() for p in path.split("."))


def check_scenarios(scen: Scenarios, diagram: str, overrides: list[str], params) -> \
        list[ScenarioRun]:
    """Load and build every scenario (as ``fmuloop validate`` does, plots aside) and refuse one
    that sets what a tuned parameter (``params``: tune_file.Param) sets; return what each
    evaluation runs."""
    from fmuloop.runner.app.sweep import check_variant

    tuned = {_norm(q): p.name for p in params for q in p.paths}
    runs, single = [], {}
    for s in scen.items:
        for key in s.variant.values:
            k = _norm(key)
            for q, name in tuned.items():
                n = min(len(k), len(q))
                if k[:n] == q[:n]:
                    raise DiagramError(f"scenario {s.name!r} sets {key.strip()}, which the "
                                       f"tuned parameter {name} sets ({'.'.join(q)}); a "
                                       "scenario may not set what the tune varies", s.file,
                                       s.variant.lines.get(key, s.variant.line))
        d, widths = check_variant(s.variant, s.file, diagram, overrides, False, single)
        runs.append(ScenarioRun(s.name, s.variant.diagram or diagram, s.variant.overrides(),
                                d.data, widths))
    return runs
