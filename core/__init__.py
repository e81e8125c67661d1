"""fmuloop: closed-loop control studies written as YAML block diagrams, with FMU plants.

The Python API (docs/guide.md, "Python API")::

    import fmuloop
    d = fmuloop.load("diagrams/pd_robot.yaml", {"simulation.stop_time": 2, "log": ["plant.q"]})
    res = d.run()                          # a RunResult; nothing written without out_dir
    res.t, res.signals["plant.q"], res.metrics, res.to_pandas(), res.figures()
    sys = fmuloop.linearize(d, inputs=["ctrl.q_d"], outputs=["plant.q"])

``load``, ``Diagram`` and ``RunResult`` come from ``fmuloop.runner.app.api``, ``linearize`` from
``fmuloop.runner.app.linearize``; they are imported on first use, so ``import fmuloop`` stays
cheap. The package root holds the error tree (``fmuloop.errors``); the block library is
``fmuloop.blocks``, the FMU layer ``fmuloop.fmus`` and the diagram runner ``fmuloop.runner``.
"""
from __future__ import annotations

import importlib

#: public name -> the module that defines it (imported on first access)
_LAZY = {"load": "fmuloop.runner.app.api", "Diagram": "fmuloop.runner.app.api",
         "RunResult": "fmuloop.runner.app.api", "linearize": "fmuloop.runner.app.linearize"}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'fmuloop' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
