"""Reading diagram files (YAML with line numbers and limits, :mod:`.safe_yaml`), ``--set``
overrides (as texts ``key=value`` or from Python values) and the merge of an ``extends:``
parent."""
from __future__ import annotations

import copy
import re
from collections import OrderedDict
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

from fmuloop.errors import DiagramError
from fmuloop.runner.frontend.safe_yaml import LineMap, control_character, load_yaml, read_text

__all__ = ["LineMap", "load_yaml", "read_diagram_file", "read_mapping_file", "load_value",
           "apply_override", "merge_extends", "SET_PATH", "is_set_path", "yaml_text",
           "override_text", "as_overrides"]

#: a ``--set`` path as sweep and tune files name diagram values: dot-separated components,
#: each with a character other than blanks, no ``=`` (also the JSON Schema pattern of those
#: keys, so the editor and the loader agree)
SET_PATH = r"^[^.=]*[^.=\s][^.=]*(\.[^.=]*[^.=\s][^.=]*)*$"
_SET_PATH = re.compile(SET_PATH)


def is_set_path(key: Any) -> bool:
    """Whether ``key`` is a dotted path into a diagram (:data:`SET_PATH`)."""
    return isinstance(key, str) and _SET_PATH.fullmatch(key) is not None


def yaml_text(value: Any) -> str:
    """``value`` as one line of YAML that parses back to it (``60``, ``[1, 2]``, ``'a b'``)."""
    text = yaml.safe_dump(value, default_flow_style=True, width=1 << 30).strip()
    return text[:-4].rstrip() if text.endswith("\n...") else text


#: libyaml's emitter where PyYAML was built with it: the same text on every bundled diagram,
#: several times faster (the resolved diagram of every sweep variant is written)
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def dump_text(data: Any) -> str:
    """``data`` (plain data) as block YAML, keys in their order, that parses back to it."""
    return yaml.dump(data, Dumper=_DUMPER, sort_keys=False)


def override_text(key: str, value: Any) -> str:
    """The ``--set`` string that sets ``key`` to ``value``."""
    return f"{key}={yaml_text(value)}"


def _plain(value: Any, key: str) -> Any:
    """``value`` as plain YAML data: NumPy arrays and scalars as lists and numbers, tuples as
    lists; anything else that YAML cannot write is an error naming the key."""
    if isinstance(value, Mapping):
        return {k: _plain(v, key) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v, key) for v in value]
    if hasattr(value, "tolist") and hasattr(value, "dtype"):        # NumPy, without importing it
        return _plain(value.tolist(), key)
    if value is None or isinstance(value, (bool, int, float, str)):
        return value.item() if hasattr(value, "item") else value
    raise DiagramError(f"--set {key}: {type(value).__name__} {value!r} is not a diagram value "
                       "(numbers, texts, booleans, lists and mappings of them)")


def as_overrides(overrides: Any) -> list[str]:
    """``--set`` texts from what the Python API takes: a mapping ``{path: value}`` (Python
    values, written as the YAML that reads back to them), one text ``"path=value"`` or a list
    of them (as on the command line), or None."""
    if overrides is None:
        return []
    if isinstance(overrides, str):
        return [overrides]
    if isinstance(overrides, Mapping):
        out = []
        for key, value in overrides.items():
            if not isinstance(key, str):
                raise DiagramError(f"--set {key!r}: a key is a dotted path such as "
                                   "blocks.ctrl.params.kp")
            out.append(override_text(key.strip(), _plain(value, key)))
        return out
    items = list(overrides)
    for item in items:
        if not isinstance(item, str):
            raise DiagramError(f"overrides: expected a mapping {{path: value}} or texts "
                               f"'path=value', got {item!r}")
    return items


#: parsed diagram files by (name, text), the most recent few (a sweep reads its diagram once
#: per variant, and again in every worker)
_PARSED: OrderedDict[tuple[str, str], tuple[Any, LineMap]] = OrderedDict()
_PARSED_MAX = 8


def read_diagram_file(path: str | Path) -> tuple[Any, LineMap]:
    """Read and parse a diagram file (size-limited, see ``safe_yaml``). A file read again with
    the same text is parsed once: the caller gets a copy of its tree and line map."""
    file = str(path)
    key = (file, read_text(path, "diagram"))
    parsed = _PARSED.get(key)
    if parsed is None:
        parsed = _PARSED[key] = load_yaml(key[1], file)
        while len(_PARSED) > _PARSED_MAX:
            _PARSED.popitem(last=False)
    else:
        _PARSED.move_to_end(key)
    return copy.deepcopy(parsed)


def load_value(raw: str, what: str) -> Any:
    """One ``--set`` value: YAML text on one line, under the limits of ``safe_yaml``; an error
    says what is wrong in one line."""
    try:
        return load_yaml(raw, None)[0] if raw.strip() else None
    except DiagramError as err:
        syntax = "YAML syntax error: "
        if err.msg.startswith(syntax):
            raise DiagramError(f"{what}: value {raw!r} is not valid YAML: "
                               f"{err.msg[len(syntax):]}") from err
        raise DiagramError(f"{what}: value {raw!r} is refused: {err.msg}") from err


def _list_index(node: list, part: str, key: str, here: str) -> int:
    if not (part.isascii() and part.isdigit()):
        raise DiagramError(f"--set {key}: {here!r} addresses a list: expected an index 0.."
                           f"{len(node) - 1}, got {part!r}")
    i = int(part)
    if i >= len(node):
        raise DiagramError(f"--set {key}: {here!r}: index {i} is past the end of a list of "
                           f"{len(node)}")
    return i


def read_mapping_file(path: str | Path, what: str, expected: str) -> tuple[dict, LineMap]:
    """Read a YAML file that must hold a mapping (a sweep or tune file): errors name the file
    (and line) and say what the mapping holds (``expected``, e.g. "'grid' and/or
    'variants'")."""
    file = str(path)
    text = read_text(path, what)            # size-limited, like every YAML file
    try:
        data, lm = load_yaml(text, file)
    except DiagramError as err:
        if err.msg.startswith("the file is empty"):
            raise DiagramError(f"the {what} file is empty; expected a mapping with "
                               f"{expected}", file, 1) from err
        raise
    if not isinstance(data, dict):
        raise DiagramError(f"a {what} file is a mapping with {expected}", file, 1)
    return data, lm


def apply_override(data: dict, assignment: str, lm: LineMap | None = None) -> None:
    """Apply ``a.b.c=value`` (value parsed as YAML) to ``data`` in place, addressing the tree
    from its root. Lists are addressed by index (``connections.0=...``); a missing mapping
    on the way is created; a path through a value (a number, a text) is an error."""
    if "=" not in assignment:
        raise DiagramError(f"--set {assignment!r}: expected KEY=VALUE, e.g. "
                           "blocks.plant.params.p1=3.5")
    bad = control_character(assignment)
    if bad:
        raise DiagramError(f"--set {assignment!r}: holds the character {bad}")
    key, _, raw = assignment.partition("=")
    key = key.strip()
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise DiagramError(f"--set {assignment!r}: empty key component")
    value = load_value(raw, f"--set {key}")
    node: Any = data
    for i, part in enumerate(parts[:-1]):
        here = ".".join(parts[: i + 1])
        if isinstance(node, list):
            node = node[_list_index(node, part, key, here)]
        else:
            if part not in node or node[part] is None:
                node[part] = {}
            node = node[part]
        if not isinstance(node, (dict, list)):
            raise DiagramError(f"--set {key}: {here!r} is a value ({node!r}), not a mapping "
                               "or a list")
    last = parts[-1]
    if isinstance(node, list):
        node[_list_index(node, last, key, key)] = value
    else:
        node[last] = value


def _inherit(child: LineMap, parent: LineMap, prefix: tuple) -> None:
    for path, line in parent.lines.items():
        if path[:len(prefix)] == prefix and path not in child.lines:
            child.lines[path] = line
            child.files[path] = parent.files.get(path, parent.file)


def merge_extends(data: dict, lm: LineMap, parent: dict, plm: LineMap) -> dict:
    """The child diagram ``data`` over its ``extends:`` parent: ``simulation``, ``metrics``,
    ``parameters`` and ``blocks`` merge by key (a block given in the child replaces the parent's block
    whole, so a plant can change type); ``connections``, ``log``, ``tables`` and ``plots``
    given in the child replace the parent's; ``description`` is the child's."""
    out = dict(parent)
    for k in parent:
        if k not in data:
            _inherit(lm, plm, (k,))
    for k, v in data.items():
        if k == "extends":
            continue
        if k in ("simulation", "metrics", "parameters", "blocks") and isinstance(v, dict) \
                and isinstance(parent.get(k), dict):
            merged = dict(parent[k])
            merged.update(v)
            for sub in parent[k]:
                if sub not in v:
                    _inherit(lm, plm, (k, sub))
            out[k] = merged
        else:
            out[k] = v
    return out
