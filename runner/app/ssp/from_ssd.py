"""An SSD (read by ``ssd.py``) as a ``FlatSystem``: its components (planned before anything is
written, completed once their FMUs are staged), their start values from the parameter
bindings (``bindings.py``), the feeds of the flattened connections (``flatten.py``) and the
simulation settings (``experiment.py``).
"""
from __future__ import annotations

from pathlib import PurePosixPath

from fmuloop.fmus.description import kinds_offered
from .bindings import assignments, start_values
from .container import Container
from .experiment import component_steps, settings
from .flat import FlatSystem, FMUComponent, block_name
from .flatten import flatten
from .ssd import SystemDescription, components
from .units import fmu_units
from .xmlsafe import SSPError


def plan(sd: SystemDescription) -> list[FMUComponent]:
    """One ``FMUComponent`` per SSD component, named by its path (``sub__gain``)."""
    out = [FMUComponent(block_name("__".join(c.path)), ".".join(c.path), c.source,
                        PurePosixPath(c.source).name, sd.doc.at(c.el))
           for c in components(sd.root)]
    if not out:
        raise SSPError(f"{sd.doc.file}: the system has no FMU component; there is nothing to "
                       "simulate")
    return out


def _kind(sd: SystemDescription, comp, element) -> str:
    offered = kinds_offered(comp.md)
    impl = element.implementation
    want = {"ModelExchange": "me", "CoSimulation": "cs"}.get(impl)
    if want is not None and want not in offered:
        raise sd.doc.error(element.el, f"asks for implementation {impl!r}, which "
                                       f"{comp.file} does not offer")
    if want is None and impl != "any":
        raise sd.doc.error(element.el, f"implementation={impl!r}: expected any, "
                                       "ModelExchange or CoSimulation")
    return want or ("cs" if "cs" in offered else "me")


def complete(sd: SystemDescription, container: Container, planned: list[FMUComponent],
             step: float | None, stop_time: float | None) -> FlatSystem:
    """The flat system, the planned components' ``md`` filled in by the caller."""
    elements = {tuple(c.path): c for c in components(sd.root)}
    comps = {path: comp for path, comp in zip(elements, planned)}
    notes: list[str] = []
    variables = {p: {v.name: v for v in c.md.modelVariables} for p, c in comps.items()}
    for path, comp in comps.items():
        comp.kind = _kind(sd, comp, elements[path])
    won = assignments(sd, container, variables, notes)
    starts = start_values(won, variables, {p: {**sd.units, **fmu_units(c.md)}
                                           for p, c in comps.items()}, notes)
    for path, values in starts.items():
        comps[path].start.update(values)
    feeds, log = flatten(sd, comps, won, notes)
    name = sd.name or sd.root.name
    flat = FlatSystem(f"SSP system {name!r} of {container.label}", planned, feeds, log, notes)
    file_step = (sd.step.value, f"the file's {sd.step.where}") if sd.step is not None else None
    settings(flat, sd.doc.file, sd.start_time, sd.stop_time, file_step, step, stop_time,
             "the file's DefaultExperiment stopTime",
             "the file's DefaultExperiment gives no stopTime" if sd.has_experiment else
             "the file has no DefaultExperiment")
    component_steps(flat, {comps[p].name: e.step_hint for p, e in elements.items()
                           if e.step_hint is not None})
    return flat
