"""The simulation settings of an imported system, chosen where the file leaves them open, and
the reason for each written into the diagram's header.

* start time: the file's (SSD DefaultExperiment ``startTime``, OSP ``StartTime``), else 0;
* stop time: ``--stop-time``, else the file's (``stopTime``, OSP ``EndTime``), else start + 1 s;
* communication step: ``--step``, else the file's (``osp:FixedStepAlgorithm baseStepSize``,
  OMSimulator's ``oms:FixedStepMaster stepSize``, OSP ``BaseStepSize``), else the one default
  step all the components' FMUs agree on; otherwise the import asks for ``--step``;
* a component's own step (OSP ``stepSize``, ``osp:StepSizeHint``) becomes its block's
  ``step:``, a whole number of communication steps as libcosim makes it:
  ``max(1, floor(hint / step))`` steps, with a note when that differs from the hint.
"""
from __future__ import annotations

import math

from .flat import FlatSystem
from .xmlsafe import SSPError


def _g(x: float) -> str:
    return f"{x:.12g}"


def settings(flat: FlatSystem, label: str, start: float | None, stop: float | None,
             file_step: tuple[float, str] | None, step: float | None,
             stop_time: float | None, stop_from: str, no_stop: str) -> None:
    """Fill ``flat``'s times and step (and their reasons, for the header) from the file's
    values and the command line's. ``file_step`` is the file's step and where it comes from;
    ``stop_from`` says where a stop time of the file comes from, ``no_stop`` why there is
    none; ``label`` names the file in messages."""
    flat.start_time = float(start) if start is not None else 0.0
    if stop_time is not None:
        flat.stop_time, flat.why_stop = float(stop_time), "--stop-time"
    elif stop is not None:
        flat.stop_time, flat.why_stop = float(stop), stop_from
    else:
        flat.stop_time = flat.start_time + 1.0
        flat.why_stop = f"start + 1 s, as {no_stop} (--stop-time changes it)"
    if step is not None:
        flat.step, flat.why_step = float(step), "--step"
    elif file_step is not None:
        flat.step, flat.why_step = float(file_step[0]), file_step[1]
    else:
        flat.step, flat.why_step = _fmu_step(flat, label)
    if not (math.isfinite(flat.step) and flat.step > 0):
        raise SSPError(f"{label}: the communication step {flat.step!r} ({flat.why_step}) must "
                       "be a positive number of seconds")
    flat.why_step += f" ({_g(flat.step)} s)"


def _fmu_step(flat: FlatSystem, label: str) -> tuple[float, str]:
    steps = {}
    for c in flat.components:
        de = c.md.defaultExperiment
        if de is not None and de.stepSize is not None:
            steps[c.label] = float(de.stepSize)
    if not steps:
        raise SSPError(f"{label}: give --step: SSP does not fix the communication step, the "
                       "file has no step annotation (osp:FixedStepAlgorithm, "
                       "oms:FixedStepMaster) and no component's FMU has a default step")
    if len({round(s, 15) for s in steps.values()}) > 1:
        raise SSPError(f"{label}: give --step: SSP does not fix the communication step and the "
                       "components' FMUs have different default steps ("
                       + ", ".join(f"{k}: {_g(v)} s" for k, v in steps.items()) + ")")
    return next(iter(steps.values())), "the default step of the components' FMUs"


def component_steps(flat: FlatSystem, hints: dict[str, float]) -> None:
    """Each component's own step from its hint (``{block name: s}``), as libcosim's
    fixed-step algorithm takes it: a whole number of communication steps, at least one."""
    for c in flat.components:
        hint = hints.get(c.name)
        if hint is None:
            continue
        if c.kind != "cs":
            flat.notes.append(f"component {c.label!r}: its step {_g(hint)} s is ignored; it "
                              "runs as model exchange, integrated at the communication step")
            continue
        k = max(1, math.floor(hint / flat.step * (1 + 1e-12)))
        if abs(k * flat.step - hint) > 1e-12 * max(hint, flat.step):
            flat.notes.append(f"component {c.label!r}: its step {_g(hint)} s is not a whole "
                              f"number of communication steps of {_g(flat.step)} s; it steps "
                              f"every {k} of them ({_g(k * flat.step)} s), as libcosim does")
        if k > 1:
            c.step = k * flat.step
