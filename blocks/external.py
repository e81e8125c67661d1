"""Signals written from outside the diagram: the inputs of an exported FMU, the Python API."""
from __future__ import annotations

import numpy as np

from .base import Block, Kernels, Port, as_count
from .kernelops import copy_into


def external_input_output(t, x, u, y, p, w):
    (out,), (value,) = y, w
    copy_into(out, value)


class ExternalInput(Block):
    """A signal whose value is written from outside the diagram, held between writes.

    Equations
    ---------
    none: y = value (the array ``value`` as last written by the caller).

    Ports
    -----
    y : (n,) or (rows, cols), unitless (the unit of what the caller writes).

    States
    ------
    none.

    Parameters
    ----------
    shape : int >= 1, or [rows, cols], the shape of y.
    value : scalar or array of that shape, the value until the first write (default 0).

    Choices
    -------
    The block holds what was written last (zero-order hold between writes); writes go to the
    ``value`` array in place (``blk.value[...] = u``), which the output kernel reads (also
    in compiled code: it is the kernel's work array). ``fmuloop export`` puts one on every
    input of the exported part, and the exported FMU writes its inputs there at each
    communication point.
    """

    type_name = "external_input"
    kernels = Kernels(output=external_input_output)

    def __init__(self, *, shape=1, value=0.0):
        dims = [shape] if np.ndim(shape) == 0 else list(shape)
        if not 1 <= len(dims) <= 2:
            raise self.param_error("shape", f"must be an integer or [rows, cols], got {shape!r}")
        dims = [as_count(self, "shape", d) for d in dims]
        self.out_ports = {"y": Port(dims[0] if len(dims) == 1 else tuple(dims))}
        v = np.asarray(value, dtype=float)
        try:
            self.value = np.array(np.broadcast_to(v, tuple(dims)), dtype=float)
        except ValueError as err:
            raise self.param_error("value", f"has shape {v.shape}, expected {tuple(dims)} (or "
                                            "a scalar)") from err
        if not np.all(np.isfinite(self.value)):
            raise self.param_error("value", "must be finite")
        self.kernel_work = (self.value,)      # written in place by the caller
