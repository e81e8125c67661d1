"""A diagram as the front end delivers it: read (a file with its ``extends:`` chain, a text or a
dict), ``--set`` overrides applied, ``$name`` parameters substituted, validated against the
schema, simulation times checked. ``Diagram.set`` makes the same diagram with more overrides
(from the tree as read, so ``parameters.k`` still reaches every ``$k``).

Nothing is constructed here; :func:`fmuloop.runner.app.compile.compile_diagram` turns a
``Diagram`` into blocks and a runnable plan.
"""
from __future__ import annotations

import copy
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fmuloop.errors import DiagramError
from fmuloop.runner.engine.grid import whole_steps
from fmuloop.runner.frontend.loader import (LineMap, _short, apply_override, as_overrides,
                                            load_yaml, merge_extends, plain_data,
                                            read_diagram_file)
from fmuloop.runner.frontend.parameters import substitute_parameters
from fmuloop.runner.frontend.schema import DiagramSpec, validate_spec


@dataclass
class Diagram:
    """A validated diagram: its spec, the resolved raw tree, and where it came from."""

    spec: DiagramSpec
    data: dict
    lines: LineMap
    file: str | None
    base_dir: Path
    #: the tree as read (``extends:`` merged), before the overrides and ``$name`` substitution
    source: Any = field(default=None, repr=False, compare=False)
    #: the ``--set`` texts applied to ``source``, in order
    overrides: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        return Path(self.file).stem if self.file else "diagram"

    def set(self, overrides: Any, value: Any = ..., /) -> "Diagram":
        """This diagram with more overrides, checked as ``--set`` is: ``d.set(path, value)``,
        ``d.set({path: value, ...})`` (Python values, NumPy arrays too) or
        ``d.set("path=value")`` (a ``--set`` text, YAML). A new ``Diagram`` (of the same
        class); ``d`` is unchanged."""
        if value is not ...:
            if not isinstance(overrides, str):
                raise DiagramError(f"--set {overrides!r}: a path is a text such as "
                                   "blocks.ctrl.params.kp")
            overrides = {overrides: value}
        if self.source is None:
            raise DiagramError("this Diagram keeps no source tree to apply overrides to")
        return _finish(copy.deepcopy(self.source), self.lines,
                       self.overrides + tuple(as_overrides(overrides)), self.file,
                       self.base_dir, type(self))


def load_diagram(source: str | Path | dict, overrides: list[str] | tuple = ()) -> Diagram:
    """Read (a file path or an already-parsed dict), apply ``--set`` overrides, substitute the
    ``$name`` parameters, validate."""
    if isinstance(source, dict):
        data, lm = plain_data(source, "diagram"), LineMap(None)
        file, base = None, Path.cwd()
    elif isinstance(source, (str, os.PathLike)):
        data, lm = _read_with_extends(Path(source), ())
        file, base = str(source), _folder_of(Path(source))
    else:
        raise DiagramError(f"expected the path of a diagram file or a dict of its tree, got "
                           f"{type(source).__name__} {_short(source)}")
    return _finish(data, lm, overrides, file, base)


def load_text(text: str, file: str = "<text>", overrides=()) -> Diagram:
    """A diagram from YAML ``text`` (``file`` names it in messages; paths resolve from cwd)."""
    data, lm = load_yaml(text, file)
    return _finish(data, lm, overrides, file, Path.cwd())


def _finish(data: Any, lm: LineMap, overrides, file: str | None, base: Path,
            cls: type = Diagram) -> Diagram:
    source = copy.deepcopy(data) if isinstance(data, dict) else None
    overrides = tuple(overrides)
    for ov in overrides:
        if not isinstance(data, dict):
            break
        apply_override(data, ov, lm)
    substitute_parameters(data, lm)
    spec = validate_spec(data, lm)
    check_simulation(spec, lm)
    return cls(spec, data, lm, file, base, source, overrides)


#: diagram files in one ``extends:`` chain (the diagram itself included)
MAX_EXTENDS = 32


def _folder_of(path: Path) -> Path:
    try:
        return path.resolve().parent
    except (OSError, RuntimeError):
        return path.absolute().parent


def _read_with_extends(path: Path, chain: tuple) -> tuple[Any, LineMap]:
    """Read a diagram and, if it says ``extends: OTHER.yaml`` (relative to itself), merge it
    over its parent (see ``loader.merge_extends``); a chain of more than ``MAX_EXTENDS``
    files is refused."""
    data, lm = read_diagram_file(path)
    if not isinstance(data, dict) or "extends" not in data:
        return data, lm
    ref = data["extends"]
    if not isinstance(ref, str):
        raise lm.error(("extends",), "extends: expects the path of another diagram file")
    if len(chain) + 1 >= MAX_EXTENDS:
        raise lm.error(("extends",), f"extends: a chain of more than {MAX_EXTENDS} diagram "
                                     "files (a diagram extends one that extends another ...); "
                                     "merge some of them")
    parent_path = (path.parent / ref)
    key = str(_resolved(parent_path))
    if key in chain or str(_resolved(path)) == key:
        raise lm.error(("extends",), f"extends: {ref!r} makes a cycle of diagrams")
    try:
        parent, plm = _read_with_extends(parent_path, chain + (str(_resolved(path)),))
    except DiagramError as err:
        if err.file == str(parent_path) and err.line is None:
            raise lm.error(("extends",), f"extends: {ref!r}: {err.msg}") from err
        raise
    if not isinstance(parent, dict):
        raise lm.error(("extends",), f"extends: {ref!r} is not a diagram mapping")
    return merge_extends(data, lm, parent, plm), lm


def _resolved(path: Path) -> Path:
    try:
        return path.resolve()
    except (OSError, RuntimeError):       # a path too long, a loop of links
        return path.absolute()


def check_simulation(spec: DiagramSpec, lm: LineMap) -> None:
    """start_time <= stop_time, a whole number of steps between them, at most ``max_steps``.

    ``stop_time == start_time`` is a run of zero steps: everything is built, checked and
    started, nothing is simulated (see ``RunSession``)."""
    sim = spec.simulation
    span = sim.stop_time - sim.start_time
    if span < 0:
        raise lm.error(("simulation", "stop_time"), f"stop_time {sim.stop_time:g} must not be "
                       f"before start_time {sim.start_time:g}", "simulation.stop_time")
    n = span / sim.step
    if not math.isfinite(n) or n > sim.max_steps:
        raise lm.error(("simulation", "step"), f"a run from {sim.start_time:g} to "
                       f"{sim.stop_time:g} s in steps of {sim.step:g} s takes {n:.3g} steps, "
                       f"more than simulation.max_steps = {sim.max_steps}; choose a larger "
                       "step or raise max_steps", "simulation.step")
    if whole_steps(span, sim.step) is None:
        raise lm.error(("simulation", "stop_time"), f"stop_time - start_time = {span:g} s is "
                       f"not a whole number of steps of {sim.step:g} s", "simulation.stop_time")
