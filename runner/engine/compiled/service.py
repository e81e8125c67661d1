"""The compiled loop's way back into Python: one C callback, ``service(site, code, t)``.

The generated loop (codegen.py) calls it in place, with the GIL taken by ctypes for the call:

* a kernel returned a status (``code`` != 0): the block's ``kernel_status`` does what its
  Python method would have done with it (blocks.base: raise the block's error, or do the work
  in Python: a delay line growing its history, an FMU deferring a termination);
* a method the block has no kernel for (``code`` = ``codegen.PYTHON``): the block's Python
  method runs on its views (a block without kernels, at its sample hits or in every stage);
* ``phases.EVENT_STEP``: a step with an event in it, taken by the interpreted master's event
  step (``Master._advance_with_events``: event location, the FMI event iteration);
  ``phases.STEP_EVENT``: a step event asked for after a step (``Master._handle_event``).

It returns 0 to go on, 2 for a ``step_completed`` that asks for an event, 3 after an accept
in Python replaced an array of a block whose arguments the loop decoded before it (the loop
returns RESUME and is entered again after that accept), and 1 after an exception, which it
keeps (``error``) for the master to raise once the loop has returned: an exception must not
unwind through machine code. After Python ran, the rows of the block (layout.py: a replaced
array has a new address) and the next event times are written again.
"""
from __future__ import annotations

import ctypes

from fmuloop.runner.engine.compiled import codegen, phases
from fmuloop.runner.engine.compiled import program as P

_SERVICE = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_int64, ctypes.c_int64, ctypes.c_double)


class Service:
    """The callback of one compiled run (``address`` is what the loop gets as ``svc``)."""

    def __init__(self, master, prog: P.Program, zn: dict, statics: set = frozenset()):
        self.master, self.prog, self.zn, self.statics = master, prog, zn, statics
        self.error: BaseException | None = None
        self._fn = _SERVICE(self._call)
        self.address = ctypes.cast(self._fn, ctypes.c_void_p).value
        self.calls = 0

    def _call(self, site: int, code: int, t: float) -> int:
        self.calls += 1
        try:
            return self._serve(site, code, t)
        except BaseException as err:  # noqa: BLE001 -- raised by the master after the loop
            if self.error is None:
                self.error = err
            return 1

    def _serve(self, site: int, code: int, t: float) -> int:
        m = self.master
        if site == phases.EVENT_STEP:
            m._advance_with_events(t, m.h)
            m.next_events()
            return 0
        if site == phases.STEP_EVENT:
            m._handle_event(t, "step")
            m.next_events()
            return 0
        slot, method = P.split_site(site)
        s = m.plan.slots[slot]
        name = P.BLOCK_METHOD[method]
        views = self._views(s, method)
        if code == codegen.PYTHON:
            out = getattr(s.blk, name)(t, *views)
        else:
            out = s.blk.kernel_status(name, int(code), t, *views)
        changed = P.refresh(self.prog, m.plan, slot, self.zn)
        m.next_events()
        if changed and slot in self.statics:      # decoded before the loop: enter it again
            if method != P.ACCEPT:
                from fmuloop.errors import SolverError
                raise SolverError(f"block {s.name!r} replaced an array of its kernels in its "
                                  f"Python {name}: the compiled loop allows that in accept "
                                  "only")
            return 3
        return 2 if method == P.STEP_COMPLETED and out else 0

    def _views(self, s, method: int) -> tuple:
        views = []
        for v in P.VIEWS[method]:
            if v == "zn":
                views.append(self.zn[id(s)])
            else:
                views.append(getattr(s, v))
        return tuple(views)
