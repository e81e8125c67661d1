"""What a run produced (``run_diagram``, a supervised run's parent)."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from fmuloop.errors import DiagramError
from fmuloop.runner.results.views import ResultViews, Signals

__all__ = ["RunResult"]


@dataclass
class RunResult(ResultViews):
    """What a run produced. ``t`` and ``signals`` (``{"block.port": (N, width)}``) are read
    on first access: a run written to disk keeps its memory flat unless they are asked for.
    ``to_pandas()``, ``plot(...)`` and ``figures()`` (results/views.py) draw on them."""

    load: Callable[[], tuple[np.ndarray, dict[str, np.ndarray]]]
    metrics: dict[str, Any]
    out_dir: Path | None = None
    files: list[Path] = field(default_factory=list)
    wall_time: float = 0.0
    steps: int = 0
    t_end: float = 0.0
    events: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    #: {t, block, message} when a block (an FMU) ended the run early, else None
    terminated: dict | None = None
    #: the backend that ran it: {"backend": ..., and for compiled "cache", "prepare_s", "key"}
    backend: dict = field(default_factory=dict)
    #: with ``profile=True``: the ``Profile`` of the run (fmuloop.runner.engine.profile)
    profile: Any = None
    #: what solving cost: ``algebraic_loops`` (per loop: tear, iterations, residual) and
    #: ``coupling`` (iterative coupling: iterations per step, final residual); as in run.json
    solve: dict = field(default_factory=dict)
    #: the logged columns ``block.port[i]`` (the columns of signals.csv)
    columns: list[str] = field(default_factory=list, repr=False)
    #: the diagram's checked ``plots:`` entries for ``figures()``: None after plots=False, the
    #: error of an in-memory run whose plots: do not fit its log (raised by ``figures()``)
    plots: list[dict] | DiagramError | None = field(default=None, repr=False)
    _data: tuple | None = field(default=None, repr=False)

    def _loaded(self) -> tuple:
        if self._data is None:
            t, signals = self.load()
            self._data = t, Signals(signals)
        return self._data

    @property
    def t(self) -> np.ndarray:
        return self._loaded()[0]

    @property
    def signals(self) -> dict[str, np.ndarray]:
        return self._loaded()[1]
