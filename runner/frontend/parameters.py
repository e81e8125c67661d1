"""Diagram parameters: a value written once under ``parameters:`` and used as ``$name``.

    parameters:
      k: 7
      A1: "-eye(2)"
    blocks:
      filter: {type: dynamic_filter, params: {k: $k}}
      dnn:    {type: dnn_observer, params: {k: $k}}

``substitute_parameters(data, lm)`` replaces every value that is exactly ``$name`` (anywhere
in the tree but ``description``) by a copy of the parameter's value. It runs after ``extends:``
has merged the parents' parameters by key and after the ``--set`` overrides, so
``--set parameters.k=8``, a child diagram's ``parameters: {k: 8}`` and a sweep over
``parameters.k`` reach every use. A parameter's value may itself be ``$other``. Errors name
file:line: an undefined ``$name`` (listing the defined ones), a cycle of parameters, a name that
is not an identifier, and, inside ``blocks`` and ``simulation``, a ``$name`` within a longer
string (write the expression into the parameter instead; elsewhere such strings, e.g. plot
labels in TeX, are left alone), and parameters that expand to more values than the YAML limit
of ``safe_yaml`` (``node_limit`` of the declared blocks: parameters multiplying each other are
a "billion laughs").
"""
from __future__ import annotations

import copy
import re
from typing import Any

from fmuloop.runner.frontend.loader import LineMap
from fmuloop.runner.frontend.safe_yaml import node_limit

NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
REF = re.compile(r"\$([A-Za-z_][A-Za-z0-9_]*)")
#: top-level sections where a $name inside a longer string is an error
STRICT = ("blocks", "simulation")
#: the longest chain of parameters referring to each other ($a: $b, $b: $c, ...)
MAX_CHAIN = 64


def substitute_parameters(data: Any, lm: LineMap) -> None:
    """Replace the ``$name`` references of ``data`` (a diagram tree) in place; the
    ``parameters`` section itself is left with its values resolved."""
    if not isinstance(data, dict):
        return
    params = data.get("parameters")
    if params is None:
        params = {}
    if not isinstance(params, dict):
        raise lm.error(("parameters",), "parameters: expects a mapping of names to values, "
                                        "e.g. {k: 7, alpha: 7}", "parameters")
    for name in params:
        if not isinstance(name, str) or not NAME.fullmatch(name):
            raise lm.error(("parameters", name), f"parameter name {name!r} must be an "
                                                 "identifier (letters, digits, _)", "parameters")
    resolved: dict[str, Any] = {}
    sizes: dict[str, int] = {}
    count = [0]
    limit = node_limit(len(data["blocks"]) if isinstance(data.get("blocks"), dict) else 0)

    def grow(n: int, path: tuple) -> None:
        """Count the values the substitution makes (as safe_yaml counts aliases)."""
        count[0] += n
        if count[0] > limit:
            raise lm.error(path, f"the $name parameters expand to more than {limit} values "
                                 "(parameters that multiply each other, a 'billion laughs')",
                           ".".join(map(str, path)))

    def size_of(name: str) -> int:
        if name not in sizes:
            stack, n = [resolved[name]], 0
            while stack:
                node = stack.pop()
                n += 1
                stack.extend(node.values() if isinstance(node, dict) else
                             node if isinstance(node, list) else ())
            sizes[name] = n
        return sizes[name]

    def value_of(name: str, path: tuple, chain: tuple) -> Any:
        if name in resolved:
            return resolved[name]
        if name not in params:
            have = ", ".join(f"${p}" for p in params) or "none (no 'parameters:' section)"
            raise lm.error(path, f"${name} is not defined; parameters: {have}",
                           ".".join(map(str, path)))
        if name in chain:
            loop = " -> ".join(f"${p}" for p in chain[chain.index(name):] + (name,))
            raise lm.error(("parameters", name), f"parameters refer to each other in a cycle: "
                                                 f"{loop}", "parameters")
        if len(chain) >= MAX_CHAIN:
            raise lm.error(("parameters", name), f"parameters refer to each other more than "
                                                 f"{MAX_CHAIN} deep (${chain[0]} -> ${chain[1]} "
                                                 f"-> ... -> ${name}); write a value in one",
                           "parameters")
        resolved[name] = walk(params[name], ("parameters", name), chain + (name,), True)
        return resolved[name]

    def walk(node: Any, path: tuple, chain: tuple, strict: bool) -> Any:
        grow(1, path)
        if isinstance(node, dict):
            return {k: walk(v, path + (k,), chain, strict) for k, v in node.items()}
        if isinstance(node, list):
            return [walk(v, path + (i,), chain, strict) for i, v in enumerate(node)]
        if isinstance(node, str) and "$" in node:
            m = REF.fullmatch(node.strip())
            if m:
                value = value_of(m.group(1), path, chain)
                grow(size_of(m.group(1)), path)
                return copy.deepcopy(value)
            if strict and (m := REF.search(node)):
                raise lm.error(path, f"{node!r}: ${m.group(1)} must be the whole value (a "
                                     "parameter is a value, not text to splice; write the "
                                     "expression into the parameter)", ".".join(map(str, path)))
        return node

    try:
        for key in list(data):
            if key not in ("parameters", "description"):
                data[key] = walk(data[key], (key,), (), key in STRICT)
        if params:
            data["parameters"] = {name: value_of(name, ("parameters", name), ())
                                  for name in params}
    except RecursionError as err:        # deep values along a long chain of references
        raise lm.error(("parameters",), "the $name parameters nest too deeply (values nested "
                                        "in values along a chain of references)",
                       "parameters") from err
