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
from fmuloop.runner.frontend.safe_yaml import (MAX_DEPTH, MAX_NODES, LineMap, control_character,
                                               load_yaml, read_text)

__all__ = ["LineMap", "load_yaml", "read_diagram_file", "read_mapping_file", "load_value",
           "apply_override", "merge_extends", "SET_PATH", "is_set_path", "yaml_text",
           "override_text", "as_overrides", "plain_data"]

#: a ``--set`` path as sweep and tune files name diagram values: dot-separated components,
#: each with a character other than blanks, no ``=`` (also the JSON Schema pattern of those
#: keys, so the editor and the loader agree)
SET_PATH = r"^[^.=]*[^.=\s][^.=]*(\.[^.=]*[^.=\s][^.=]*)*$"
_SET_PATH = re.compile(SET_PATH)


def is_set_path(key: Any) -> bool:
    """Whether ``key`` is a dotted path into a diagram (:data:`SET_PATH`)."""
    return isinstance(key, str) and _SET_PATH.fullmatch(key) is not None


#: libyaml's emitter where PyYAML was built with it: the same text on every bundled diagram,
#: several times faster (the resolved diagram of every sweep variant is written; a hostile
#: 15 MB ``--set`` value is written in 0.2 s, not 20)
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def yaml_text(value: Any) -> str:
    """``value`` as one line of YAML that parses back to it (``60``, ``[1, 2]``, ``'a b'``)."""
    text = yaml.dump(value, Dumper=_DUMPER, default_flow_style=True, width=1 << 30).strip()
    return text[:-4].rstrip() if text.endswith("\n...") else text


def dump_text(data: Any) -> str:
    """``data`` (plain data) as block YAML, keys in their order, that parses back to it."""
    return yaml.dump(data, Dumper=_DUMPER, sort_keys=False)


def override_text(key: str, value: Any) -> str:
    """The ``--set`` string that sets ``key`` to ``value``."""
    return f"{key}={yaml_text(value)}"


def _short(text: Any, width: int = 80) -> str:
    """``repr`` of a value for a message, cut in the middle when longer than ``width``."""
    r = repr(text)
    return r if len(r) <= width else f"{r[:width // 2]}...{r[-width // 4:]} ({len(r)} characters)"


def plain_data(value: Any, where: str) -> Any:
    """``value`` (Python objects given to the API) as plain YAML data that fmuloop reads back
    as it wrote it: NumPy arrays and scalars as lists and numbers, tuples as lists, mappings
    with text or number keys. Anything else is a ``DiagramError`` naming ``where`` and the
    place: bytes, sets, other objects, texts with control characters, nesting deeper than
    ``MAX_DEPTH`` (a value that contains itself) or more than ``MAX_NODES`` values. Iterative:
    no recursion whatever the input."""
    top: dict = {}
    stack = [(value, top, "value", 0, "")]
    count = 0
    while stack:
        v, parent, key, depth, path = stack.pop()
        here = f"{where}{path}"
        count += 1
        if count > MAX_NODES:
            raise DiagramError(f"{where}: more than {MAX_NODES} values; a diagram has a few "
                               "hundred")
        if depth > MAX_DEPTH:
            raise DiagramError(f"{here}: nested more than {MAX_DEPTH} levels deep (or a value "
                               "that contains itself)")
        if hasattr(v, "tolist") and hasattr(v, "dtype"):      # NumPy, without importing it
            v = v.tolist()
        if isinstance(v, Mapping):
            new = dict.fromkeys(v)
            for k in v:
                if isinstance(k, bool) or not isinstance(k, (str, int, float)):
                    raise DiagramError(f"{here}: key {_short(k)} is not a text or a number")
            stack.extend((x, new, k, depth + 1, f"{path}.{k}") for k, x in v.items())
        elif isinstance(v, (list, tuple)):
            new = [None] * len(v)
            stack.extend((x, new, i, depth + 1, f"{path}[{i}]") for i, x in enumerate(v))
        elif v is None or isinstance(v, (bool, int, float)):
            new = v
        elif isinstance(v, str):
            bad = control_character(v)
            if bad:
                raise DiagramError(f"{here}: the text {_short(v)} holds the character {bad}; "
                                   "control characters other than tab and newline are not "
                                   "diagram values")
            new = v
        elif isinstance(v, (bytes, bytearray, memoryview)):
            raise DiagramError(f"{here}: bytes {_short(bytes(v))} are not a diagram value; "
                               "decode them to a text")
        elif isinstance(v, (set, frozenset)):
            raise DiagramError(f"{here}: a set is not a diagram value (YAML keeps no set, "
                               "and its order is not kept); use a list")
        else:
            raise DiagramError(f"{here}: {type(v).__name__} {_short(v)} is not a diagram value "
                               "(numbers, texts, booleans, lists and mappings of them)")
        parent[key] = new
    return top["value"]


def _plain(value: Any, key: str) -> Any:
    """An override's value as plain data (``plain_data``, errors naming ``--set key``)."""
    return plain_data(value, f"--set {key}")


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
                raise DiagramError(f"--set {_short(key)}: a key is a dotted path such as "
                                   "blocks.ctrl.params.kp")
            out.append(override_text(key.strip(), _plain(value, key)))
        return out
    if not isinstance(overrides, (list, tuple)):
        raise DiagramError(f"overrides: expected a mapping {{path: value}} or texts "
                           f"'path=value', got {type(overrides).__name__} {_short(overrides)}")
    items = list(overrides)
    for item in items:
        if not isinstance(item, str):
            raise DiagramError(f"overrides: expected a mapping {{path: value}} or texts "
                               f"'path=value', got {_short(item)}")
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
            raise DiagramError(f"{what}: value {_short(raw)} is not valid YAML: "
                               f"{err.msg[len(syntax):]}") from err
        raise DiagramError(f"{what}: value {_short(raw)} is refused: {err.msg}") from err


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
        raise DiagramError(f"--set {_short(assignment)}: expected KEY=VALUE, e.g. "
                           "blocks.plant.params.p1=3.5")
    bad = control_character(assignment)
    if bad:
        raise DiagramError(f"--set {_short(assignment)}: holds the character {bad}")
    key, _, raw = assignment.partition("=")
    key = key.strip()
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise DiagramError(f"--set {_short(assignment)}: empty key component")
    if len(parts) > MAX_DEPTH:
        raise DiagramError(f"--set {_short(key)}: a path of {len(parts)} components, more "
                           f"than {MAX_DEPTH} (the deepest a diagram nests)")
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
            raise DiagramError(f"--set {key}: {here!r} is a value ({_short(node)}), not a mapping "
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
