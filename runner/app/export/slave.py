"""The runtime of an FMU written by ``fmuloop export``: a PythonFMU co-simulation slave that
drives the exported diagram with the master's stepping API.

PythonFMU instantiates the class the export script derives from ``DiagramSlave``, with
``resources`` the FMU's unzipped ``resources/`` folder, where the export put the diagram
(``fmuloop_export.yaml``) and its description (``fmuloop_export.json``: inputs, outputs,
parameters, the simulation step). The FMU's variables are Reals: inputs (continuous),
parameters (fixed: set before initialization, applied as ``--set`` overrides) and outputs.
``exit_initialization_mode`` builds the diagram (``api.build``), writes the inputs into its
``external_input`` blocks and runs ``Master.begin`` at the start time; ``do_step(t, H)``
writes the inputs (held over the step) and runs ``Master.advance`` H / step times; the outputs
are those of the last grid point, and outputs read after new inputs are set at a communication
point follow them (``Master.evaluate``: direct feedthrough, which the outputs' missing
dependencies in the model description allow). Errors (a diverging state, a bad parameter, a
communication step that is not a multiple of the diagram's step) are logged and fail the call.
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status


class DiagramSlave(Fmi2Slave):
    """An exported fmuloop diagram as an FMI 2.0 co-simulation slave."""

    author = "fmuloop export"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        module = sys.modules.get(type(self).__module__)
        if module is not None:    # see the export script: PythonFMU drops one reference per
            _KEEP.append(module.__dict__)    # instantiation to the script's globals
        res = Path(self.resources)
        cfg = json.loads((res / "fmuloop_export.json").read_text())
        self._cfg, self._res = cfg, res
        self.modelName = cfg["model"]
        self.description = cfg["description"]
        self.default_experiment = DefaultExperiment(start_time=cfg["start_time"],
                                                    stop_time=cfg["stop_time"],
                                                    step_size=cfg["step"])
        self._u = [np.zeros(len(c["names"])) for c in cfg["inputs"]]
        self._p = [np.array(c["start"], dtype=float) for c in cfg["params"]]
        self._y = [np.zeros(len(c["names"])) for c in cfg["outputs"]]
        for arrays, entries, causality, variability in (
                (self._u, cfg["inputs"], Fmi2Causality.input, Fmi2Variability.continuous),
                (self._p, cfg["params"], Fmi2Causality.parameter, Fmi2Variability.fixed),
                (self._y, cfg["outputs"], Fmi2Causality.output, Fmi2Variability.continuous)):
            for a, entry in zip(arrays, entries):
                for i, name in enumerate(entry["names"]):
                    out = causality == Fmi2Causality.output
                    getter = _getter(a, i, self._refresh if out else None)
                    setter = None if out else _setter(a, i, self._touch)
                    self.register_variable(Real(name, causality=causality,
                                                variability=variability, getter=getter,
                                                setter=setter), nested=False)
        self._master = None
        self._dirty = False
        self._t0, self._t1 = float(cfg["start_time"]), None

    # ------------------------------------------------------------------ FMI
    def setup_experiment(self, start_time, stop_time, tolerance):
        self._t0 = float(start_time)
        self._t1 = None if stop_time is None else float(stop_time)

    def exit_initialization_mode(self):
        try:
            self._start()
        except Exception as err:
            self.log(f"fmuloop: {err}", Fmi2Status.error)
            raise

    def do_step(self, current_time, step_size):
        from fmuloop.errors import FmuloopError, TerminationRequested
        m = self._master
        if m is None:
            self.log("fmuloop: the diagram is not initialized", Fmi2Status.error)
            return False
        n = round(step_size / m.h)
        if n < 1 or abs(n * m.h - step_size) > 1e-9 * max(1.0, step_size):
            self.log(f"fmuloop: the communication step {step_size:g} s is not a multiple of the "
                     f"diagram's step {m.h:g} s", Fmi2Status.error)
            return False
        if abs(current_time - m.t) > 1e-9 * max(1.0, abs(m.t)):
            self.log(f"fmuloop: doStep at t = {current_time:.9g} s, the diagram is at "
                     f"t = {m.t:.9g} s", Fmi2Status.error)
            return False
        self._write_inputs()
        self._dirty = False
        try:
            for k in range(n):
                m.advance(inputs_changed=k == 0)
        except TerminationRequested as req:
            self._read_outputs()
            self.log(f"fmuloop: {req} (the exported FMU cannot go on)", Fmi2Status.error)
            return False
        except FmuloopError as err:
            self.log(f"fmuloop: {err}", Fmi2Status.error)
            return False
        self._read_outputs()
        return True

    def terminate(self):
        m, self._master = self._master, None
        if m is not None:
            m.stop()

    # ------------------------------------------------------------------ diagram
    def _start(self) -> None:
        from fmuloop.runner.app.export.exporter import fmuloop_version
        from fmuloop.runner.app.api import build, load_diagram
        from fmuloop.runner.engine.master import Master
        from fmuloop.runner.frontend.ports import parse_ref

        cfg = self._cfg
        if cfg["fmuloop_version"] != fmuloop_version():
            self.log(f"fmuloop: exported with fmuloop {cfg['fmuloop_version']}, running with "
                     f"{fmuloop_version()}", Fmi2Status.warning)
        overrides = [f"{c['path']}={json.dumps(_nested(a, c['shape']))}"
                     for a, c in zip(self._p, cfg["params"])]
        d = load_diagram(self._res / cfg["diagram"], overrides)
        blocks, plan = build(d)
        self._in_blocks = [blocks[c["block"]] for c in cfg["inputs"]]
        self._views = [plan.signal_view(parse_ref(c["ref"])) for c in cfg["outputs"]]
        sim = d.spec.simulation
        h = sim.step
        steps = 2 ** 40 if self._t1 is None else max(1, math.ceil((self._t1 - self._t0) / h - 1e-9))
        m = Master(plan, t0=self._t0, t1=self._t0 + steps * h, h=h, solver=sim.solver,
                   seed=sim.seed, on_record=_ignore,
                   solver_options={"rtol": sim.rtol, "atol": sim.atol, "max_step": sim.max_step})
        m.stop_time_defined = self._t1 is not None
        try:
            self._write_inputs()
            m.start()
            m.begin()
        except BaseException:
            m.stop()
            raise
        self._master = m
        self._read_outputs()

    def _touch(self) -> None:
        self._dirty = True

    def _refresh(self) -> None:
        """Outputs read after inputs were set at a communication point follow those inputs
        (direct feedthrough, as the outputs' missing dependencies declare in FMI 2.0)."""
        if self._dirty and self._master is not None:
            self._dirty = False
            self._write_inputs()
            try:
                self._master.evaluate()
            except Exception as err:   # noqa: BLE001 - reported through the FMU's logger
                self.log(f"fmuloop: {err}", Fmi2Status.error)
            self._read_outputs()

    def _write_inputs(self) -> None:
        for blk, u in zip(self._in_blocks, self._u):
            blk.value.reshape(-1)[:] = u

    def _read_outputs(self) -> None:
        for y, view in zip(self._y, self._views):
            y[:] = view


_KEEP: list = []


def _getter(a: np.ndarray, i: int, before=None):
    if before is None:
        return lambda: float(a[i])

    def get():
        before()
        return float(a[i])
    return get


def _setter(a: np.ndarray, i: int, after=None):
    def set_(v):
        a[i] = v
        if after is not None:
            after()
    return set_


def _nested(a: np.ndarray, shape: list):
    return a.reshape(shape).tolist() if shape else float(a.reshape(()))


def _ignore(n, t) -> None:
    return None
