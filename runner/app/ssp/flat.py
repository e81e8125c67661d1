"""A system as the diagram writer takes it, whichever file it came from (an SSD or an OSP
system structure): FMU components with their start values and steps, and *feeds*: each FMU
input (or a logged probe) is fed by a sum of terms, each term an FMU output or a constant
through an affine map (a LinearTransformation, a unit conversion, or both composed).
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field

from .units import Affine

_BAD = re.compile(r"[^A-Za-z0-9_]")


def block_name(text: str) -> str:
    """An ASCII identifier for a diagram block or port from any text (``robot a`` ->
    ``robot_a``, ``1x`` -> ``_1x``); distinct texts may meet, so callers check collisions."""
    name = _BAD.sub("_", text)
    return name if name and not name[0].isdigit() else f"_{name}"


@dataclass
class FMUComponent:
    """One FMU of the system, as an ``fmu`` block."""

    name: str                  # the block name (unique in the diagram)
    label: str                 # its name in the system file (``sub.controller``)
    source: str                # the FMU's name inside the container
    file: str                  # its file name next to the diagram
    where: str                 # "file line N" of its element
    kind: str = "cs"
    md: object = None
    start: dict = field(default_factory=dict)
    step: float | None = None
    log_all: bool = False      # the file lists no connectors: log every output
    validate: bool = True      # False: its modelDescription breaks fmpy's rules, run anyway


@dataclass(frozen=True)
class Port:
    """A variable of a component (by block name)."""

    block: str
    var: str


@dataclass(frozen=True)
class Const:
    """A constant source (a system input held at its value), a ``constant`` block."""

    name: str
    value: float
    label: str


@dataclass
class Term:
    src: Port | Const
    affine: Affine = Affine()


@dataclass
class Feed:
    """``dst`` (an FMU input; None: a probe that is only logged, named ``name``) receives the
    sum of its ``terms``; ``label`` names it in messages and ``name`` its helper blocks."""

    dst: Port | None
    terms: list[Term]
    name: str
    label: str


@dataclass
class FlatSystem:
    title: str                 # "SSP system 'x' from y.ssp" for the description
    components: list[FMUComponent]
    feeds: list[Feed]
    log: list[Port] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    start_time: float = 0.0
    stop_time: float | None = None
    step: float | None = None
    #: where the stop time and the step came from, for the diagram's header
    why_stop: str = ""
    why_step: str = ""
