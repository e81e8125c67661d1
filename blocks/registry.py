"""The block registry: importing the family modules registers their classes by ``type_name``.

Block families outside this package register themselves as entry points of the group
``fmuloop.blocks``, each naming a module to import (the FMU layer registers its ``fmu`` block
so, in ``pyproject.toml``); this package names none of them.
"""
from __future__ import annotations

import importlib
from importlib import metadata

from .base import REGISTRY, Block

#: family modules, imported on first use so ``import fmuloop.blocks`` stays cheap
FAMILIES = (
    "fmuloop.blocks.plants",
    "fmuloop.blocks.sources",
    "fmuloop.blocks.mathops",
    "fmuloop.blocks.functions",
    "fmuloop.blocks.linear",
    "fmuloop.blocks.lti",
    "fmuloop.blocks.sinks",
    "fmuloop.blocks.controllers",
    "fmuloop.blocks.identifiers",
    "fmuloop.blocks.filters",
    "fmuloop.blocks.observers",
    "fmuloop.blocks.baseline_observers",
    "fmuloop.blocks.estimators",
    "fmuloop.blocks.noise",
    "fmuloop.blocks.encoders",
    "fmuloop.blocks.ofb_observers",
    "fmuloop.blocks.ofb_controllers",
    "fmuloop.blocks.baseline_controllers",
    "fmuloop.blocks.delays",
    "fmuloop.blocks.external",
    "fmuloop.blocks.predictors",
    "fmuloop.blocks.delay_controllers",
    "fmuloop.blocks.delay_observers",
)
#: entry-point group of block modules of other packages
ENTRY_POINT_GROUP = "fmuloop.blocks"

_loaded = False


def all_block_types() -> dict[str, type[Block]]:
    """Every registered block type by its YAML ``type:`` name."""
    global _loaded
    if not _loaded:
        for mod in FAMILIES + plugin_modules():
            try:
                importlib.import_module(mod)
            except ModuleNotFoundError as err:
                if err.name != mod:
                    raise
        _loaded = True
    return dict(REGISTRY)


def plugin_modules() -> tuple[str, ...]:
    """The modules named by the ``fmuloop.blocks`` entry points of the installed packages."""
    return tuple(sorted({ep.value.split(":")[0]
                         for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}))
