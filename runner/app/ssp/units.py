"""Affine maps y = factor x + offset: SSP's LinearTransformation and its unit conversions.

A unit's ``BaseUnit`` (SSP 1.0 section 5.3.4, the same as FMI 2.0 section 2.2.2) gives its SI
exponents and ``value_SI = factor * value + offset``; converting a value from unit ``a`` to unit
``b`` of the same exponents is therefore the affine map
``x_b = (factor_a x_a + offset_a - offset_b) / factor_b``. Units of different exponents do not
convert (an error naming both). A LinearTransformation is applied after the unit conversion of
its connection (SSP's common content, LinearTransformation: "target = factor * source +
offset", the source already converted to the target's unit).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

_EXPONENTS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclass(frozen=True)
class Affine:
    """y = factor * x + offset."""

    factor: float = 1.0
    offset: float = 0.0

    @property
    def identity(self) -> bool:
        return self.factor == 1.0 and self.offset == 0.0

    def then(self, after: "Affine") -> "Affine":
        """The map x -> after(self(x))."""
        return Affine(after.factor * self.factor, after.factor * self.offset + after.offset)

    def __call__(self, x: float) -> float:
        return self.factor * x + self.offset


IDENTITY = Affine()
_PASS = ("; suppressUnitConversion=\"true\" on the connection passes the value unchanged (as "
         "fmpy and libcosim, which ignore units, do)")


@dataclass(frozen=True)
class BaseUnit:
    """SI exponents (kg, m, s, A, K, mol, cd, rad) and the factor/offset to SI."""

    exponents: tuple[int, ...] = (0,) * 8
    factor: float = 1.0
    offset: float = 0.0

    def text(self) -> str:
        e = " ".join(f"{n}^{x}" for n, x in zip(_EXPONENTS, self.exponents) if x) or "1"
        return e + (f" x {self.factor:g}" if self.factor != 1 else "") + \
            (f" + {self.offset:g}" if self.offset else "")


def base_unit(get) -> BaseUnit:
    """A ``BaseUnit`` from an attribute getter ``get(name) -> str | None`` (an XML element's
    ``get``, or ``getattr`` on fmpy's ``BaseUnit``); raises ValueError for a bad number."""
    exps = []
    for n in _EXPONENTS:
        raw = get(n)
        exps.append(int(raw) if raw not in (None, "") else 0)
    factor, offset = get("factor"), get("offset")
    f = float(factor) if factor not in (None, "") else 1.0
    o = float(offset) if offset not in (None, "") else 0.0
    if not (math.isfinite(f) and f != 0 and math.isfinite(o)):
        raise ValueError(f"factor {f!r} and offset {o!r} must be finite, the factor not 0")
    return BaseUnit(tuple(exps), f, o)


def fmu_units(md) -> dict[str, BaseUnit]:
    """The unit definitions of an FMU's model description (units without a BaseUnit are
    dimensionless with factor 1)."""
    out = {}
    for u in getattr(md, "unitDefinitions", None) or []:
        b = u.baseUnit
        try:
            out[u.name] = base_unit(lambda n: None if b is None else getattr(b, n, None))
        except ValueError:
            continue
    return out


def conversion(a: str, b: str, units_a: dict, units_b: dict) -> Affine | str:
    """The affine map from unit ``a`` to unit ``b`` (looked up in ``units_a`` / ``units_b``,
    each falling back to the other), or the reason there is none, as a text."""
    if a == b:
        return IDENTITY
    ua = units_a.get(a) or units_b.get(a)
    ub = units_b.get(b) or units_a.get(b)
    missing = [n for n, u in ((a, ua), (b, ub)) if u is None]
    if missing:
        return (f"the unit {missing[0]!r} has no definition (a Unit with a BaseUnit in the "
                f"SSD's Units or the FMU's UnitDefinitions), so {a!r} cannot be converted to "
                f"{b!r}{_PASS}")
    if ua.exponents != ub.exponents:
        return (f"the units {a!r} ({ua.text()}) and {b!r} ({ub.text()}) measure different "
                f"quantities; no conversion is linear between them{_PASS}")
    return Affine(ua.factor / ub.factor, (ua.offset - ub.offset) / ub.factor)
