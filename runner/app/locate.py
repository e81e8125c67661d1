"""Messages of the layers that know no files, written at the diagram's file:line.

The engine raises ``PlanError`` and warns ``PlanWarning`` at a path of the diagram's tree
(``runner/engine/places.py``); a block warns ``ParameterWarning`` naming its parameter. The
compile step and the block construction turn them into ``DiagramError`` / ``DiagramWarning``
located by the diagram's ``LineMap``.
"""
from __future__ import annotations

import warnings

from fmuloop.errors import DiagramError, DiagramWarning, ParameterWarning
from fmuloop.runner.engine.places import LineOf, PlanError, PlanWarning, SetAt
from fmuloop.runner.frontend.loader import LineMap


def _place(lm: LineMap, part) -> str:
    if isinstance(part, LineOf):
        return str(lm.line(part.path))
    if isinstance(part, SetAt):
        if part.path not in lm.lines:
            return "its default"
        f = lm.file_of(part.path)
        return f"line {lm.lines[part.path]}" if f == lm.file else f"{f}:{lm.lines[part.path]}"
    return part


def located_text(lm: LineMap, parts) -> str:
    """The message of ``parts`` with every place written out."""
    return "".join(_place(lm, p) for p in parts)


def plan_error(lm: LineMap, file: str | None, err: PlanError) -> DiagramError:
    """``err`` at its file:line (``file`` when it names no path)."""
    text = located_text(lm, err.parts)
    if err.path is None:
        return DiagramError(text, file)
    at = err.path if err.fallback is None or err.path in lm.lines else err.fallback
    return lm.error(at, text, err.where)


class WarningsAtLines(warnings.catch_warnings):
    """Re-issue the warnings raised inside as ``DiagramWarning``s at their file:line: a
    ``PlanWarning`` at its path, a ``ParameterWarning`` of block ``name`` at the parameter's
    path (``param_path(param)``); other warnings pass through unchanged."""

    def __init__(self, lm: LineMap, name: str | None = None, param_path=None):
        super().__init__(record=True)
        self.lm, self.name, self.param_path = lm, name, param_path

    def __enter__(self):
        self.caught = super().__enter__()
        warnings.simplefilter("always")
        return self.caught

    def __exit__(self, *exc):
        super().__exit__(*exc)
        lm = self.lm
        for w in self.caught:
            m = w.message
            if isinstance(m, PlanWarning):
                warnings.warn(DiagramWarning(located_text(lm, m.parts), lm.file_of(m.path),
                                             lm.line(m.path)), stacklevel=3)
            elif isinstance(m, ParameterWarning) and self.param_path is not None:
                path = self.param_path(m.param)
                warnings.warn(DiagramWarning(m.msg, lm.file_of(path), lm.line(path),
                                             f"block {self.name!r} parameter {m.param!r}"),
                              stacklevel=3)
            else:
                warnings.warn_explicit(m, w.category, w.filename, w.lineno, source=w.source)
        return False
