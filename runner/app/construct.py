"""Blocks from their diagram spec: type lookup, parameters converted by kind
(:mod:`fmuloop.runner.frontend.params`), construction with errors at the parameter's line.

A block class names the block-level YAML keys it takes besides ``type``/``params`` in
``yaml_keys``; nothing here knows a block type by name.
"""
from __future__ import annotations

import difflib
import inspect
import re
import sys
from typing import Any

import numpy as np

from fmuloop.blocks.base import Block
from fmuloop.blocks.registry import all_block_types
from fmuloop.errors import DiagramError, FmuloopError, ParameterError
from fmuloop.runner.app.locate import WarningsAtLines
from fmuloop.runner.frontend.diagram import Diagram
from fmuloop.runner.frontend.params import convert, default_value, diagram_params
from fmuloop.runner.frontend.ports import NAME

_NAME = re.compile(rf"^{NAME}$", re.ASCII)


def _bad_number(value: Any, infinite_ok: bool) -> str | None:
    """What is wrong with the numbers in a parameter value (NaN, an infinity where none is
    allowed, an integer beyond float range), or None. Texts and booleans are not numbers."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return None
    if isinstance(value, int):
        return None if abs(value) <= sys.float_info.max else \
            f"holds an integer of {len(str(abs(value)))} digits, too large for a float"
    if isinstance(value, (float, np.floating)):
        a = np.asarray(value, dtype=float)
    elif isinstance(value, np.ndarray) and value.dtype.kind in "fiu":
        a = value
    elif isinstance(value, (list, tuple)):
        return next((b for b in (_bad_number(v, infinite_ok) for v in value) if b), None)
    elif isinstance(value, dict):
        return next((b for b in (_bad_number(v, infinite_ok) for v in value.values()) if b),
                    None)
    else:
        return None
    if np.isnan(a).any():
        return "is NaN (not a number)"
    if np.isinf(a).any() and not infinite_ok:
        return "must be finite, got an infinity (this parameter gives inf no meaning)"
    return None


def block_class(d: Diagram, name: str) -> type[Block]:
    """The class of block ``name``; an unknown type is an error at its line with the closest
    known types."""
    lm, bs = d.lines, d.spec.blocks[name]
    types = all_block_types()
    if not isinstance(name, str) or not _NAME.match(name):
        raise lm.error(("blocks", name), f"block name {name!r} must be an identifier (ASCII "
                       "letters, digits and _, not starting with a digit), so that "
                       "references block.port can name it")
    cls = types.get(bs.type)
    if cls is None:
        close = difflib.get_close_matches(bs.type, types, n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else \
            (f"; known types: {', '.join(sorted(types))} (types of other packages register as "
             "fmuloop.blocks entry points: reinstall a package whose types are missing)")
        raise lm.error(("blocks", name, "type"), f"unknown block type {bs.type!r}{hint}",
                       f"block {name!r}")
    return cls


def _given(d: Diagram, name: str, cls: type[Block]) -> dict[str, tuple[Any, tuple]]:
    """``{param: (YAML value, path)}`` from ``params`` and the class's ``yaml_keys``."""
    lm, bs = d.lines, d.spec.blocks[name]
    given = {k: (v, ("blocks", name, "params", k)) for k, v in bs.params.items()}
    for k, v in (bs.model_extra or {}).items():
        if k not in cls.yaml_keys:
            allowed = ", ".join(("type", "params") + tuple(cls.yaml_keys))
            raise lm.error(("blocks", name, k), f"unknown key {k!r} (a block of type "
                           f"{bs.type!r} takes {allowed})", f"block {name!r}")
        given[k] = (v, ("blocks", name, k))
    return given


def _kwargs(d: Diagram, name: str, cls: type[Block]) -> dict[str, Any]:
    lm, bs = d.lines, d.spec.blocks[name]
    sig = diagram_params(cls)
    kwargs = {}
    for k, (v, path) in _given(d, name, cls).items():
        if k not in sig:
            close = difflib.get_close_matches(k, sig, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise lm.error(path, f"unknown parameter {k!r} for block type {bs.type!r}{hint}; "
                                 f"parameters: {', '.join(sig) or 'none'}", f"block {name!r}")
        kwargs[k] = convert(sig[k], v, f"{name}.{k}", lm.file_of(path), lm.line(path))
        bad = _bad_number(kwargs[k], k in cls.infinite_params)
        if bad:
            raise lm.error(path, f"parameter {k!r} {bad}", f"block {name!r}")
    missing = [k for k, p in sig.items() if p.default is inspect.Parameter.empty
               and k not in kwargs]
    if missing:
        raise lm.error(("blocks", name), f"missing required parameter(s) {', '.join(missing)} "
                                         f"for block type {bs.type!r}", f"block {name!r}")
    for k, p in sig.items():
        if k not in kwargs:
            use, value = default_value(p, f"{name}.{k}")
            if use:
                kwargs[k] = value
    params = cls.parameters()
    if "base_dir" in params:
        kwargs["base_dir"] = str(d.base_dir)
    if "name" in params:
        kwargs["name"] = name
    return kwargs


def make_block(d: Diagram, name: str) -> Block:
    """Construct block ``name`` from its spec; errors name file, line, block and parameter."""
    lm = d.lines
    cls = block_class(d, name)
    kwargs = _kwargs(d, name, cls)
    try:
        blk = cls.__new__(cls)
        blk.name = name
        with WarningsAtLines(lm, name, lambda param: _param_path(cls, name, param)):
            blk.__init__(**kwargs)
        if getattr(blk, "uses_grid_step", False):      # delay lines: step + Assumption 6.2
            sim = d.spec.simulation
            blk.set_grid(sim.step, sim.start_time, sim.stop_time)
    except ParameterError as err:
        path = _param_path(cls, name, err.param)
        raise DiagramError(err.msg, lm.file_of(path), lm.line(path),
                           f"block {name!r} parameter {err.param!r}") from err
    except FmuloopError as err:
        raise DiagramError(str(err), lm.file_of(("blocks", name)), lm.line(("blocks", name)),
                           f"block {name!r}") from err
    except (ValueError, TypeError) as err:
        raise DiagramError(f"bad parameters for {d.spec.blocks[name].type!r}: {err}",
                           lm.file_of(("blocks", name)), lm.line(("blocks", name)),
                           f"block {name!r}") from err
    for port in (*blk.in_ports, *blk.out_ports):
        if not (isinstance(port, str) and _NAME.match(port)):
            raise lm.error(("blocks", name), f"port name {port!r} is not an identifier (ASCII "
                           "letters, digits and _)", f"block {name!r}")
    sim = d.spec.simulation
    if getattr(blk, "inherit_sample_period", False) and blk.sample_period is None:
        blk.sample_period = sim.step
    return blk


def _param_path(cls: type[Block], name: str, param: str) -> tuple:
    """Where parameter ``param`` of block ``name`` is in the diagram (a yaml_key or params)."""
    section = () if param in cls.yaml_keys else ("params",)
    return ("blocks", name) + section + (param,)
