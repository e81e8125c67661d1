"""The Python API: load a diagram, change it, run it, look at the results; the objects the
command line uses (``fmuloop run`` is ``load(...).run(out_dir)``)::

    import fmuloop
    d = fmuloop.load("diagrams/pd_robot.yaml", {"simulation.stop_time": 2,
                                                "log": ["plant.q", "ref.q"]})
    res = d.set("blocks.ctrl.params.kp", 30).run()          # nothing written without out_dir
    res.t, res.signals["plant.q"], res.metrics["q_final"]   # NumPy arrays, a dict
    res.to_pandas(), res.plot("plant.q", reference="ref.q"), res.figures()

Driving runs yourself (a tuner running one diagram under many parameter sets)::

    metrics = d.set({"blocks.ctrl.params.kp": kp}).run(plots=False).metrics

    with compile_diagram(d) as c:      # checked blocks, plan, master; stopped on exit
        c.start(); c.master.run()

Besides ``load``/``Diagram``, this module gathers the public names of the layers below it:
``load_diagram``/``load_text`` (frontend/diagram.py), ``make_block`` (app/construct.py),
``compile_diagram``/``check_diagram``/``build``/``parse_wires``/``resolve_ref``
(app/compile.py), ``run_diagram``/``RunSession`` (app/session.py), ``RunResult``
(app/result.py).
"""
from __future__ import annotations

from dataclasses import fields
from pathlib import Path
from typing import Any, Sequence

from fmuloop.runner.app.compile import (Compiled, build, check_diagram, compile_diagram,
                                        parse_wires, resolve_ref)
from fmuloop.runner.app.construct import make_block
from fmuloop.runner.app.result import RunResult
from fmuloop.runner.app.session import RunSession, run_diagram
from fmuloop.runner.frontend import diagram as _frontend
from fmuloop.runner.frontend.diagram import load_diagram, load_text
from fmuloop.runner.frontend.loader import as_overrides

__all__ = ["Compiled", "Diagram", "RunResult", "RunSession", "build", "check_diagram",
           "compile_diagram", "load", "load_diagram", "load_text", "make_block", "parse_wires",
           "resolve_ref", "run_diagram"]


class Diagram(_frontend.Diagram):
    """A loaded, checked diagram (``spec``, the resolved tree ``data``, ``file``), with what a
    notebook does with it: ``set`` overrides, ``run``, ``validate``, ``linearize``."""

    def run(self, out_dir: str | Path | None = None, *, plots: bool = True,
            progress: bool = False, profile: bool = False,
            timeout: float | None = None, existing: str = "replace") -> RunResult:
        """Run the diagram; with ``out_dir`` write what ``fmuloop run --out`` writes (signals,
        metrics, the resolved diagram, run.json, the plots), else nothing. ``plots=False``
        neither checks nor draws ``plots:`` (then ``figures()`` has none); ``profile=True``
        is ``--profile`` (``RunResult.profile``); ``timeout`` (s of wall time) is
        ``--timeout``: the run is supervised and stopped there (status ``timeout``);
        ``existing`` is ``--existing`` (the results of an earlier run in ``out_dir`` are
        replaced, or ``"refuse"``d)."""
        return run_diagram(self, out_dir, progress=progress, plots=plots, profile=profile,
                           timeout=timeout, existing=existing)

    def validate(self) -> "Diagram":
        """What ``fmuloop validate`` checks (blocks, wires, schedule, log, metrics, tables,
        plots; blocks started and stopped); returns the diagram, raises the first problem."""
        check_diagram(self)
        return self

    def linearize(self, inputs: Sequence[str], outputs: Sequence[str], **options: Any):
        """The ``control.StateSpace`` from the opened ``inputs`` to the ``outputs`` (the
        options of :func:`fmuloop.runner.app.linearize.linearize`: ``at``, ``dt``,
        ``nonsmooth``, ``rel_step``)."""
        from fmuloop.runner.app.linearize import linearize
        return linearize(self, inputs, outputs, **options)


def load(source: str | Path | dict, overrides: Any = None) -> Diagram:
    """A ``Diagram`` from a YAML file (its ``extends:`` chain merged; paths in it relative to
    it) or a dict of the same tree (paths relative to the working folder), with
    ``overrides`` applied as ``--set`` applies them: a mapping ``{path: value}`` of Python
    values, or texts ``"path=value"``. Errors are the command line's (``DiagramError`` naming
    file:line)."""
    d = load_diagram(source, as_overrides(overrides))
    return Diagram(**{f.name: getattr(d, f.name) for f in fields(d)})
