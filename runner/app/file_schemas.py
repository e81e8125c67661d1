"""JSON Schemas of sweep and tune files (``fmuloop schema --kind sweep|tune``), beside the
diagram schema (frontend/json_schema.py), for editors.

They are built from what the loaders check (``sweep.load_sweep``, ``tune_file.load_tune``):
their key tuples (``SWEEP_KEYS``, ``VARIANT_KEYS``, ``TABLE_KEYS``, ``TUNE_KEYS``,
``PARAM_KEYS``, tune_objective's ``OBJECTIVE_KEYS``, tune_scenarios' ``SCENARIO_KEYS``), the
optimiser methods with their options
(``METHODS``) and the patterns of a ``--set`` path (``loader.SET_PATH``), a metric cell
(``metrics.CELL``) and a name (``parameters.NAME``). A key a loader takes that the schema
does not describe is an error here (``_described``), so the two cannot drift apart silently;
what the schemas cannot say (a variant's ``diagram:`` exists, a reference row has one number per column,
budgets add up, anything checked against the diagram) is left to the loaders.
"""
from __future__ import annotations

from typing import Callable

from fmuloop.runner.app import sweep, tune_file, tune_objective, tune_scenarios
from fmuloop.runner.frontend.json_schema import DRAFT, diagram_schema, text_pattern
from fmuloop.runner.frontend.loader import SET_PATH
from fmuloop.runner.frontend.parameters import NAME
from fmuloop.runner.results.metrics import CELL

__all__ = ["KINDS", "schema", "sweep_schema", "tune_schema"]

_PATH = {"type": "string", "pattern": SET_PATH}
_NAMED = r"^[^\n]*\S[^\n]*$"              # a one-line name that is not blank


def _described(keys, schemas: dict, what: str) -> dict:
    """``schemas`` in the order of the loader's ``keys``; every key must be described."""
    missing = [k for k in keys if k not in schemas]
    extra = [k for k in schemas if k not in keys]
    if missing or extra:
        raise AssertionError(f"the {what} schema is out of step with its loader: keys "
                             f"{missing} undescribed, {extra} not taken")
    return {k: schemas[k] for k in keys}


def _variants() -> dict[str, dict]:
    """The schemas of ``grid:`` and ``variants:`` (a sweep file's, a tune's ``scenarios:``)."""
    variant_keys = _described(sweep.VARIANT_KEYS, {
        "label": {"description": "the row's name in the summary and the table",
                  "anyOf": [{"type": "string", "pattern": _NAMED}, {"type": "number"}]},
        "diagram": {"type": "string", "pattern": r"\S", "description": "a diagram file "
                    "(relative to this sweep file) run for this variant instead of the "
                    "command's DIAGRAM, typically one that extends: it"},
    }, "sweep variant")
    return {
        "grid": {"type": "object", "minProperties": 1, "description": "--set path -> the "
                 "values it takes; the cartesian product, first key outermost",
                 "propertyNames": {**_PATH, "not": {"enum": list(sweep.VARIANT_KEYS)}},
                 "additionalProperties": {"type": "array", "minItems": 1}},
        "variants": {"type": "array", "minItems": 1, "description": "runs of their own, each "
                     "under the whole grid: --set path -> value, and label:, diagram:",
                     "items": {"type": "object", "minProperties": 1, "propertyNames": _PATH,
                               "properties": variant_keys}},
    }


def sweep_schema() -> dict:
    """JSON Schema of a sweep file (runner/app/sweep_file.py)."""
    cell = {"type": "string", "pattern": text_pattern(CELL.pattern)}
    table = _described(sweep.TABLE_KEYS, {
        "title": {"type": ["string", "null"]},
        "columns": {"type": "object", "minProperties": 1, "additionalProperties": cell,
                    "description": "column header -> a metric, or metric[i] for one "
                                   "component"},
        "reference": {"type": ["object", "null"], "description": "published numbers per "
                      "variant label, one per column, printed under its row",
                      "additionalProperties": {"type": "array", "items": {"type": "number"}}},
        "reference_label": {"type": "string", "pattern": r"\S", "default": "paper",
                            "description": "the name of the reference rows"},
        "digits": {"type": "integer", "minimum": 1, "maximum": 15, "default": 4},
    }, "sweep table")
    top = _described(sweep.SWEEP_KEYS, {
        **_variants(),
        "metrics": {"type": "array", "minItems": 1, "items": {"type": "string"},
                    "description": "the metrics of the summary (default: all)"},
        "table": {"type": "object", "required": ["columns"], "additionalProperties": False,
                  "properties": table, "description": "the summary in a paper's layout"},
    }, "sweep")
    return {"$schema": DRAFT, "title": "fmuloop sweep file", "type": "object",
            "properties": top, "additionalProperties": False,
            "anyOf": [{"required": ["grid"]}, {"required": ["variants"]}]}


def tune_schema() -> dict:
    """JSON Schema of a tune file (runner/app/tune_file.py)."""
    number = {"type": "number"}
    param = _described(tune_file.PARAM_KEYS, {
        "set": {"description": "the --set path(s) this one value is written to",
                "anyOf": [_PATH, {"type": "array", "items": _PATH}]},
        "bounds": {"type": "array", "items": [number, number], "minItems": 2, "maxItems": 2,
                   "description": "[low, high], low < high"},
        "log": {"type": "boolean", "default": False, "description": "search log(value) "
                "(bounds > 0)"},
        "integer": {"type": "boolean", "default": False, "description": "round to a whole "
                    "number"},
        "start": {"type": ["number", "null"], "description": "the first point (within the "
                  "bounds)"},
    }, "tune parameter")
    cell_names = {"pattern": text_pattern(CELL.pattern)}
    cell = {"type": "string", **cell_names}
    per = "; with scenarios also a mapping of scenario names to "
    target = {"type": "number", "not": {"const": 0}}
    kinds = {"distance": ("metric cell -> target; minimises sqrt(mean(((m - target) / "
                          "target)^2)) per scenario; 'reference': the targets of the scenario "
                          "sweep file's table", {"anyOf": [target, {
                              "type": "object", "minProperties": 1,
                              "additionalProperties": target,
                              "description": per + "targets"}]}),
             "weighted_sum": ("metric cell -> weight; minimises sum(w m) per scenario",
                              {"anyOf": [number, {"type": "object", "minProperties": 1,
                                                  "additionalProperties": number,
                                                  "description": per + "weights"}]})}
    objective = _described(tune_objective.OBJECTIVE_KEYS, {
        **{k: {"anyOf": [{"type": "object", "minProperties": 1, "description": text,
                          "propertyNames": cell_names, "additionalProperties": value}]
                         + ([{"const": tune_objective.REFERENCE}] if k == "distance" else [])}
           for k, (text, value) in kinds.items()},
        "metric": {"description": "minimise one metric cell (per scenario: a mapping of "
                                  "scenario names to cells)",
                   "anyOf": [cell, {"type": "object", "minProperties": 1,
                                    "additionalProperties": cell}]},
        "combine": {"enum": list(tune_objective.COMBINE), "default": "sum", "description":
                    "how the scenarios' objectives combine: sum(w J) or worst: max(w J)"},
        "weights": {"type": "object", "minProperties": 1, "description": "scenario name -> "
                    "its weight (default 1)", "additionalProperties": {
                        "type": "number", "exclusiveMinimum": 0}},
        "penalty": {"type": "number", "default": 1000, "description": "the objective of a "
                    "failed or diverging run (of a scenario)"},
    }, "tune objective")
    variants = _variants()
    scenarios = {"description": "the runs of every evaluation: a sweep file (relative to this "
                 "file), a list of variants, or a mapping with grid: and/or variants:",
                 "anyOf": [{"type": "null"}, {"type": "string", "pattern": r"\S"},
                           variants["variants"],
                           {"type": "object", "additionalProperties": False,
                            "properties": _described(
                                tune_scenarios.SCENARIO_KEYS, variants, "tune scenarios"),
                            "anyOf": [{"required": [k]} for k in
                                      tune_scenarios.SCENARIO_KEYS]}]}
    options = [{"if": {"properties": {"method": {"const": m}}, "required": ["method"]},
                "then": {"properties": {"options": {"anyOf": [
                    {"type": "null"}, {"type": "object", "additionalProperties": False,
                                       "properties": {o: {} for o in opts}}]}}}}
               for m, opts in tune_file.METHODS.items()]
    stage = {"type": "object", "required": ["method"], "additionalProperties": False,
             "properties": {"method": {"enum": list(tune_file.METHODS)},
                            "budget": {"type": ["integer", "null"], "minimum": 1,
                                       "description": "evaluations of this stage"},
                            "options": {"type": ["object", "null"], "description":
                                        "the method's options (scipy's names)"}},
             "allOf": options}
    top = _described(tune_file.TUNE_KEYS, {
        "parameters": {"type": "object", "minProperties": 1, "description": "name -> the "
                       "diagram values it sets and its bounds",
                       "propertyNames": {"pattern": f"^{NAME.pattern}$"},
                       "additionalProperties": {"type": "object", "required": ["set", "bounds"],
                                                "additionalProperties": False,
                                                "properties": param}},
        "scenarios": scenarios,
        "objective": {"type": "object", "additionalProperties": False, "properties": objective,
                      "oneOf": [{"required": [k]} for k in tune_objective.OBJECTIVE_KINDS]},
        "optimizer": {"description": "one stage or a list of stages, run one after the other",
                      "anyOf": [{"$ref": "#/definitions/Stage"},
                                {"type": "array", "minItems": 1,
                                 "items": {"$ref": "#/definitions/Stage"}}]},
        "budget": {"type": ["integer", "null"], "minimum": 1, "description": "evaluations "
                   "in all (default: the stages' sum)"},
    }, "tune")
    return {"$schema": DRAFT, "title": "fmuloop tune file", "type": "object",
            "properties": top, "additionalProperties": False,
            "required": ["parameters", "objective", "optimizer"],
            "definitions": {"Stage": stage}}


#: ``fmuloop schema --kind`` -> the function that makes that schema
KINDS: dict[str, Callable[[], dict]] = {"diagram": diagram_schema, "sweep": sweep_schema,
                                        "tune": tune_schema}


def schema(kind: str = "diagram") -> dict:
    """The JSON Schema of a ``kind`` of file (``diagram``, ``sweep``, ``tune``)."""
    return KINDS[kind]()
