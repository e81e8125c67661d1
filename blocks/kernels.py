"""The kernels of a block (the contract is in :mod:`fmuloop.blocks.base`): the ``Kernels``
declaration and how the runners find a block's kernel functions for a runtime method."""
from __future__ import annotations

from typing import Any, Callable, NamedTuple

Kernel = Callable[..., "int | None"]


class Kernels(NamedTuple):
    """A block's kernel functions per runtime method (see the module docstring); each entry is
    ``None``, a function or a tuple of functions (normalised to a tuple by ``kernels``)."""

    output: Any = None
    derivative: Any = None
    update: Any = None
    accept: Any = None
    #: blocks with events (model-exchange FMUs): ``event_indicators(t, x, u, z, p, w)`` fills
    #: the indicators ``z``; ``step_completed(t, x, u, p, w)`` returns 1 to ask for an event
    #: after a step, 0 not to (any other value is a status, as for every kernel)
    event_indicators: Any = None
    step_completed: Any = None


#: the runtime methods that may have kernels
KERNEL_METHODS = Kernels._fields
#: the views (slot attributes) a kernel of each runtime method gets after ``t``
KERNEL_VIEWS = {"output": ("x", "u", "y"), "derivative": ("x", "u", "dx"),
                "update": ("x", "u"), "accept": ("x", "u"), "event_indicators": ("x", "u", "z"),
                "step_completed": ("x", "u")}


def kernel_functions(blk, method: str, own: bool = True) -> tuple[Kernel, ...]:
    """The kernel functions of ``blk`` for ``method`` (empty if none). With ``own`` (what the
    runners use) also empty when the block's class changed a runtime method without declaring
    kernels of its own: inherited kernels are then not its math."""
    ks = blk.kernels
    if ks is None or (own and not getattr(type(blk), "_kernels_own", True)):
        return ()
    entry = getattr(ks, method)
    if entry is None:
        return ()
    return tuple(entry) if isinstance(entry, (tuple, list)) else (entry,)


#: the base class's runtime methods (``set_base_methods``, called by blocks/base.py)
_BASE_METHODS: dict[str, Any] = {}


def set_base_methods(base: type) -> None:
    """Note the runtime methods of the block base class, against which ``overrides`` tells a
    block's own methods (base.py calls it once, so this module need not import base.py)."""
    _BASE_METHODS.update({m: getattr(base, m) for m in (*KERNEL_METHODS, "next_event_time")})


def overrides(blk, method: str) -> bool:
    """True when the block's class defines its own Python ``method`` (not the base class's)."""
    return getattr(type(blk), method) is not _BASE_METHODS[method]


def method_calls(blk, method: str, *views) -> tuple[tuple, ...]:
    """The calls the master makes for ``method`` with these views: ``(kernel, *views, p, w)``
    per kernel function when the block has kernels and does not override the method, else
    ``((bound method, *views),)``. Valid after ``start()`` (it reads ``kernel_args()``)."""
    ks = kernel_functions(blk, method)
    if ks and not overrides(blk, method):
        p, w = blk.kernel_args()
        return tuple((k, *views, p, w) for k in ks)
    return ((getattr(blk, method), *views),)


def has_method(blk, method: str) -> bool:
    """True when ``method`` does something for this block: a kernel or an override."""
    return bool(kernel_functions(blk, method)) or overrides(blk, method)


def own_kernels(cls) -> bool:
    """Whether ``cls``'s kernels (own or inherited) are its math: False for a class that
    defines a runtime method without declaring ``kernels`` or ``_make_kernels`` itself."""
    own = cls.__dict__
    if "kernels" in own or "_make_kernels" in own:
        return True
    if any(m in own for m in KERNEL_METHODS):
        return False
    return getattr(cls.__mro__[1], "_kernels_own", True)
