"""Compile a wired diagram once into a flat execution plan.

* every output port is a view into one float64 signal buffer ``sig``; an input is a view of the
  (slice of the) output that drives it, so wiring costs nothing per step;
* continuous states live in one vector ``X`` (derivatives in ``DX``), each block gets views;
* outputs are scheduled per output port from the declared direct feedthrough (a block may be
  visited more than once per pass); a true feedthrough cycle is an algebraic loop
  (``loops.py``): torn, its readers of the tear variables read guesses kept in the value
  buffer between the signals and the states, its visits one contiguous span of the schedule
  that the master solves as one equation (``loop_solver.py``);
* parameters that blocks declare coupled to their drivers' are checked (``couplings.py``).

Errors name the place in the diagram's tree (``PlanError``, ``places.py``); the compile step
writes them as file:line.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fmuloop.blocks.base import Block

from fmuloop.errors import WiringError
from fmuloop.runner.engine.couplings import check_couplings
from fmuloop.runner.engine.loops import AlgebraicLoop, find_loops, port_dependencies
from fmuloop.runner.engine.places import LineOf, PlanError
from fmuloop.runner.engine.refs import PortRef


@dataclass
class Wire:
    src: PortRef
    dst: PortRef
    text: str
    path: tuple  # path in the YAML tree, for the line number


@dataclass
class Slot:
    """One block with the views it is called with."""

    name: str
    blk: Block
    x: tuple
    u: tuple
    y: tuple
    dx: tuple
    sampled: bool = False
    period_steps: int = 0
    z: np.ndarray | None = None


@dataclass
class Plan:
    slots: list[Slot]                      # one per block, in the order of its last visit
    sig: np.ndarray
    X: np.ndarray
    DX: np.ndarray
    out_index: dict[tuple[str, str], tuple[int, tuple[int, ...]]]
    state_index: dict[tuple[str, str], tuple[int, tuple[int, ...]]]
    in_source: dict[tuple[str, str], str] = field(default_factory=dict)
    #: flat views of every input port (the driving output's memory, or zeros if unconnected)
    in_views: dict[tuple[str, str], np.ndarray] = field(default_factory=dict)
    #: [sig, tear guesses, X] in one buffer (sig and X are views of it)
    values: np.ndarray | None = None
    #: the output visits of one pass in evaluation order (per-port schedule): a block whose
    #: output ports become ready at different times appears more than once
    visits: tuple = ()
    #: the algebraic loops, each solved over its span ``visits[start:stop]``
    loops: tuple[AlgebraicLoop, ...] = ()

    def _flat(self, ref: PortRef) -> np.ndarray:
        key = (ref.block, ref.port)
        if key in self.out_index:
            off, shp = self.out_index[key]
            return self.sig[off: off + math.prod(shp)]
        if key in self.in_views:
            return self.in_views[key]
        raise ValueError(f"{ref.block}.{ref.port} is not a port of {ref.block!r}")

    def signal_view(self, ref: PortRef) -> np.ndarray:
        """Flat view of (a slice of) an output or input port (an input reads the signal that
        drives it); ``ValueError`` if unknown or out of range."""
        flat = self._flat(ref)
        a, b = ref.bounds(flat.size)
        return flat[a:b]

    def signal_columns(self, ref: PortRef) -> list[str]:
        """Column names ``block.port[i]`` of the flattened elements the reference covers."""
        a, b = ref.bounds(self._flat(ref).size)
        return [f"{ref.block}.{ref.port}[{i}]" for i in range(a, b)]

    def locate_state(self, i: int) -> tuple[str, str, int]:
        """(block, state, element) of index ``i`` of ``X``."""
        for (blk, st), (off, shp) in self.state_index.items():
            if off <= i < off + math.prod(shp):
                return blk, st, i - off
        return "?", "?", i

    def locate_signal(self, i: int) -> tuple[str, str, int]:
        for (blk, port), (off, shp) in self.out_index.items():
            if off <= i < off + math.prod(shp):
                return blk, port, i - off
        return "?", "?", i


def _check_shape(name: str, what: str, shp: tuple) -> None:
    if len(shp) == 0 or any(s <= 0 for s in shp):
        raise WiringError(f"block {name!r}: {what} has invalid shape {shp}")


def _check_end(w: Wire, ref: PortRef, have: dict, other: dict, kind: str) -> None:
    """The wire's end ``ref`` must be a port of the right direction (``kind``)."""
    if ref.port in have[ref.block]:
        return
    opposite = "input" if kind == "output" else "output"
    hint = f" (it is an {opposite}: wires go output -> input)" \
        if ref.port in other[ref.block] else ""
    raise PlanError(w.path, f"{ref.block!r} has no {kind} port {ref.port!r}{hint}; "
                            f"{kind}s: {', '.join(have[ref.block]) or 'none'}", where=repr(w.text))


def build_plan(blocks: dict[str, Block], wires: list[Wire],
               tears: list[tuple[PortRef, tuple]] = ()) -> Plan:
    """Allocate buffers, resolve every wire to a view, find and tear the algebraic loops
    (``tears``: tear variables the user names, with their path in the diagram tree), and order
    the blocks; ``PlanError`` at the wire or block that is wrong."""
    # --- shapes and buffers
    ins, outs, sts = {}, {}, {}
    for name, blk in blocks.items():
        ins[name], outs[name], sts[name] = blk.in_shapes(), blk.out_shapes(), blk.state_shapes()
        for k, s in outs[name].items():
            _check_shape(name, f"output {k!r}", s)
        for k, s in ins[name].items():
            _check_shape(name, f"input {k!r}", s)
    out_index, off = {}, 0
    for name in blocks:
        for port, shp in outs[name].items():
            out_index[(name, port)] = (off, shp)
            off += math.prod(shp)
    nsig = off
    state_index, off = {}, 0
    for name in blocks:
        for st, shp in sts[name].items():
            state_index[(name, st)] = (off, shp)
            off += math.prod(shp)
    nx = off

    # --- wires -> input views
    drivers: dict[tuple[str, str], Wire] = {}
    for w in wires:
        for ref in (w.src, w.dst):
            if ref.block not in blocks:
                raise PlanError(w.path, f"unknown block {ref.block!r} (blocks: "
                                        f"{', '.join(blocks)})", where=repr(w.text))
        _check_end(w, w.src, outs, ins, "output")
        _check_end(w, w.dst, ins, outs, "input")
        if not w.dst.whole:
            raise PlanError(w.path, f"{w.dst} : a destination must be a whole input port; "
                                    "gather signals with a 'mux' block", where=repr(w.text))
        key = (w.dst.block, w.dst.port)
        if key in drivers:
            first = drivers[key]
            raise PlanError(w.path, f"input {w.dst.block}.{w.dst.port} is driven twice: by "
                                    f"{first.src} (line ", LineOf(first.path),
                            f") and by {w.src}", where=repr(w.text))
        drivers[key] = w
    # before the shape checks, so that (say) a hidden-layer size that differs is reported as
    # the two values, not as the port shapes they make
    check_couplings(blocks, drivers)

    deps = port_dependencies(blocks, drivers)
    loops = find_loops(blocks, drivers, deps,
                       {k: math.prod(shp) for k, (_, shp) in out_index.items()},
                       [((r.block, r.port), path) for r, path in tears])
    # signals, tear guesses and states share one buffer: one reduction per step checks all
    ntear = sum(lp.size for lp in loops)
    values = np.zeros(nsig + ntear + nx)
    sig, X, DX = values[:nsig], values[nsig + ntear:], np.zeros(nx)
    guess, read_guess = nsig, {}
    for lp in loops:
        for t in lp.tears:
            o, _ = out_index[(t.block, t.port)]
            t.y, t.z = sig[o: o + t.size], values[guess: guess + t.size]
            guess += t.size
        tear_of = {(t.block, t.port): t for t in lp.tears}
        for key in lp.readers:
            w = drivers[key]
            read_guess[key] = tear_of[(w.src.block, w.src.port)].z

    slots_by_name: dict[str, Slot] = {}
    in_source, in_views = {}, {}
    for name, blk in blocks.items():
        u = []
        for port, shp in ins[name].items():
            w = drivers.get((name, port))
            if w is None:
                spec = blk.in_ports[port]
                if not getattr(spec, "optional", False):
                    raise PlanError(("blocks", name), f"input {name}.{port} {shp} is not "
                                                      "connected; add a connection "
                                                      f"'<block>.<port> -> {name}.{port}'",
                                    where=f"block {name!r}")
                u.append(np.zeros(shp))
                in_views[(name, port)] = u[-1].reshape(-1)
                continue
            soff, sshp = out_index[(w.src.block, w.src.port)]
            try:
                a, b = w.src.bounds(math.prod(sshp))
            except ValueError as err:
                raise PlanError(w.path, str(err), where=repr(w.text)) from err
            if b - a != math.prod(shp):
                raise PlanError(w.path, f"shape mismatch: {w.src} carries {b - a} element(s) "
                                        f"(shape {sshp if w.src.whole else (b - a,)}), "
                                        f"{name}.{port} expects shape {shp}", where=repr(w.text))
            if w.src.whole and len(sshp) > 1 and sshp != shp:
                raise PlanError(w.path, f"shape mismatch: {w.src} has shape {sshp}, "
                                        f"{name}.{port} expects {shp}", where=repr(w.text))
            # a reader of a tear variable inside its loop reads the guess; the input itself is
            # (logged as) the signal driving it
            in_views[(name, port)] = sig[soff + a: soff + b]
            for lp in loops:
                if name in lp.blocks and (w.src.block, w.src.port) in lp.ports:
                    lp.sources[(name, port)] = ("guess" if (name, port) in read_guess
                                                else "loop", (w.src.block, w.src.port), a, b)
            src = read_guess[(name, port)][a:b] if (name, port) in read_guess \
                else sig[soff + a: soff + b]
            u.append(src.reshape(shp))
            in_source[(name, port)] = str(w.src)
        y = tuple(sig[o: o + math.prod(s)].reshape(s)
                  for (o, s) in (out_index[(name, p)] for p in outs[name]))
        x = tuple(X[o: o + math.prod(s)].reshape(s)
                  for (o, s) in (state_index[(name, k)] for k in sts[name]))
        dx = tuple(DX[o: o + math.prod(s)].reshape(s)
                   for (o, s) in (state_index[(name, k)] for k in sts[name]))
        z = np.zeros(blk.n_event_indicators) if blk.n_event_indicators else None
        slots_by_name[name] = Slot(name, blk, x, tuple(u), y, dx,
                                   sampled=blk.sample_period is not None, z=z)

    visits = schedule(blocks, deps, loops)
    last = {n: i for i, n in enumerate(visits)}
    order = sorted(blocks, key=last.__getitem__)
    return Plan([slots_by_name[n] for n in order], sig, X, DX, out_index, state_index, in_source,
                in_views, values, tuple(slots_by_name[n] for n in visits), tuple(loops))


def schedule(blocks: dict[str, Block], deps, loops: list[AlgebraicLoop] = ()) -> list[str]:
    """The visit order of the blocks' ``output`` calls, computed per output port.

    An output port can be evaluated once the output ports driving the inputs it reads
    (``feedthrough``; ``deps``, ``loops.port_dependencies``) are. A block whose ports become
    ready at different times is visited more than once per pass (``output`` is pure, so an
    early visit only has to get its ready ports right; the last visit gets them all), so only
    true feedthrough cycles are algebraic loops. Greedy and deterministic: visit the first
    block (diagram order) whose remaining ports are all ready; failing that, an algebraic loop
    whose inputs from outside are ready (its ports in signal-flow order from the tear guesses,
    one contiguous span whose bounds are set on the loop); failing that, the first block with
    some ready port. Returns block names, a name repeated for each extra visit."""
    names = list(blocks)
    loop_of = {n: lp for lp in loops for n in lp.ports}
    done: set[tuple[str, str]] = set()
    left = {n: [p for p in blocks[n].out_ports if (n, p) not in loop_of] for n in names}
    visits: list[str] = []
    pending = [n for n in names if left[n] or not blocks[n].out_ports]   # sinks: one visit
    waiting = list(loops)
    while pending or waiting:
        ready = {n: [p for p in left[n] if all(d in done for d, _ in deps[(n, p)])]
                 for n in pending}
        pick = next((n for n in pending if len(ready[n]) == len(left[n])), None)
        lp = None
        if pick is None:
            lp = next((lp for lp in waiting if all(
                d in done or d in lp.ports for n in lp.ports for d, _ in deps[n])), None)
        if lp is not None:
            lp.start = len(visits)
            visits += _loop_visits(lp, deps)
            lp.stop = len(visits)
            done.update(lp.ports)
            waiting.remove(lp)
            continue
        if pick is None:
            pick = next(n for n in pending if ready[n])
        visits.append(pick)
        done.update((pick, p) for p in ready[pick])
        left[pick] = [p for p in left[pick] if p not in ready[pick]]
        if not left[pick]:
            pending.remove(pick)
    return visits


def _loop_visits(lp: AlgebraicLoop, deps) -> list[str]:
    """The visits that evaluate loop ``lp``'s ports from its tear guesses: the same greedy
    order on the loop's ports, a port waiting only for ports of the loop that are not torn."""
    torn = {(t.block, t.port) for t in lp.tears}
    inner = {n: [d for d, _ in deps[n] if d in lp.ports and d not in torn] for n in lp.ports}
    left = {b: [p for bb, p in lp.ports if bb == b] for b in lp.blocks}
    done: dict = {}
    visits: list[str] = []
    pending = list(lp.blocks)
    while pending:
        ready = {b: [p for p in left[b] if all(d in done for d in inner[(b, p)])]
                 for b in pending}
        pick = next((b for b in pending if len(ready[b]) == len(left[b])), None) \
            or next(b for b in pending if ready[b])
        visits.append(pick)
        done.update(((pick, p), None) for p in ready[pick])
        left[pick] = [p for p in left[pick] if p not in ready[pick]]
        if not left[pick]:
            pending.remove(pick)
    lp.order = tuple(done)
    return visits


def check_sample_periods(plan: Plan, h: float) -> None:
    """Sampled blocks must hit on the fixed step grid: period = m * step, m >= 1 integer
    (``PlanError`` of the diagram file)."""
    for s in plan.slots:
        if not s.sampled:
            continue
        Ts = float(s.blk.sample_period)
        if not (Ts > 0 and math.isfinite(Ts)):
            raise PlanError(None, f"block {s.name!r}: sample period {Ts} must be positive")
        m = round(Ts / h)
        if m < 1 or abs(m * h - Ts) > 1e-9 * max(Ts, h):
            raise PlanError(None, f"block {s.name!r}: sample period {Ts:g} s is not a whole "
                                  f"multiple of simulation.step {h:g} s")
        s.period_steps = m
