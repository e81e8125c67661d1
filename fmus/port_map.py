"""The part of the ``fmu`` block that both kinds share: FMU variables mapped to block ports.

``FMUPortBlock`` reads the model description once, maps the ``inputs``/``outputs`` of the YAML
block to ports (scalars in list order, or one FMI 3 array keeping its shape; every numeric FMI
type, converted at the FMU boundary by ``fmi_types``), checks the start values, derives the
per-port feedthrough from the ModelStructure, and owns the instance (``start``/``stop``). The
kind classes (``block_me.py``, ``block_cs.py``) hold the per-step methods; ``block.py`` registers
the block type ``fmu`` and picks the kind class.
"""
from __future__ import annotations

import difflib
import re
from pathlib import Path

import numpy as np

from fmuloop.blocks.base import Block, Port
from fmuloop.errors import FMUError

from .adapter import FMUInstance, resolve_kind
from .description import (description_problems, kinds_offered, read_description,
                          settable_before_init, state_names, validation_warning, variable_unit)
from .factory import open_fmu
from .fmi_types import PORT_TYPES, start_value

_PORT_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def port_name(vname: str) -> str:
    """A port name for an FMU variable name (non-identifier characters become ``_``)."""
    name = re.sub(r"\W", "_", vname)
    return name if _PORT_NAME.match(name) else f"_{name}"


class FMUPortBlock(Block, abstract=True):
    """Port mapping, start values and feedthrough of an FMU block (both kinds)."""

    def _map_fmu(self, path, kind, inputs, outputs, start, direct_feedthrough, base_dir,
                 tolerance=None, validate=True) -> None:
        p = Path(str(path)).expanduser()
        if not p.is_absolute() and base_dir:
            p = Path(base_dir) / p
        self.path = p
        if not isinstance(validate, bool):
            raise self.param_error("validate", f"must be true or false, got {validate!r}")
        self.md = md = read_description(p, self.name, validate=validate)
        if not validate:
            problems = description_problems(p, self.name)
            if problems:
                self.param_warning("validate", "is false: " + validation_warning(p, problems))
        self.tolerance = self._tolerance(tolerance)
        self.stop_time: float | None = None     # the run's, from the master (set_run_times)
        self.fmi_version = md.fmiVersion
        self.kind = resolve_kind(md, kind, p, self.name)
        self.offered = kinds_offered(md)
        self._vars = {v.name: v for v in md.modelVariables}
        self._states = state_names(md)
        if outputs is None:
            outputs = {port_name(v.name): v.name for v in md.modelVariables
                       if v.causality == "output" and v.type in PORT_TYPES[md.fmiVersion]}
        self.in_ports, self._in_names = self._map(inputs or {}, "inputs")
        self.out_ports, self._out_names = self._map(outputs, "outputs")
        self._in_vars = [self._vars[n] for names in self._in_names.values() for n in names]
        self._out_vars = [self._vars[n] for names in self._out_names.values() for n in names]
        self.start_values = self._check_start(start or {})
        self.feedthrough = self._feedthrough(direct_feedthrough)
        self._ft = any(self.feedthrough.values())
        self._fmu: FMUInstance | None = None

    # ------------------------------------------------------------------ construction checks
    def _tolerance(self, tolerance) -> float | None:
        """The relative tolerance handed to setupExperiment / enterInitializationMode: the
        block's ``tolerance``, else the default experiment's, else none (undefined)."""
        if tolerance is None:
            de = self.md.defaultExperiment
            if de is None or de.tolerance is None:
                return None
            tol = float(de.tolerance)
            if not 0 < tol < 1:     # exporters write 0 or -1 for "none"; NaN reaches CVODE
                self.param_warning("tolerance", f"{self.path.name}'s DefaultExperiment "
                                                f"tolerance {de.tolerance} is not a relative "
                                                "tolerance in (0, 1): none is handed to the FMU "
                                                "(toleranceDefined false); set `tolerance:` to "
                                                "give one")
                return None
            return tol
        try:
            tol = float(tolerance)
        except (TypeError, ValueError):
            tol = float("nan")
        if not (0 < tol < 1):
            raise self.param_error("tolerance", f"must be a relative tolerance in (0, 1), got "
                                                f"{tolerance!r}")
        return tol

    def _lookup(self, key: str, vname) -> object:
        if not isinstance(vname, str):
            raise self.param_error(key, f"entries must be variable names (strings), got {vname!r}")
        v = self._vars.get(vname)
        if v is None:
            close = difflib.get_close_matches(vname, list(self._vars), n=5, cutoff=0.5)
            hint = f"; close matches: {', '.join(close)}" if close else ""
            raise self.param_error(key, f"names {vname!r}, which is not a variable of "
                                        f"{self.path.name}{hint} (see `fmuloop fmu info "
                                        f"{self.path.name}`)")
        return v

    def _map(self, spec: dict, key: str):
        if not isinstance(spec, dict):
            raise self.param_error(key, f"must map port names to FMU variables, got {spec!r}")
        ports, names, seen = {}, {}, {}
        for port, vlist in spec.items():
            if not isinstance(port, str) or not _PORT_NAME.match(port):
                raise self.param_error(key, f"port name {port!r} must be an identifier (letters, "
                                            "digits, _; no '.')")
            vlist = [vlist] if isinstance(vlist, str) else list(vlist or [])
            if not vlist:
                raise self.param_error(key, f"port {port!r} maps no variable")
            shape, units, total = None, [], 0
            for vname in vlist:
                v = self._lookup(key, vname)
                self._check_port_variable(key, v, vname)
                if vname in seen and key == "inputs":   # an output may feed several ports
                    raise self.param_error(key, f"{vname!r} is mapped twice (ports {seen[vname]!r} "
                                                f"and {port!r})")
                seen[vname] = port
                n = int(np.prod(v.shape)) if v.shape else 1
                if v.shape and len(vlist) == 1:
                    shape = tuple(int(s) for s in v.shape)
                total += n
                u = variable_unit(v)
                if u not in units:
                    units.append(u)
            doc = ", ".join(f"{n} ({self._vars[n].type})" for n in vlist)
            ports[port] = Port(shape if shape is not None and len(shape) > 1 else total,
                               "|".join(units), doc=doc)
            names[port] = vlist
        return ports, names

    def _check_port_variable(self, key: str, v, vname: str) -> None:
        if v.type not in PORT_TYPES[self.fmi_version]:
            raise self.param_error(key, f"{vname!r} is of type {v.type}; a port carries numbers "
                                        f"({', '.join(PORT_TYPES[self.fmi_version])}); a "
                                        f"{v.type} variable can only be given a start value")
        if key == "inputs" and v.causality != "input":
            extra = "; set it under `start:`" if v.causality in ("parameter",
                                                               "structuralParameter") else ""
            raise self.param_error(key, f"{vname!r} has causality {v.causality!r}, an input "
                                        f"port must map causality 'input' variables{extra}")
        if key == "outputs" and v.causality not in ("output", "local"):
            raise self.param_error(key, f"{vname!r} has causality {v.causality!r}, an "
                                        "output port maps 'output' or 'local' variables")

    def _check_start(self, start: dict) -> dict:
        if not isinstance(start, dict):
            raise self.param_error("start", f"must map variable names to values, got {start!r}")
        out = {}
        for vname, value in start.items():
            v = self._lookup("start", vname)
            if v.causality == "structuralParameter":
                raise self.param_error("start", f"{vname!r} is a structural parameter; setting "
                                                "it needs FMI 3 configuration mode, which fmuloop "
                                                "does not support")
            if not settable_before_init(v):
                initial = f", initial {v.initial}" if v.initial else ""
                why = ("; it is the independent variable (time): set simulation.start_time"
                       if v.causality == "independent" else
                       "; it is a constant" if v.variability == "constant" else
                       "; the FMU calculates it: set the parameters it is computed from"
                       if v.initial == "calculated" or v.causality == "calculatedParameter"
                       else "")
                raise self.param_error("start", f"{vname!r} (causality {v.causality}, variability "
                                                f"{v.variability}{initial}) cannot be given a "
                                                f"start value{why}")
            n = int(np.prod(v.shape)) if v.shape else 1
            flat = np.ravel(np.asarray(value, dtype=object))
            if flat.size != n:
                raise self.param_error("start", f"{vname!r} takes {n} value(s), got {flat.size}")
            try:
                conv = start_value(v, self.fmi_version, value, self.name)
            except ValueError as err:
                raise self.param_error("start", f"{vname!r} ({v.type}) cannot take {value!r}: "
                                                f"{err}") from err
            out[vname] = conv if v.shape else conv[0]
        return out

    def _feedthrough(self, forced: bool | None) -> dict:
        ins = list(self.in_ports)
        if forced is not None:
            return {p: tuple(ins) if forced else () for p in self.out_ports}
        deps = {u.variable.name: u.dependencies for u in self.md.outputs}
        in_var_port = {n: p for p, names in self._in_names.items() for n in names}
        ft = {}
        for port, names in self._out_names.items():
            read: set[str] = set()
            for n in names:
                if n in self._states:
                    continue
                d = deps.get(n, None)
                if d is None:
                    if self.kind == "me":
                        read.update(ins)
                    continue
                read.update(in_var_port[x.name] for x in d if x.name in in_var_port)
            ft[port] = tuple(p for p in ins if p in read)
        return ft

    # ------------------------------------------------------------------ runtime
    #: input ports whose variables are sent only at events (model exchange: discrete inputs)
    _event_ports: frozenset = frozenset()

    def _io_variables(self) -> tuple[list, list, list]:
        """(inputs sent with every call, inputs sent at events only, outputs), for
        ``prepare_io``, in port order."""
        def gather(ports):
            return [self._vars[n] for p in ports for n in self._in_names[p]]
        cont = [p for p in self.in_ports if p not in self._event_ports]
        ev = [p for p in self.in_ports if p in self._event_ports]
        return gather(cont), gather(ev), self._out_vars

    def set_run_times(self, t0: float, t1: float | None) -> None:
        """The master's start and stop time (``t1`` None: open-ended); the stop time goes to
        setupExperiment / enterInitializationMode (stopTimeDefined), as fmpy and libcosim do."""
        self.stop_time = None if t1 is None else float(t1)

    def start(self, t0, rng):
        """Instantiate, set up the experiment (t0, the run's stop time, ``tolerance``), set the
        start values and enter initialization mode; the ``initialize`` hook of the kind class
        sends the inputs at t0 and leaves it (the FMI calling sequence, ``adapter.py``)."""
        self.stop()
        fmu = open_fmu(self.path, kind=self.kind, name=self.name, model_description=self.md)
        try:
            self._configure(fmu)
            fmu.open()
            ins, events, outs = self._io_variables()
            fmu.prepare_io(ins, outs, events)
            fmu.enter_initialization(self.start_values, t0=float(t0), stop_time=self.stop_time,
                                     tolerance=self.tolerance)
        except BaseException:
            fmu.close()
            raise
        self._fmu = fmu
        self._started(fmu)
        return None

    def _configure(self, fmu: FMUInstance) -> None:
        """What the kind class sets on the instance before it is opened (instantiated)."""

    def _started(self, fmu: FMUInstance) -> None:
        """Views of the adapter's buffers per port: ``_u_pairs`` (view, input index) for the
        inputs sent with every call, ``_d_pairs`` for those sent at events, ``_y_views``."""
        idx = {p: i for i, p in enumerate(self.in_ports)}
        cont = [p for p in self.in_ports if p not in self._event_ports]
        ev = [p for p in self.in_ports if p in self._event_ports]
        self._u_pairs = tuple(zip(self._views(fmu.u, cont, self.in_ports), (idx[p] for p in cont)))
        self._d_pairs = tuple(zip(self._views(fmu.u_discrete, ev, self.in_ports),
                                  (idx[p] for p in ev)))
        self._y_views = self._views(fmu.y, list(self.out_ports), self.out_ports)
        self._u1, self._i1 = self._u_pairs[0] if len(self._u_pairs) == 1 else (None, 0)
        self._y1 = self._y_views[0] if len(self._y_views) == 1 else None

    def _views(self, buf, names, ports):
        views, off = [], 0
        for shp in (self.shape(ports[p].shape) for p in names):
            n = int(np.prod(shp))
            views.append(buf[off:off + n].reshape(shp))
            off += n
        return tuple(views)

    def stop(self) -> None:
        fmu, self._fmu = self._fmu, None
        if fmu is not None:
            fmu.close()

    def _dead(self):
        return FMUError(self.name, f"{self.path.name}: the FMU is not running (not started, "
                                   "stopped, or freed after an error)")

    def _running(self) -> FMUInstance:
        fmu = self._fmu
        if fmu is None:
            raise self._dead()
        return fmu

    def _inputs(self, u) -> None:
        if self._u1 is not None:
            self._u1[...] = u[self._i1]
        else:
            for dst, i in self._u_pairs:
                dst[...] = u[i]

    def _outputs(self, y) -> None:
        if self._y1 is not None:
            y[0][...] = self._y1
        else:
            for dst, src in zip(y, self._y_views):
                dst[...] = src

    def _fail(self):
        self.stop()
