"""The diagram schema (pydantic); json_schema.py exports it as JSON Schema (``fmuloop schema``).

Top level: ``simulation``, ``blocks``, ``connections``, ``log``, ``metrics``, ``tables``,
``plots``, ``parameters`` (values used as ``$name``, substituted before validation) and a free
``description``. Each block's ``params`` are checked against the
keyword-only signature of its class; the JSON Schema lists them per block type so an editor
can complete them.
"""
from __future__ import annotations

from typing import Annotated, Any, Literal, Optional

from pydantic import (BaseModel, ConfigDict, Field, FiniteFloat, PositiveInt, ValidationError,
                      field_validator)

from fmuloop.runner.engine.solvers.registry import SOLVERS
from fmuloop.runner.frontend.loader import LineMap
from fmuloop.runner.results.metrics import KINDS


#: a finite number > 0 (pydantic's PositiveFloat lets inf through)
PositiveFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
#: scipy raises an rtol below 100 eps = 2.2e-14 to that, with a warning
MIN_RTOL = 1e-13
#: below this atol scipy's error norms overflow or its steps vanish (LSODA never returns)
MIN_ATOL = 1e-100
#: default ceiling on the number of steps of a run (simulation.max_steps)
MAX_STEPS = 10_000_000
#: default memory budget of a diagram's arrays in MB (simulation.max_memory_mb)
MAX_MEMORY_MB = 2048.0


def _one_of(value: str, known, what: str) -> str:
    if value not in known:
        raise ValueError(f"unknown {what} {value!r}; expected one of {', '.join(known)}")
    return value


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class AlgebraicLoopsSpec(_Strict):
    """How algebraic loops (direct-feedthrough cycles) are solved at every evaluation point."""

    tolerance: PositiveFloat = Field(1e-10, description="converged when every tear variable z "
                                     "agrees with the value the loop computes from it: "
                                     "|g(z) - z| <= tolerance * max(1, |z|)")
    max_iterations: PositiveInt = Field(50, description="Newton (then damped fixed-point) "
                                        "iterations per evaluation point before the run fails")
    tear: list[str] = Field(default_factory=list, description="output ports to tear the loops "
                            "at (block.port); the rest are chosen automatically")


class SimulationSpec(_Strict):
    """Simulation settings."""

    stop_time: FiniteFloat = Field(description="end time (s), >= start_time; equal to it: "
                                               "build and start everything, simulate nothing")
    start_time: FiniteFloat = 0.0
    step: PositiveFloat = Field(1e-3, description="fixed step, or communication/output step for "
                                                  "variable-step solvers (s)")
    solver: str = Field("rk4", description="euler | rk4 (fixed step) or a scipy solve_ivp "
                                           "method (RK45, DOP853, Radau, BDF, LSODA, ...)")
    seed: int = Field(0, description="seed of every random number in the run (weights, noise)")
    log_interval: PositiveInt = Field(1, description="log every n-th step")
    rtol: FiniteFloat = Field(1e-6, description="relative tolerance of variable-step "
                                                "solvers, in [1e-13, 1)")
    atol: FiniteFloat = Field(1e-9, description="absolute tolerance of variable-step solvers, "
                                                ">= 1e-100")
    max_step: Optional[PositiveFloat] = None
    format: Literal["csv", "npz", "mat"] = Field("csv", description="signal file format")
    backend: Literal["interpreted", "compiled"] = Field(
        "interpreted", description="interpreted (Python) or compiled (numba machine code, "
        "cached by diagram structure; falls back to interpreted, saying why, for a block "
        "without kernels or a variable-step solver)")
    wall_timeout: Optional[PositiveFloat] = Field(
        None, description="wall-clock limit of the run (s): a run exceeding it (e.g. an FMU "
                          "call that never returns) is stopped, what it flushed is published, "
                          "status timeout; --timeout overrides it")
    max_steps: PositiveInt = Field(MAX_STEPS, description="refuse runs of more steps than "
                                   "this (a typo in step or stop_time cannot start a year-long run)")
    max_memory_mb: PositiveFloat = Field(MAX_MEMORY_MB, description="memory budget (MB) of "
                                         "the arrays of blocks, signals and states")
    algebraic_loops: AlgebraicLoopsSpec = Field(default_factory=AlgebraicLoopsSpec)
    coupling: Literal["one_step", "iterative"] = Field(
        "one_step", description="co-simulation FMUs: one_step (each communication step once, "
        "inputs held) or iterative (each step repeated from the saved FMU states until the "
        "exchanged values agree; needs canGetAndSetFMUstate)")
    coupling_tolerance: PositiveFloat = Field(1e-8, description="iterative coupling: converged "
                                              "when the exchanged values change by at most "
                                              "this * max(1, |value|) between iterations")
    coupling_max_iterations: PositiveInt = Field(20, description="iterative coupling: "
                                                 "iterations per communication step at most; "
                                                 "a step that stalls above the tolerance keeps "
                                                 "its best iterate (counted in run.json)")
    coupling_order: Literal[1, 2, 3] = Field(
        1, description="iterative coupling: degree of the polynomial in time that carries the "
        "iterated FMUs' outputs (and interpolated inputs) through a communication step: 1 the "
        "line from t_n to t_n+1; 2 and 3 also pass through the values at t_n-1 (and t_n-2), "
        "for smooth signals a coupling error of order h^(p+1) instead of h^2")

    @field_validator("solver")
    @classmethod
    def _known_solver(cls, v: str) -> str:
        return _one_of(v, SOLVERS, "solver")

    @field_validator("rtol")
    @classmethod
    def _rtol(cls, v: float) -> float:
        if not MIN_RTOL <= v < 1.0:
            raise ValueError(f"rtol {v:g} must be in [{MIN_RTOL:g}, 1): scipy cannot reach a "
                             "smaller one, 1 or more is no accuracy at all")
        return v

    @field_validator("atol")
    @classmethod
    def _atol(cls, v: float) -> float:
        if not v >= MIN_ATOL:
            raise ValueError(f"atol {v:g} must be at least {MIN_ATOL:g}: scipy's error norms "
                             "overflow (or its steps vanish) below it")
        return v


class BlockSpec(BaseModel):
    """One block instance; a block type may take more keys (its class's ``yaml_keys``)."""

    model_config = ConfigDict(extra="allow")
    type: str = Field(description="block type (see `fmuloop blocks`)")
    params: dict[str, Any] = Field(default_factory=dict)


class MetricSpec(_Strict):
    kind: str = Field(description="what is computed (see results/metrics.py KINDS)")
    signal: str = Field(description="signal reference block.port[i:j]")
    reference: Optional[str] = Field(None, description="subtracted from signal")
    window: Optional[tuple[FiniteFloat, FiniteFloat]] = Field(None, description="[t0, t1] in s")
    scale: FiniteFloat = Field(1.0, description="multiplies the result (e.g. 57.2958 for deg)")

    @field_validator("kind")
    @classmethod
    def _known_kind(cls, v: str) -> str:
        return _one_of(v, KINDS, "metric kind")


class PanelSpec(_Strict):
    signals: list[str]
    reference: Optional[list[str]] = None
    kind: Literal["time", "spectrum"] = "time"
    ylabel: str = ""
    xlabel: Optional[str] = None
    title: str = ""
    labels: Optional[list[str]] = None
    window: Optional[tuple[FiniteFloat, FiniteFloat]] = None
    scale: FiniteFloat = 1.0
    yscale: Optional[Literal["linear", "log"]] = Field(None, description="default linear "
                                                       "(time), log (spectrum)")
    fmax: Optional[PositiveFloat] = Field(None, description="spectrum: highest frequency (Hz)")


class PlotSpec(_Strict):
    file: str
    title: str = ""
    panels: list[PanelSpec]


class TableSpec(_Strict):
    title: str = ""
    rows: dict[str, str]
    columns: dict[str, str]
    reference: dict[str, list[float]] = Field(
        default_factory=dict, description="published numbers per row label, one per column; "
                                          "printed under the row")
    reference_label: str = Field("paper", description="name of the reference rows")


class DiagramSpec(_Strict):
    """A block diagram: blocks, wires, and what to record."""

    description: str = ""
    parameters: dict[str, Any] = Field(default_factory=dict, description="values written once "
                                       "and used as $name anywhere in the diagram")
    simulation: SimulationSpec
    blocks: dict[str, BlockSpec]
    connections: list[str] = Field(default_factory=list)
    log: list[str] = Field(default_factory=list)
    metrics: dict[str, MetricSpec] = Field(default_factory=dict)
    tables: list[TableSpec] = Field(default_factory=list)
    plots: list[PlotSpec] = Field(default_factory=list)


def validate_spec(data: Any, lm: LineMap) -> DiagramSpec:
    """Validate the raw YAML tree; the first error becomes a ``DiagramError`` at its line."""
    if not isinstance(data, dict):
        raise lm.error((), "a diagram must be a mapping with 'simulation', 'blocks' and "
                           "'connections'")
    try:
        return DiagramSpec.model_validate(data)
    except ValidationError as err:
        e = err.errors()[0]
        loc = tuple(e["loc"])
        where = ".".join(str(p) for p in loc)
        msg = e["msg"]
        if e["type"] == "extra_forbidden":
            msg = f"unknown key {loc[-1]!r}"
        elif e["type"] == "missing":
            msg = f"missing required key {loc[-1]!r}"
        elif e["type"] == "literal_error":
            msg = f"{e['msg']} (got {e.get('input')!r})"
        elif e["type"] == "value_error":
            msg = str(e["ctx"]["error"]) if "ctx" in e else msg
        elif isinstance(e.get("input"), (int, float, str)) and not isinstance(e["input"], bool):
            msg = f"{msg} (got {e['input']!r})"
        more = f" (and {err.error_count() - 1} more problems)" if err.error_count() > 1 else ""
        raise lm.error(loc, msg + more, where) from err
