"""Sweep files: reading and checking a sweep YAML (``grid:``, ``variants:``, ``metrics:``,
``table:``) into a ``Sweep`` of ``Variant`` s and its ``TableSpec`` (the file's layout is in
sweep.py's docstring). Errors name the file and line."""
from __future__ import annotations

import difflib
import itertools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fmuloop.errors import DiagramError
from fmuloop.limits import current, limit_hint
from fmuloop.runner.frontend.loader import (LineMap, is_set_path, override_text,
                                            read_mapping_file, yaml_text)
from fmuloop.runner.results.metrics import parse_cell


SWEEP_KEYS = ("grid", "variants", "metrics", "table")
#: keys of a variant item that are not ``--set`` paths
VARIANT_KEYS = ("label", "diagram")
TABLE_KEYS = ("title", "columns", "reference", "reference_label", "digits")

@dataclass
class Variant:
    """One run of the sweep: ``values`` maps swept keys to values (sweep order)."""
    index: int
    values: dict[str, Any]
    lines: dict[str, int]             # key -> line of its value in the sweep file
    line: int | None                  # line of the variants item (or of grid:)
    name: str = ""
    label: str | None = None          # the row's name in tables (``label:`` of the item)
    diagram: str | None = None        # the variant's own diagram file (``diagram:``), or None
    grid_keys: tuple = ()             # the keys of ``values`` that come from the grid

    def row_name(self) -> str:
        """The label (with the grid values when a grid expands under it), else the values."""
        grid = ", ".join(f"{k.split('.')[-1]}={yaml_text(self.values[k])}"
                         for k in self.grid_keys)
        if self.label is None:
            return describe_variant(self) or self.name
        return f"{self.label} ({grid})" if grid else self.label

    def overrides(self) -> list[str]:
        return [override_text(k, v) for k, v in self.values.items()]


@dataclass
class Sweep:
    file: str
    keys: list[str]                   # all swept keys, in order of first appearance
    variants: list[Variant]
    metrics: list[str] | None         # the selected summary columns, None for all
    lines: LineMap = field(repr=False)
    table: "TableSpec | None" = None


@dataclass
class TableSpec:
    """The ``table:`` of a sweep file: ``columns`` as ``(header, metric, component)``."""
    title: str | None
    columns: list[tuple[str, str, int | None]]
    reference: dict[str, list[float]]
    reference_label: str
    digits: int
    lines: dict[str, int]             # column header -> line


# --------------------------------------------------------------------------- reading
def unknown_key(lm: LineMap, path: tuple, key: Any, allowed, what: str) -> DiagramError:
    """An unknown ``key`` at ``path`` of a sweep or tune file, with the nearest of
    ``allowed`` as a hint."""
    close = difflib.get_close_matches(str(key), allowed, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return lm.error(path, f"unknown key {key!r}{hint}; {what} takes " + ", ".join(allowed))


def _check_key(key: Any, lm: LineMap, path: tuple) -> str:
    if not isinstance(key, str) or not key.strip():
        raise lm.error(path, f"key {key!r} must be a dotted path into the diagram, e.g. "
                             "blocks.plant.params.p1")
    if not is_set_path(key):
        raise lm.error(path, f"key {key!r} is not a dotted path (no '=', no empty component);"
                             " expected e.g. blocks.plant.params.p1")
    return key


def _read_grid(grid: Any, lm: LineMap) -> list[tuple[str, list, list[int]]]:
    if not isinstance(grid, dict) or not grid:
        raise lm.error(("grid",), "grid: expects a mapping of keys to lists of values, e.g. "
                                  "{simulation.seed: [1, 2, 3]}")
    axes = []
    for key, values in grid.items():
        _check_key(key, lm, ("grid", key))
        if not isinstance(values, list):
            raise lm.error(("grid", key), f"grid: {key}: expects a list of values, got "
                                          f"{yaml_text(values)} (write [{yaml_text(values)}] "
                                          "for a single value)")
        if not values:
            raise lm.error(("grid", key), f"grid: {key}: the list of values is empty")
        seen = set()
        for i, v in enumerate(values):
            t = yaml_text(v)
            if t in seen:
                raise lm.error(("grid", key, i), f"grid: {key}: value {t} is repeated")
            seen.add(t)
        axes.append((key, values, [lm.line(("grid", key, i)) for i in range(len(values))]))
    return axes


def _read_variants(items: Any, lm: LineMap, base: Path) -> list[tuple[dict, dict, int | None,
                                                                      dict]]:
    if not isinstance(items, list) or not items:
        raise lm.error(("variants",), "variants: expects a non-empty list of mappings "
                                      "{key: value, ...}")
    out = []
    for j, item in enumerate(items):
        if not isinstance(item, dict) or not item:
            raise lm.error(("variants", j), f"variants[{j}]: expects a non-empty mapping "
                                            f"{{key: value, ...}}, got {yaml_text(item)}")
        item = dict(item)
        extra = {k: item.pop(k) for k in VARIANT_KEYS if k in item}
        if "label" in extra:
            lab = extra["label"]
            if not isinstance(lab, (str, int, float)) or isinstance(lab, bool) \
                    or not str(lab).strip() or "\n" in str(lab):
                raise lm.error(("variants", j, "label"), f"variants[{j}].label: expects a "
                               f"one-line name, got {yaml_text(lab)}")
            extra["label"] = str(lab)
        if "diagram" in extra:
            ref = extra["diagram"]
            if not isinstance(ref, str) or not ref.strip():
                raise lm.error(("variants", j, "diagram"), f"variants[{j}].diagram: expects "
                               "the path of a diagram file, relative to the sweep file")
            path = base / ref
            if not path.is_file():
                raise lm.error(("variants", j, "diagram"), f"variants[{j}].diagram: no such "
                               f"diagram file {ref!r} (looked for {path})")
            extra["diagram"] = str(path)
        for key in item:
            _check_key(key, lm, ("variants", j, key))
        out.append((item, {k: lm.line(("variants", j, k)) for k in item},
                    lm.line(("variants", j)), extra))
    return out




def _read_table(tab: Any, lm: LineMap, labels: list[str]) -> TableSpec:
    if not isinstance(tab, dict):
        raise lm.error(("table",), "table: expects a mapping with 'columns' (and optionally "
                                   + ", ".join(k for k in TABLE_KEYS if k != "columns") + ")")
    for key in tab:
        if key not in TABLE_KEYS:
            close = difflib.get_close_matches(str(key), TABLE_KEYS, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise lm.error(("table", key), f"table: unknown key {key!r}{hint}; a table takes "
                                           + ", ".join(TABLE_KEYS))
    title = tab.get("title")
    if title is not None and not isinstance(title, str):
        raise lm.error(("table", "title"), "table.title: expects a string")
    cols = tab.get("columns")
    if not isinstance(cols, dict) or not cols:
        raise lm.error(("table", "columns"), "table.columns: expects a non-empty mapping of "
                       "column headers to metrics, e.g. {\"error link 1\": \"ss_rms_error[0]\"}")
    columns, lines = [], {}
    for head, ref in cols.items():
        cell = parse_cell(ref)
        if cell is None:
            raise lm.error(("table", "columns", head), f"table.columns: {head!r}: expects a "
                           f"metric name or metric[i], got {yaml_text(ref)}")
        columns.append((str(head), *cell))
        lines[str(head)] = lm.line(("table", "columns", head))
    reference = {}
    refs = tab.get("reference")
    refs = {} if refs is None else refs      # 0, "" or [] are not "absent": refused below
    if not isinstance(refs, dict):
        raise lm.error(("table", "reference"), "table.reference: expects a mapping of row "
                       "labels to lists of numbers, one per column")
    for lab, vals in refs.items():
        path = ("table", "reference", lab)
        if str(lab) not in labels:
            close = difflib.get_close_matches(str(lab), labels, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise lm.error(path, f"table.reference: {lab!r} is not the label of a variant"
                                 f"{hint}; labels: {', '.join(labels) or 'none'}")
        ok = isinstance(vals, list) and len(vals) == len(columns) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            for v in vals)
        if not ok:
            raise lm.error(path, f"table.reference: {lab!r}: expects a list of "
                                 f"{len(columns)} finite numbers (one per column)")
        reference[str(lab)] = [float(v) for v in vals]
    rl = tab.get("reference_label", "paper")
    if not isinstance(rl, str) or not rl.strip():
        raise lm.error(("table", "reference_label"), "table.reference_label: expects a name")
    digits = tab.get("digits", 4)
    if isinstance(digits, bool) or not isinstance(digits, int) or not 1 <= digits <= 15:
        raise lm.error(("table", "digits"), "table.digits: expects a whole number 1..15")
    return TableSpec(title, columns, reference, rl, digits, lines)


class SubLines:
    """The lines of a mapping nested in a file (a tune file's ``scenarios:``), addressed from
    that mapping: ``SubLines(lm, ("scenarios",)).line(("grid",))`` is the line of
    ``scenarios.grid``."""

    def __init__(self, lm: LineMap, prefix: tuple):
        self.lm, self.prefix, self.file = lm, tuple(prefix), lm.file

    def line(self, path: tuple) -> int | None:
        return self.lm.line(self.prefix + tuple(path))

    def error(self, path: tuple, msg: str, where: str | None = None) -> DiagramError:
        return self.lm.error(self.prefix + tuple(path), msg, where)


def variants_of(data: dict, lm: LineMap | SubLines, base: Path, file: str,
                line: int | None = 1, what: str = "a sweep") -> list[Variant]:
    """The variants of a mapping with ``grid:`` and/or ``variants:`` (a sweep file, or a tune
    file's inline ``scenarios:``; ``lm`` its lines, ``base`` the folder a variant's
    ``diagram:`` is relative to, ``line`` where the mapping starts, ``what`` its name)."""
    if "grid" not in data and "variants" not in data:
        raise DiagramError(f"{what} needs 'grid' (a cartesian product) and/or 'variants' (a "
                           "list)", file, line)
    axes = _read_grid(data["grid"], lm) if "grid" in data else []
    items = _read_variants(data["variants"], lm, base) if "variants" in data \
        else [({}, {}, None, {})]
    grid_keys = {k for k, _, _ in axes}
    for k in grid_keys & set(VARIANT_KEYS):
        raise lm.error(("grid", k), f"grid: {k!r} is a key of a variant item (its "
                                    f"{'row name' if k == 'label' else 'diagram file'}), not "
                                    "a value to sweep")
    for values, lines, _, _ in items:
        for k in values:
            if k in grid_keys:
                raise DiagramError(f"{k!r} is both in grid and in a variant; give it in one "
                                   "place", file, lines[k])
    grid_line = lm.line(("grid",))
    runs = len(items) * math.prod(len(v) for _, v, _ in axes)
    if runs > current().variants:
        parts = [" x ".join(str(len(v)) for _, v, _ in axes) + " grid"] if axes else []
        parts += [f"{len(items)} variants"] if "variants" in data else []
        raise DiagramError(f"the sweep has {runs} runs ({' x '.join(parts)}), more than the "
                           f"limit of {current().variants} ({limit_hint('variants')})", file,
                           grid_line or lm.line(("variants",)) or 1)
    variants = []
    for values, lines, at, extra in items:
        for combo in itertools.product(*[range(len(v)) for _, v, _ in axes]):
            vals, lns = dict(values), dict(lines)
            for (key, vs, ls), i in zip(axes, combo):
                vals[key], lns[key] = vs[i], ls[i]
            variants.append(Variant(len(variants), vals, lns, at or grid_line,
                                    label=extra.get("label"), diagram=extra.get("diagram"),
                                    grid_keys=tuple(k for k, _, _ in axes)))
    width = max(3, len(str(len(variants) - 1)))
    for v in variants:
        v.name = f"{v.index:0{width}d}"
    return variants


def load_sweep(path: str | Path) -> Sweep:
    """Read and check the structure of a sweep file (not yet against the diagram)."""
    file = str(path)
    data, lm = read_mapping_file(path, "sweep", "'grid' and/or 'variants'")
    for key in data:
        if key not in SWEEP_KEYS:
            raise unknown_key(lm, (key,), key, SWEEP_KEYS, "a sweep file")
    variants = variants_of(data, lm, Path(path).parent, file)
    keys = list(dict.fromkeys(k for v in variants for k in v.values))
    metrics = None
    if "metrics" in data:
        m = data["metrics"]
        if not isinstance(m, list) or not m or not all(isinstance(x, str) for x in m):
            raise lm.error(("metrics",), "metrics: expects a non-empty list of metric names "
                                         "of the diagram, e.g. [rms_steady.dnn]")
        metrics = m
    labels = list(dict.fromkeys(v.label for v in variants if v.label is not None))
    table = _read_table(data["table"], lm, labels) if "table" in data else None
    return Sweep(file, keys, variants, metrics, lm, table)


# --------------------------------------------------------------------------- checking


def describe_variant(v: Variant) -> str:
    return ", ".join(f"{k}={yaml_text(x)}" for k, x in v.values.items())
