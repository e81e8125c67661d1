"""YAML text for values that come from other tools (FMU variable names, start values).

``yaml_text(data)`` is PyYAML's emitter with one rule added: a string is written plain only
when it is an identifier (``[A-Za-z_][A-Za-z0-9_]*``) that no YAML reader takes for something
else (``yes``, ``off``, ``null``, ...); every other string is quoted (single quotes, double
where YAML needs them: control characters). So names such as ``p_Crane.e[1]``, ``a.b'c``,
``x y``, ``der(x)``, ``#n``, ``-x``, ``*x``, ``1e3``, ``~`` or non-ASCII ones read back as the
same strings in YAML 1.1 (PyYAML, fmuloop's loader) and YAML 1.2 readers (editors). Never
build YAML from such values by string concatenation.
"""
from __future__ import annotations

import re

import yaml

_PLAIN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
#: identifiers that YAML 1.1 (PyYAML) or 1.2 reads as booleans or null (``y``/``n`` are
#: strings in both PyYAML and YAML 1.2)
_WORDS = {"yes", "no", "on", "off", "true", "false", "null"}


class _Dumper(yaml.SafeDumper):
    """SafeDumper that quotes every string but plain, unambiguous identifiers."""


def _represent_str(dumper: yaml.SafeDumper, s: str):
    plain = _PLAIN.fullmatch(s) is not None and s.lower() not in _WORDS
    return dumper.represent_scalar("tag:yaml.org,2002:str", s, style=None if plain else "'")


def _represent_list(dumper: yaml.SafeDumper, items: list):
    """Lists of scalars in flow style (``[a, 'b[1]']``), quoted items included."""
    leaf = not any(isinstance(e, (list, tuple, dict)) for e in items)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", items, flow_style=leaf)


_Dumper.add_representer(str, _represent_str)
_Dumper.add_representer(list, _represent_list)


def yaml_text(data, width: int = 100) -> str:
    """``data`` (dicts, lists, str, int, float, bool, None) as YAML in block style, keys in
    their order, lists of scalars in flow style. Ends with a newline."""
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, allow_unicode=True, width=width,
                     default_flow_style=False)
