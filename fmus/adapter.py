"""FMU adapter over fmpy: load, check, instantiate, step and free an FMU (FMI 2.0 and 3.0).

``FMUInstance`` is a context manager; ``open_fmu`` (``factory.py``) makes one of the class for
the FMU's version and kind (``fmi2.py``, ``fmi3.py``; the per-kind calls are in
``model_exchange.py`` and ``co_simulation.py``)::

    with open_fmu(path, kind="cs", name="plant") as fmu:      # extract + load + instantiate
        fmu.prepare_io(in_vars, out_vars)                     # typed buffers, built once
        fmu.enter_initialization({"p1": 3.5}, t0=0.0, stop_time=10.0, tolerance=1e-6)
        fmu.u[:] = ...; fmu.set_inputs(0.0)                   # the inputs at t0, in init mode
        fmu.exit_initialization(0.0)
        fmu.u[:] = ...; fmu.set_inputs(t); fmu.do_step(t, h); fmu.get_outputs(t); fmu.y

(``initialize`` does the three initialization steps at once with the inputs in ``u``.)

On every exit path (also errors during loading or initialization) it terminates what it
initialized, frees the instance, unloads the library and deletes the unzip folder.

Every FMI call goes through one status check (``_check``): a status above warning, an fmpy
exception, or a NULL instance becomes an ``FMUError`` naming the FMU, the function, the status
and the time, with the last messages the FMU logged. The per-step calls call fmpy's ctypes
functions directly (our own untyped function objects) with value-reference arrays and buffers
built once (``fmi_types.TypedValues``: float64 ``u``/``y`` in port order, typed C buffers per
FMI type), so they do no name lookup, no allocation and no version branch. An FMU that asks to
end the simulation raises ``TerminationRequested`` (``freeze`` then keeps its last outputs).
fmpy changes the working directory while it loads the library; the adapter restores it. Only
what running needs is extracted (this platform's ``binaries/`` folder, ``resources/``), within
the archive limits of ``fmuloop.archives``. The binary is this platform's folder under
``binaries/``, else one compiled from the FMU's C sources (``sources.py``, cached); an FMU with
neither is refused with the platforms it has. ``resources/`` is passed as FMI expects (fmpy: a
file URI for FMI 2.0, a folder path for 3.0).
"""
from __future__ import annotations

import ctypes
import math
import os
import shutil
import tempfile
from collections import deque
from pathlib import Path

import numpy as np

from fmuloop.archives import Archive
from fmuloop.errors import FMUError, InputFileError, TerminationRequested

from .description import binary_platforms, check_supported, kinds_offered, read_description
from .fmi_types import TypedValues, start_value
from .sources import compiled_library, missing_sources, source_files

STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
KINDS = ("me", "cs")


def resolve_kind(md, kind: str | None, path: Path, name: str) -> str:
    """The kind to instantiate: ``kind`` checked against what the FMU offers, else ME first
    (after ``check_supported``)."""
    check_supported(md, kind, path, name)
    offered = kinds_offered(md)
    if kind is None:
        if not offered:
            raise FMUError(name, f"{path.name}: offers neither model exchange nor co-simulation")
        return offered[0]
    kind = str(kind).lower()
    if kind not in KINDS:
        raise FMUError(name, f"{path.name}: kind {kind!r} is unknown; expected one of "
                             f"{list(KINDS)}")
    if kind not in offered:
        raise FMUError(name, f"{path.name}: does not offer "
                             f"{'model exchange' if kind == 'me' else 'co-simulation'} (kind: "
                             f"{kind}); it offers: {', '.join(offered) or 'nothing'}")
    return kind


class FMUInstance:
    """One instance of an FMU as model exchange (``kind="me"``) or co-simulation (``"cs"``)."""

    fmi_version = ""       # set by the version classes (fmi2.py, fmi3.py)
    kind = ""              # set by the kind classes (model_exchange.py, co_simulation.py)
    _prefix = ""

    def __init__(self, path, kind: str | None = None, name: str = "fmu", model_description=None):
        if not self.kind:
            raise TypeError("FMUInstance is the base of the version and kind classes: "
                            "make an instance with fmuloop.fmus.factory.open_fmu")
        self.path = Path(path)
        self.name = name
        self.log: deque[str] = deque(maxlen=12)   # the FMU's last log messages
        md = model_description
        self.md = md if md is not None else read_description(path, name)
        iface = self.md.modelExchange if self.kind == "me" else self.md.coSimulation
        self.model_identifier = iface.modelIdentifier
        self.fmu = None              # the fmpy object
        self.unzip_dir: str | None = None
        self.instantiated = self.initialized = self.closed = False
        self.in_init_mode = False    # between enter_ and exit_initialization
        self.broken: str | None = None   # "error"/"fatal": what the FMU may still be asked
        self.terminated: TerminationRequested | None = None
        self.next_event = math.inf
        self._vars = {v.name: v for v in self.md.modelVariables}

    # ------------------------------------------------------------------ errors
    def error(self, msg: str, function: str | None = None, status: str | None = None,
              t: float | None = None) -> FMUError:
        text = self.path.name + (f": {msg}" if msg else "")
        if self.log:
            text += "; the FMU logged: " + " | ".join(list(self.log)[-5:])
        return FMUError(self.name, text, function=function, status=status, t=t)

    def _check(self, fname: str, status: int, t: float | None = None) -> None:
        """The one status check: warning passes, anything above raises ``FMUError``."""
        if status <= 1:
            return
        label = STATUS[status] if 0 <= status < len(STATUS) else f"illegal status {status}"
        if status in (3, 4):
            self.broken = label
        hint = {2: "the FMU discarded the call (it could not compute it)",
                5: "asynchronous (pending) calls are not supported"}.get(status, "")
        raise self.error(hint, function=fname, status=label, t=t)

    def _call(self, fname: str, *args, t: float | None = None):
        """Call an fmpy method (high or low level) and turn its failures into ``FMUError``."""
        from fmpy.fmi1 import FMICallException
        try:
            return getattr(self.fmu, fname)(*args)
        except FMICallException as err:
            self._check(err.function, err.status, t)
            raise self.error(str(err), function=fname, t=t) from err
        except FMUError:
            raise
        except Exception as err:  # fmpy raises bare Exception, e.g. a NULL instance
            raise self.error(str(err), function=fname, t=t) from err

    def _logger(self, status: int, message: bytes | None) -> None:
        text = message.decode("utf-8", "replace") if message else ""
        label = STATUS[status] if 0 <= status < len(STATUS) else str(status)
        self.log.append(f"[{label}] {text.strip()}")

    def last_message(self) -> str:
        """The FMU's last logged message without its status label ('' if none)."""
        return self.log[-1].split("] ", 1)[-1] if self.log else ""

    # ------------------------------------------------------------------ lifecycle
    def __enter__(self) -> "FMUInstance":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def open(self) -> "FMUInstance":
        """Extract, load the binary and instantiate. On failure everything is released."""
        try:
            self._open()
        except BaseException:
            self.close()
            raise
        return self

    #: (fmpy module, model-exchange class, co-simulation class, fmpy's platform attribute)
    _fmpy: tuple = ()

    def _platform(self) -> str:
        """This machine's folder under ``binaries/`` for the FMU's FMI version."""
        import fmpy
        return getattr(fmpy, self._fmpy[3])

    def _fmpy_class(self):
        import importlib
        module = importlib.import_module(self._fmpy[0])
        return getattr(module, self._fmpy[1] if self.kind == "me" else self._fmpy[2])

    def _open(self) -> None:
        from fmpy import sharedLibraryExtension
        if not self.md.guid:    # fmpy would fail inside instantiate on None
            raise self.error(f"its modelDescription.xml has no "
                             f"{'guid' if self.fmi_version == '2.0' else 'instantiationToken'}, "
                             "which instantiation hands to the FMU")
        plat = self._platform()
        self.unzip_dir = tempfile.mkdtemp(prefix="fmuloop_")
        lib = Path(self.unzip_dir, "binaries", plat, self.model_identifier + sharedLibraryExtension)
        have = binary_platforms(self.path, self.model_identifier)
        built = None
        if plat not in have:
            files = source_files(self.md, self.model_identifier)
            missing = missing_sources(self.path, files)
            if not files or missing:
                why = (f"lists C sources the archive does not hold ("
                       f"{', '.join('sources/' + f for f in missing)})" if files else
                       "has no C sources to build one")
                raise self.error(f"has no binary for this platform ({plat}: expected binaries/"
                                 f"{plat}/{lib.name}) and {why}; it has binaries for: "
                                 f"{', '.join(have) or 'none'}")
            built = compiled_library(self.path, self.md, self.model_identifier, plat, self.name)
        try:   # what running it needs: this platform's binaries, resources/ (within limits)
            with Archive(self.path, "an FMU") as zf:
                zf.extract(self.unzip_dir, include=lambda n: n == "modelDescription.xml" or
                           n.startswith((f"binaries/{plat}/", "resources/")))
            if built is not None:       # compiled from its sources (cached)
                lib.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(built, lib)
        except InputFileError as err:
            raise self.error(f"cannot extract: {err.problem}") from err
        except OSError as err:
            raise self.error(f"cannot extract: {err}") from err
        cwd = os.getcwd()
        try:
            self.fmu = self._fmpy_class()(guid=self.md.guid, unzipDirectory=self.unzip_dir,
                                          modelIdentifier=self.model_identifier,
                                          instanceName=self.name)
        except Exception as err:
            raise self.error(f"cannot load the binary {lib.name}: {err}") from err
        finally:
            os.chdir(cwd)   # fmpy chdirs into the binaries folder and does not undo it on failure
        self._instantiate()
        self.instantiated = True
        self.c = ctypes.c_void_p(self.fmu.component)
        self._bind()
        self.prepare_io([], [])

    def _raw(self, fname: str):
        """Our own untyped ctypes function object (``argtypes=None``, about twice as fast as
        fmpy's typed ones), called with ctypes arguments built once."""
        fn = self.fmu.dll[self._prefix + fname]    # a new function object: fmpy's stay untouched
        fn.argtypes, fn.restype = None, ctypes.c_int
        return fn

    # ------------------------------------------------------------------ initialization
    # The calling sequence of the FMI state machines (FMI 2.0 sections 3.2.3 and 4.2.4, FMI 3.0
    # section 4.2) as fmpy's simulate_fmu, OMSimulator and libcosim drive it:
    #   FMI 2: fmi2Instantiate, fmi2SetupExperiment(tolerance, t0, stop time), the start values,
    #          fmi2EnterInitializationMode, the inputs at t0, fmi2ExitInitializationMode;
    #   FMI 3: fmi3Instantiate*, the start values, fmi3EnterInitializationMode(tolerance, t0,
    #          stop time), the inputs at t0, fmi3ExitInitializationMode.
    # Start values come after fmi2SetupExperiment because some FMUs (20-sim) reset their
    # parameters there. ``enter_initialization`` runs up to the inputs (``open`` instantiated);
    # the fmu block sends the inputs from its ``initialize`` hook, when the diagram's signals at
    # t0 are valid, and then calls ``exit_initialization``.
    def enter_initialization(self, start_values: dict | None = None, t0: float = 0.0,
                             stop_time: float | None = None,
                             tolerance: float | None = None) -> None:
        """Set up the experiment, set the start values and enter initialization mode (see the
        calling sequence above). Outputs may be read and inputs set until
        ``exit_initialization``."""
        self._setup_experiment(t0, stop_time, tolerance)
        for vname, value in (start_values or {}).items():
            self.set_value(vname, value)
        self._enter_initialization_mode(t0, stop_time, tolerance)
        self.in_init_mode = True

    def exit_initialization(self, t0: float = 0.0) -> None:
        """Leave initialization mode (the inputs set before it are those at t0)."""
        self.in_init_mode = False
        self.initialized = True
        self._call("exitInitializationMode", t=t0)

    def initialize(self, start_values: dict | None = None, t0: float = 0.0,
                   stop_time: float | None = None, tolerance: float | None = None) -> None:
        """The whole initialization at once: ``enter_initialization``, the inputs in ``u`` and
        ``u_discrete`` (after ``prepare_io``), ``exit_initialization``."""
        self.enter_initialization(start_values, t0, stop_time, tolerance)
        self.set_inputs(t0)
        self.set_discrete_inputs(t0)
        self.exit_initialization(t0)

    def _setup_experiment(self, t0, stop_time, tolerance) -> None:
        """FMI 2's fmi2SetupExperiment (FMI 3 has none: its enterInitializationMode takes it)."""

    def _enter_initialization_mode(self, t0, stop_time, tolerance) -> None:
        raise NotImplementedError

    def close(self) -> None:
        """Terminate (if initialized), free the instance, unload, delete the folder. Idempotent;
        after an ``error`` status only freeInstance is called, after ``fatal`` nothing is."""
        if self.closed:
            return
        self.closed = True
        try:
            if self.fmu is not None and self.instantiated and self.broken != "fatal":
                try:
                    if self.initialized and self.broken is None:   # not from init mode
                        self.fmu.terminate()
                except Exception:  # noqa: BLE001 - still free the instance
                    pass
                try:
                    self.fmu.freeInstance()   # fmi*FreeInstance + unload the library
                except Exception:  # noqa: BLE001
                    pass
            elif self.fmu is not None and self.broken != "fatal":
                try:
                    self.fmu.freeLibrary()
                except Exception:  # noqa: BLE001
                    pass
        finally:
            self.fmu = None
            self.instantiated = self.initialized = self.in_init_mode = False
            for attr in self._HOT:   # the library may be unloaded: never call into it again
                if attr in self.__dict__ or hasattr(type(self), attr):
                    setattr(self, attr, self._freed)
            if self.unzip_dir:
                shutil.rmtree(self.unzip_dir, ignore_errors=True)
                self.unzip_dir = None

    _HOT: tuple = ("set_inputs", "get_outputs")

    def _freed(self, *args):
        raise self.error("the instance was freed (after stop() or an earlier error)")

    # ------------------------------------------------------------------ values by name
    def set_value(self, vname: str, value) -> None:
        """Set one variable by name, any type (start values; not for the hot path)."""
        v = self._vars[vname]
        try:
            vals = start_value(v, self.fmi_version, value, self.name)
        except ValueError as err:
            raise self.error(f"variable {vname!r}: {err}") from err
        call = {"Enumeration": "Int64" if self.fmi_version == "3.0" else "Integer"}.get(v.type,
                                                                                        v.type)
        self._call("set" + call, [v.valueReference], vals)

    def get_value(self, vname: str):
        """Read one variable by name (a list for an FMI 3 array)."""
        v = self._vars[vname]
        call = {"Enumeration": "Int64" if self.fmi_version == "3.0" else "Integer"}.get(v.type,
                                                                                        v.type)
        n = int(np.prod(v.shape)) if v.shape else 1
        args = ([v.valueReference], n) if self.fmi_version == "3.0" else ([v.valueReference],)
        vals = self._call("get" + call, *args)
        return vals if v.shape else vals[0]

    # ------------------------------------------------------------------ typed I/O
    def prepare_io(self, inputs: list, outputs: list, discrete_inputs: list = ()) -> None:
        """Build the buffers of the per-step calls: ``u`` (float64, ``inputs`` then
        ``discrete_inputs`` in order, sent by ``set_inputs`` / ``set_discrete_inputs``) and ``y``
        (float64, ``outputs`` in order, filled by ``get_outputs``). Arguments are model
        variables (fmpy's ``ModelVariable``; FMI 3 arrays allowed)."""
        self._iv = TypedValues(list(inputs), self.fmi_version, self.name, checked=True)
        self._dv = TypedValues(list(discrete_inputs), self.fmi_version, self.name, checked=True)
        self._ov = TypedValues(list(outputs), self.fmi_version, self.name, checked=False)
        self.u, self.u_discrete, self.y = self._iv.f64, self._dv.f64, self._ov.f64
        self._set_calls = self._calls(self._iv, "Set")
        self._dset_calls = self._calls(self._dv, "Set")
        self._get_calls = self._calls(self._ov, "Get")
        self.set_inputs = self._pick(self._set_calls, self._iv, True)
        self._set_discrete = self._pick(self._dset_calls, self._dv, True)
        self.get_outputs = self._pick(self._get_calls, self._ov, False)

    def _calls(self, tv: TypedValues, verb: str) -> tuple:
        out = []
        for t, vrs, cbuf, n in tv.groups:
            vr = (ctypes.c_uint * max(len(vrs), 1))(*vrs)
            out.append((self._raw(verb + t.call), self._io_args(vr, len(vrs), cbuf, n),
                        self._prefix + verb + t.call))
        return tuple(out)

    def _io_args(self, vr, nvr: int, cbuf, n: int) -> tuple:
        raise NotImplementedError

    def _pick(self, calls, tv: TypedValues, convert_in: bool):
        """The per-step function for ``calls``: nothing, one direct call, or the conversion
        (``tv``) and the calls. Closures: their arguments are cell variables, no lookups."""
        check = self._check
        if not calls:
            return _nothing
        if len(calls) == 1 and tv.direct:
            (fn, args, fname), = calls

            def one(t):
                st = fn(*args)
                if st > 1:
                    check(fname, st, t)
            return one
        convert = tv.from_f64 if convert_in else None
        to_f64 = None if convert_in else tv.to_f64

        def many(t):
            if convert is not None:
                convert(t)
            for fn, args, fname in calls:
                st = fn(*args)
                if st > 1:
                    check(fname, st, t)
            if to_f64 is not None:
                to_f64()
        return many

    def set_discrete_inputs(self, t: float) -> None:
        """Send ``u_discrete`` (checked); model exchange calls it in event mode only."""
        self._set_discrete(t)

    # ------------------------------------------------------------------ termination
    def freeze(self, req: TerminationRequested) -> None:
        """The FMU asked to end the simulation: read its outputs once more (they stay in ``y``),
        then make every per-step call a no-op, so the master can evaluate a last row."""
        self.terminated = req
        try:
            self.get_outputs(req.t)
        except FMUError:
            pass
        for attr in self._HOT:
            setattr(self, attr, _nothing)
        self.next_event = math.inf

    def defer(self, req: TerminationRequested) -> None:
        """After ``freeze``: the next ``get_outputs`` raises ``req`` (once, ``deferred``), so a
        request made between grid points reaches the master in the next pass."""
        def raise_once(t):
            self.get_outputs = _nothing
            req.deferred = True
            raise req
        self.get_outputs = raise_once

    def termination(self, function: str, t: float) -> TerminationRequested:
        msg = self.last_message()
        return TerminationRequested(self.name, t, f"{function} asked to terminate"
                                                  + (f" ({msg})" if msg else ""))


def _nothing(*args) -> None:
    return None
