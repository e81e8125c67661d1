"""The ``fmu`` block: an FMU (FMI 2.0/3.0, model exchange or co-simulation) as a diagram block.

Importing this module registers the block type ``fmu``. The class is assembled from the
shared port mapping (``port_map.py``) and one kind class (``block_me.py``, ``block_cs.py``):
``FMUBlock.__init__`` maps the ports, then becomes ``FMUBlockME`` or ``FMUBlockCS`` (subclasses
of ``FMUBlock``), so the per-step methods carry no kind or version branch.
"""
from __future__ import annotations

from .block_cs import CoSimulationFMU
from .block_me import ModelExchangeFMU
from .port_map import FMUPortBlock


class FMUBlock(FMUPortBlock):
    """An FMU as a block: model exchange (states join the diagram's ODE) or co-simulation.

    Equations
    ---------
    ME: dx/dt = f(t, x, u) and y = g(t, x, u) from the FMU (fmi2GetDerivatives / fmi3Get
    ContinuousStateDerivatives, fmi2Get<Type> / fmi3Get<Type>); state events from the FMU's
    event indicators, time events from its next event time. CS: at each hit t_k = k*step the
    output is the FMU's output at t_k; ``update`` sets u(t_k) and calls doStep(t_k, step).

    Ports
    -----
    One input port per key of ``inputs`` and one output port per key of ``outputs``; a port
    gathers the listed scalar variables (or one FMI 3 array variable, keeping its shape) in list
    order (an output variable may appear in several output ports, an input variable in one
    input port); its unit is the variables' unit (distinct units joined by ``|``). Variables of
    every numeric FMI type are ports: FMI 2 Real, Integer, Boolean, Enumeration; FMI 3 Float32,
    Float64, Int8..Int64, UInt8..UInt64, Boolean, Enumeration (scalars and arrays). Signals stay
    float64: outputs are converted exactly (Boolean 0/1; 64-bit integers above 2^53 are rounded
    to the nearest float64), inputs are checked (whole numbers in range for integers, 0/1 for
    booleans, an item for enumerations, within the declared min/max). Without ``outputs``
    every numeric FMU output is a port of its own name; without ``inputs`` no input is wired
    (unmapped FMU inputs keep their start values).

    States
    ------
    x : (numberOfContinuousStates,) for kind ``me``, the FMU's continuous states in its order
    (units of the state variables); none for kind ``cs``.

    Parameters
    ----------
    path : str, the .fmu file, relative to the diagram's folder (``base_dir``).
    kind : ``me`` | ``cs``; default the first the FMU offers, ME first.
    inputs, outputs : {port: variable or [variables]}; inputs must have causality input,
        outputs causality output or local, of a numeric type (not String/Binary/Clock).
    start : {variable: value}, start values of parameters, inputs and states (initial exact or
        approx, not constant) of any type: numbers, true/false, an enumeration's value or item
        name, text for a String, a hex string for a Binary; arrays as lists.
    step : s, positive; the communication step of kind ``cs`` (default ``simulation.step``),
        constant: never shortened, no step past the stop time.
    tolerance : relative tolerance in (0, 1) handed to the FMU (fmi2SetupExperiment /
        fmi3EnterInitializationMode, both kinds); default the FMU's DefaultExperiment
        tolerance, else none (toleranceDefined false).
    validate : bool, default true: a model description that breaks a rule fmpy checks is
        refused, naming the problems; false runs it with one warning that lists them.
    interpolate_inputs : bool, kind ``cs``: the inputs move linearly over each communication
        step instead of being held (needs FMI 2 ``canInterpolateInputs`` or FMI 3
        ``providesIntermediateUpdate``, and Real/Float64 scalar inputs).
    direct_feedthrough : bool or None; None reads it from the ModelStructure.

    Choices
    -------
    Initialization follows the FMI calling sequence (``adapter.py``): FMI 2 instantiate,
    setupExperiment(tolerance, start_time, the run's stop time), the ``start`` values,
    enterInitializationMode, the inputs at t0, exitInitializationMode; FMI 3 the same with
    the experiment given to enterInitializationMode. The stop time is always the run's
    (``simulation.stop_time``; the default experiment's stop time is not used), the
    tolerance ``tolerance`` or the default experiment's.

    Feedthrough (``direct_feedthrough``, default None = auto): an output port reads the input
    ports its variables depend on per ModelStructure. An output that is a continuous state
    never does. An output with no ``dependencies`` attribute depends on all inputs by the FMI
    rule for kind ``me``; for kind ``cs`` it is taken as not feedthrough (the outputs after
    doStep are held one communication step, the usual co-simulation lag; PythonFMU omits the
    attribute). ``true``/``false`` forces all/none. ME outputs that are all continuous states
    are copied from x (the FMU is not called in ``output``). ME discrete inputs are sent in
    initialization mode at t0, then in event mode only: at the end of each step in which they
    changed (an input event there; an ME port may not mix continuous and discrete variables). Discrete outputs
    change at events (ME) and communication points (CS) only; a time event that falls on a grid
    point is handled before that point's outputs are recorded (values after the event). A
    termination request (FMI 2 terminateSimulation / fmi2Terminated, FMI 3 terminateSimulation)
    ends the run at that time with a last row: ME at the event time, CS at the communication
    point after the doStep that asked (the FMU's time is in the message). FMI errors raise
    ``FMUError`` naming the FMU, the function and t, and free the instance at once; ``stop`` is
    idempotent. Inputs between communication points (``interpolate_inputs``): with the default
    one-step coupling the slope is the backward difference of the inputs at the last two
    communication points (extrapolated over the step, zero at the first); with
    ``simulation.coupling: iterative`` it is the slope to the inputs at the end of the step,
    iterated (interpolation). ``simulation.coupling: iterative`` saves and restores the FMU's
    state (``canGetAndSetFMUstate``) to repeat a step.
    """

    type_name = "fmu"
    #: block-level YAML keys the runner passes to the constructor (beside type/params)
    yaml_keys = ("path", "kind", "inputs", "outputs", "start", "step", "tolerance", "validate",
                 "interpolate_inputs")
    #: it runs the FMU's native code: a diagram with an fmu block runs supervised
    #: (runner/app/supervise.py), and a crash names the block and its FMU file
    foreign_code = True
    in_ports: dict = {}
    out_ports: dict = {}
    states: dict = {}
    feedthrough: dict = {}

    def __init__(self, *, path: str, kind: str | None = None, inputs: dict | None = None,
                 outputs: dict | None = None, start: dict | None = None,
                 step: float | None = None, tolerance: float | None = None,
                 validate: bool = True, direct_feedthrough: bool | None = None,
                 interpolate_inputs: bool = False, base_dir: str = "", name: str = "fmu"):
        self.name = name
        self._map_fmu(path, kind, inputs, outputs, start, direct_feedthrough, base_dir,
                      tolerance, validate)
        if interpolate_inputs and self.kind != "cs":
            raise self.param_error("interpolate_inputs", "applies to kind cs (a model-exchange "
                                                         "FMU sees its inputs at every stage)")
        self.interpolate_inputs = bool(interpolate_inputs)
        self.__class__ = FMUBlockME if self.kind == "me" else FMUBlockCS
        self._setup_kind(step)


class FMUBlockME(ModelExchangeFMU, FMUBlock, abstract=True):
    """An ``fmu`` block of kind ``me`` (what ``FMUBlock`` becomes); see ``FMUBlock``."""


class FMUBlockCS(CoSimulationFMU, FMUBlock, abstract=True):
    """An ``fmu`` block of kind ``cs`` (what ``FMUBlock`` becomes); see ``FMUBlock``."""
