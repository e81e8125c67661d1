"""``open_fmu``: the ``FMUInstance`` of an FMU, of the class for its FMI version (``fmi2.py``,
``fmi3.py``) and kind (``model_exchange.py``, ``co_simulation.py``)::

    with open_fmu(path, kind="cs", name="plant") as fmu:      # extract + load + instantiate
        fmu.initialize({"p1": 3.5}, t0=0.0)    # setupExperiment, start values, init mode, exit

A free function over the version modules, so that ``adapter.py`` (their base) imports none of
its subclasses.
"""
from __future__ import annotations

from pathlib import Path

from . import fmi2, fmi3
from .adapter import FMUInstance, resolve_kind
from .description import read_description


def open_fmu(path, kind: str | None = None, name: str = "fmu",
             model_description=None) -> FMUInstance:
    """An unopened instance of the FMU at ``path`` as ``kind`` (``"me"``, ``"cs"``, or None:
    what the FMU offers, ME first); ``FMUError`` naming ``name`` if it cannot be that."""
    md = model_description if model_description is not None else read_description(path, name)
    k = resolve_kind(md, kind, Path(path), name)
    cls = (fmi3 if md.fmiVersion == "3.0" else fmi2).CLASSES[k]
    return cls(path, kind=k, name=name, model_description=md)
