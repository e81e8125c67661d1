"""FMI variable types at the signal boundary: signals stay float64, FMU values are typed.

``TYPES[fmi_version][type name]`` says how a variable of that type travels: the FMI call suffix
(``fmi2GetInteger``, ``fmi3GetUInt8``, ...), the C element type of its buffer and what a value
written to an input must satisfy. ``TypedValues`` holds the values of an ordered list of
variables twice: as one float64 vector ``f64`` (what the block's ports view, in port order) and
per FMI call as a typed C buffer; ``to_f64`` (outputs) and ``from_f64`` (inputs) convert between
them with buffers and scratch arrays made once, so the per-step path allocates nothing.

Conversions. Outputs are widened exactly to float64 (Boolean -> 0.0/1.0, Enumeration -> its
value), except 64-bit integers of magnitude above 2^53, which are rounded to the nearest float64
(round half to even; relative error at most 2^-53, so 2^53 + 1 reads as 2^53). Inputs: a value
written to an integer, boolean or enumeration input must be a whole number within the type's
range (and within the variable's declared min/max), a boolean 0 or 1, an enumeration one of its
items; a Float32 input must be within +-FLT_MAX. Otherwise ``from_f64`` raises ``FMUError``
naming the FMU, the variable, the value and the time. A Float64/Real input takes any value.
String and Binary variables are parameters and start values only (``start_value``), never ports.
"""
from __future__ import annotations

import ctypes
import math
import re
from dataclasses import dataclass

import numpy as np

from fmuloop.errors import FMUError

__all__ = ["FMIType", "TYPES", "PORT_TYPES", "TypedValues", "start_value", "enum_items",
           "type_of"]


@dataclass(frozen=True)
class FMIType:
    name: str                   # the model description's element name
    call: str                   # suffix of the get/set functions
    dtype: type                 # numpy element type of the C buffer
    ctype: type                 # ctypes element type
    integral: bool = False      # an input value must be a whole number
    lo: float | None = None     # inclusive bounds an input value is checked against
    hi: float | None = None


_I = [("Int8", 8, True), ("UInt8", 8, False), ("Int16", 16, True), ("UInt16", 16, False),
      ("Int32", 32, True), ("UInt32", 32, False), ("Int64", 64, True), ("UInt64", 64, False)]


def _int_type(name: str, bits: int, signed: bool) -> FMIType:
    lo, hi = (-2.0 ** (bits - 1), 2.0 ** (bits - 1) - 1) if signed else (0.0, 2.0 ** bits - 1)
    if bits == 64:              # the largest float64 below 2^63 / 2^64
        hi = math.nextafter(2.0 ** (63 if signed else 64), 0.0)
    dt = np.dtype(("i" if signed else "u") + str(bits // 8)).type
    return FMIType(name, name, dt, np.ctypeslib.as_ctypes_type(np.dtype(dt)), True, lo, hi)


_FLT_MAX = float(np.finfo(np.float32).max)
#: a number with an exponent (``1e-10``, ``1.5e3``): YAML 1.2 reads it as a number, PyYAML
#: (YAML 1.1) as a text; taken as the number, as pydantic takes it for a block parameter
_EXPONENT_NUMBER = re.compile(r"[-+]?([0-9]+\.?[0-9]*|\.[0-9]+)[eE][-+]?[0-9]+")
TYPES: dict[str, dict[str, FMIType]] = {
    "2.0": {
        "Real": FMIType("Real", "Real", np.float64, ctypes.c_double),
        "Integer": FMIType("Integer", "Integer", np.int32, ctypes.c_int32, True,
                           -2.0 ** 31, 2.0 ** 31 - 1),
        "Boolean": FMIType("Boolean", "Boolean", np.int32, ctypes.c_int32, True, 0.0, 1.0),
        "Enumeration": FMIType("Enumeration", "Integer", np.int32, ctypes.c_int32, True,
                               -2.0 ** 31, 2.0 ** 31 - 1),
    },
    "3.0": {
        "Float64": FMIType("Float64", "Float64", np.float64, ctypes.c_double),
        "Float32": FMIType("Float32", "Float32", np.float32, ctypes.c_float, False,
                           -_FLT_MAX, _FLT_MAX),
        **{n: _int_type(n, b, s) for n, b, s in _I},
        "Boolean": FMIType("Boolean", "Boolean", np.bool_, ctypes.c_bool, True, 0.0, 1.0),
        "Enumeration": FMIType("Enumeration", "Int64", np.int64, ctypes.c_int64, True,
                               -2.0 ** 63, math.nextafter(2.0 ** 63, 0.0)),
    },
}
#: the types a port may carry (String, Binary and Clock may not)
PORT_TYPES = {v: tuple(t) for v, t in TYPES.items()}


def type_of(v, fmi_version: str) -> FMIType | None:
    """The ``FMIType`` of variable ``v``, or None for String/Binary/Clock."""
    return TYPES[fmi_version].get(v.type)


def enum_items(v) -> dict[str, int]:
    """{item name: value} of an enumeration variable (empty for other types)."""
    dt = getattr(v, "declaredType", None)
    return {it.name: int(it.value) for it in (getattr(dt, "items", None) or [])}


def _declared_bounds(v, t: FMIType) -> tuple[float | None, float | None]:
    lo, hi = t.lo, t.hi
    if t.integral and t.name != "Boolean":
        for attr, pick in (("min", max), ("max", min)):
            raw = getattr(v, attr, None)
            if raw is None and getattr(v, "declaredType", None) is not None:
                raw = getattr(v.declaredType, attr, None)
            try:
                b = float(raw) if raw is not None else None
            except (TypeError, ValueError):
                b = None
            if b is not None:
                if attr == "min":
                    lo = pick(lo, b)
                else:
                    hi = pick(hi, b)
    return lo, hi


def _why(v, t: FMIType, value: float, lo, hi, items) -> str | None:
    """Why ``value`` cannot be written to input ``v`` (None if it can)."""
    if t.integral and not (math.isfinite(value) and value == math.floor(value)):
        return "a boolean is 0 or 1" if t.name == "Boolean" else "not a whole number"
    if items and value not in items.values():
        return ("not an item of the enumeration (items: "
                + ", ".join(f"{k}={i}" for k, i in items.items()) + ")")
    if lo is not None and not (lo <= value <= hi):
        if t.name == "Boolean":
            return "a boolean is 0 or 1"
        return (f"outside the range [{lo:.17g}, {hi:.17g}] of {t.name}"
                if (lo, hi) == (t.lo, t.hi) else
                f"outside the declared range [{lo:.17g}, {hi:.17g}]")
    return None


class _Segment:
    """Consecutive elements of ``f64`` that live consecutively in one typed buffer."""

    __slots__ = ("f64", "typed", "names", "var", "type", "lo", "hi", "items",
                 "back", "clip", "table", "idx", "ok", "zero")

    def __init__(self, f64, typed, names, var, t: FMIType, checked: bool):
        self.f64, self.typed, self.names, self.var, self.type = f64, typed, names, var, t
        self.items = enum_items(var) if var.type == "Enumeration" else {}
        self.lo, self.hi = _declared_bounds(var, t)
        if self.items:
            self.lo = max(self.lo, min(self.items.values()))
            self.hi = min(self.hi, max(self.items.values()))
        n = f64.size
        self.back = np.empty(n) if checked and t.integral else None
        explicit = (self.lo, self.hi) != (t.lo, t.hi) or t.name in ("Boolean", "Float32") or (
            t.integral and np.dtype(t.dtype).itemsize == 8)
        self.clip = np.empty(n) if checked and self.lo is not None and explicit else None
        self.table = self.idx = self.ok = None
        if checked and self.items and len(self.items) != int(self.hi - self.lo) + 1:
            lo = int(self.lo)
            self.table = np.zeros(int(self.hi) - lo + 1, dtype=bool)
            self.table[[i - lo for i in self.items.values()]] = True
            self.idx = np.empty(n, dtype=np.intp)
            self.ok = np.empty(n, dtype=bool)
        self.zero = np.zeros(n)

    def violation(self) -> tuple[str, float, str] | None:
        """(element name, value, why) of the first element that cannot be written."""
        for name, value in zip(self.names, self.f64.tolist()):
            why = _why(self.var, self.type, value, self.lo, self.hi, self.items)
            if why:
                return name, value, why
        return None


class TypedValues:
    """The values of ``variables`` (in order) as float64 ``f64`` and as typed C buffers.

    ``groups``: one ``(FMIType, value references, ctypes buffer, number of values)`` per FMI call
    suffix. When every variable is Real/Float64 there is one group whose buffer *is* ``f64``
    (``direct``) and the conversions do nothing.
    """

    def __init__(self, variables, fmi_version: str, fmu_name: str, checked: bool):
        self.fmu_name = fmu_name
        types = [TYPES[fmi_version][v.type] for v in variables]
        sizes = [int(np.prod(v.shape)) if getattr(v, "shape", None) else 1 for v in variables]
        total = sum(sizes)
        self.direct = all(t.dtype is np.float64 for t in types)
        order: dict[str, list] = {}
        for v, t, n in zip(variables, types, sizes):
            order.setdefault(t.call, []).append((v, t, n))
        self.groups, buffers = [], {}
        if self.direct:
            cbuf = (ctypes.c_double * max(total, 1))()
            self.f64 = np.frombuffer(cbuf, dtype=np.float64)[:total]
            if variables:
                self.groups.append((types[0], [v.valueReference for v in variables], cbuf, total))
            self.segments: tuple = ()
            self.copies: tuple = ()
            return
        self.f64 = np.zeros(total)
        for call, members in order.items():
            t, n = members[0][1], sum(m[2] for m in members)
            cbuf = (t.ctype * max(n, 1))()
            buffers[call] = np.ctypeslib.as_array(cbuf).view(t.dtype)[:n]
            self.groups.append((t, [m[0].valueReference for m in members], cbuf, n))
        segs, off, used = [], 0, {c: 0 for c in order}
        for v, t, n in zip(variables, types, sizes):
            k = used[t.call]
            names = [v.name] if not getattr(v, "shape", None) else [f"{v.name}[{i}]"
                                                                   for i in range(n)]
            segs.append(_Segment(self.f64[off:off + n], buffers[t.call][k:k + n], names, v, t,
                                 checked and (t.integral or t.lo is not None)))
            off, used[t.call] = off + n, k + n
        self.segments = tuple(segs)
        self.copies = tuple((s.f64, s.typed) for s in segs)
        self._last = np.full(total, np.nan)      # NaN != anything: the first call converts
        self._changed = np.empty(total, dtype=bool)

    # ------------------------------------------------------------------ per step
    def to_f64(self) -> None:
        """Outputs: typed buffers -> ``f64`` (exact; 64-bit integers above 2^53 rounded)."""
        for dst, src in self.copies:
            np.copyto(dst, src, casting="unsafe")

    def from_f64(self, t: float) -> None:
        """Inputs: ``f64`` -> typed buffers, checking every value (see the module docstring);
        only when a value changed since the last call (discrete inputs mostly hold)."""
        np.not_equal(self.f64, self._last, out=self._changed)
        if not self._changed.any():
            return
        copyto, subtract, dot, clip = np.copyto, np.subtract, np.dot, np.clip
        for s in self.segments:
            src, typed = s.f64, s.typed
            copyto(typed, src, casting="unsafe")
            if s.back is not None:           # whole number within the type: round trip
                copyto(s.back, typed, casting="unsafe")
                subtract(s.back, src, out=s.back)
                d = dot(s.back, s.back)
                if d != 0.0:
                    self._raise(s, t)
            if s.clip is not None:           # explicit bounds (declared, Boolean, 64-bit, Float32)
                clip(src, s.lo, s.hi, out=s.clip)
                subtract(s.clip, src, out=s.clip)
                d = dot(s.clip, s.clip)
                if d != 0.0:
                    self._raise(s, t)
            if s.table is not None:          # an enumeration with gaps between its items
                subtract(typed, int(s.lo), out=s.idx, casting="unsafe")
                np.take(s.table, s.idx, out=s.ok, mode="clip")
                if not s.ok.all():
                    self._raise(s, t)
        self._last[...] = self.f64

    def _raise(self, s: _Segment, t: float):
        found = s.violation() or (s.names[0], float(s.f64[0]), "cannot be represented")
        name, value, why = found
        raise FMUError(self.fmu_name, f"input {name!r} ({s.type.name}) cannot take the value "
                                      f"{value!r}: {why}", t=t)


def start_value(v, fmi_version: str, value, fmu_name: str):
    """Check and convert a start value (a scalar or a list for an array) for variable ``v``:
    Real/Float -> float, integers -> int (whole, in range; never through float, so 64-bit
    values stay exact), Boolean -> bool (true/false/0/1), Enumeration -> int (its value or
    item name), String -> str, Binary -> bytes (from a hex string). Raises ``ValueError``."""
    flat = list(np.ravel(np.asarray(value, dtype=object)))
    out = []
    for e in flat:
        out.append(_one_start(v, fmi_version, e))
    return out


def _one_start(v, fmi_version: str, e):
    kind = v.type
    if kind == "String":
        if not isinstance(e, str):
            raise ValueError(f"a String takes text, got {e!r}")
        return e
    if kind == "Binary":
        if isinstance(e, (bytes, bytearray)):
            return bytes(e)
        if not isinstance(e, str):
            raise ValueError(f"a Binary takes a hex string such as '0a1f', got {e!r}")
        try:
            return bytes.fromhex(e)
        except ValueError:
            raise ValueError(f"a Binary takes a hex string such as '0a1f', got {e!r}") from None
    t = TYPES[fmi_version].get(kind)
    if t is None:
        raise ValueError(f"variables of type {kind} cannot be given a start value")
    if kind == "Boolean":
        if isinstance(e, str) and e.lower() in ("true", "false"):
            return e.lower() == "true"
        if isinstance(e, bool) or e in (0, 1):
            return bool(e)
        raise ValueError(f"a Boolean takes true/false (or 1/0), got {e!r}")
    if kind == "Enumeration":
        items = enum_items(v)
        if isinstance(e, str):
            if e not in items:
                raise ValueError(f"{e!r} is not an item of the enumeration (items: "
                                 f"{', '.join(items)})")
            return items[e]
    art = "an" if kind[0] in "AEIO" else "a"     # an Integer, an Enumeration, a UInt8
    if isinstance(e, str) and _EXPONENT_NUMBER.fullmatch(e.strip()):
        e = float(e)
    if isinstance(e, bool) or isinstance(e, str):
        raise ValueError(f"{art} {kind} takes a number, got {e!r}")
    if not t.integral:
        try:
            f = float(e)
        except (TypeError, ValueError):
            raise ValueError(f"{art} {kind} takes a number, got {e!r}") from None
        if t.lo is not None and math.isfinite(f) and not (t.lo <= f <= t.hi):
            raise ValueError(f"{f!r} is outside the range of {kind}")
        return f
    if isinstance(e, float) and not e.is_integer():
        raise ValueError(f"{art} {kind} takes a whole number, got {e!r}")
    try:
        i = int(e)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{art} {kind} takes a whole number, got {e!r}") from None
    bits = np.iinfo(t.dtype) if kind != "Enumeration" else np.iinfo(np.int64 if fmi_version ==
                                                                    "3.0" else np.int32)
    if not bits.min <= i <= bits.max:
        raise ValueError(f"{i} is outside the range [{bits.min}, {bits.max}] of {kind}")
    lo, hi = _declared_bounds(v, t)
    if kind != "Enumeration" and (i < lo or i > hi) and (lo, hi) != (t.lo, t.hi):
        raise ValueError(f"{i} is outside the declared range [{lo:g}, {hi:g}]")
    items = enum_items(v)
    if items and i not in items.values():
        raise ValueError(f"{i} is not an item of the enumeration (items: "
                         + ", ".join(f"{k}={n}" for k, n in items.items()) + ")")
    return i
