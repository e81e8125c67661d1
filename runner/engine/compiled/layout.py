"""A block's kernel arguments as data rows of the compiled loop.

The generated loop (codegen.py) does not hold a block's views, parameters and work arrays as
arguments of its own: every value a kernel call takes is written into a *row* of two flat
tables, ``I`` (int64) and ``F`` (float64), and the loop rebuilds the call from the row:

* a float is one column of ``F`` (``F[of + c]``), an int or bool one of ``I``;
* a C-contiguous float64 or int64 array of rank 1 or 2 is its address and its dimensions in
  ``I``, rebuilt as an array over the same memory (``f64v(I[oi + c], I[oi + c + 1])``), so a
  kernel writes where the block's own array is: Python and compiled code see one memory;
* a tuple (or an importable ``typing.NamedTuple``) is rebuilt from its items;
* anything else (a ``numpy.random.Generator``) is *opaque*: passed as an item of the tuple
  ``ext`` and named by its position there.

Two blocks whose calls have the same *key* (the same kernels, and arguments of the same
structure: types, ranks, tuple shapes, NamedTuple classes) share one call site in the loop,
which runs over their rows (``codegen.py``): compile time and machine code grow with the number
of distinct keys, not of blocks. A block with an opaque value has a key of its own.

Row columns 0 and 1 of ``I`` are the slot's index in the plan and its period in steps (1 for a
continuous block); the service callback (service.py) finds the block from column 0.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass, field

import numpy as np

#: the leading int columns of every row
SLOT, PERIOD = 0, 1

#: the array constructors of the generated module by (dtype, rank)
_ARRAY = {("f8", 1): "f64v", ("f8", 2): "f64m", ("i8", 1): "i64v", ("i8", 2): "i64m"}


@dataclass
class Row:
    """The int and float columns of one row, and the opaque values it refers to (their
    positions in the loop's ``ext`` tuple start at ``ext_base``)."""

    ints: list = field(default_factory=list)
    floats: list = field(default_factory=list)
    opaque: list = field(default_factory=list)
    ext_base: int = 0
    keep: list = field(default_factory=list)          # the arrays the addresses point into

    def int_col(self, v: int) -> int:
        self.ints.append(int(v))
        return len(self.ints) - 1

    def float_col(self, v: float) -> int:
        self.floats.append(float(v))
        return len(self.floats) - 1


def import_name(obj) -> tuple[str, str] | None:
    """(module, name) under which ``obj`` (a function or class) can be imported, or None."""
    mod, name = getattr(obj, "__module__", None), getattr(obj, "__qualname__", "")
    if not mod or "." in name or "<" in name:
        return None
    m = sys.modules.get(mod)
    return (mod, name) if m is not None and getattr(m, name, None) is obj else None


def _namedtuple(cls) -> bool:
    return issubclass(cls, tuple) and hasattr(cls, "_fields") and cls is not tuple


def encode(v, row: Row, classes: dict) -> tuple[tuple, str]:
    """(key, expression) of value ``v``, its columns appended to ``row``. ``classes`` collects
    the NamedTuple classes the expression names: {class: name in the generated module}."""
    if isinstance(v, (bool, np.bool_)):
        return ("b",), f"(I[oi + {row.int_col(int(v))}] != 0)"
    if isinstance(v, (int, np.integer)) and -2 ** 63 <= int(v) < 2 ** 63:
        return ("i",), f"I[oi + {row.int_col(int(v))}]"
    if isinstance(v, float):
        return ("f",), f"F[of + {row.float_col(v)}]"
    if isinstance(v, np.ndarray):
        ctor = _ARRAY.get((v.dtype.str[1:], v.ndim))
        if ctor is not None and v.flags.c_contiguous and v.dtype.isnative:
            row.keep.append(v)
            cols = [row.int_col(v.ctypes.data)] + [row.int_col(d) for d in v.shape]
            return ("a", ctor), f"{ctor}(" + ", ".join(f"I[oi + {c}]" for c in cols) + ")"
    if v is None:
        return ("none",), "None"
    if isinstance(v, tuple):
        cls = type(v)
        parts = [encode(e, row, classes) for e in v]
        keys = tuple(k for k, _ in parts)
        items = ", ".join(e for _, e in parts)
        if cls is tuple:
            return ("t", keys), f"({items}{',' if len(parts) == 1 else ''})"
        if _namedtuple(cls) and import_name(cls) is not None:
            name = classes.setdefault(cls, f"T{len(classes)}")
            return ("n", cls, keys), f"{name}({items})"
    row.opaque.append(v)
    return ("o", type(v).__name__), f"ext[{row.ext_base + len(row.opaque) - 1}]"
