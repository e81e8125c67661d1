"""Compile a wired diagram once into a flat execution plan.

* every output port is a view into one float64 signal buffer ``sig``; an input is a view of the
  (slice of the) output that drives it, so wiring costs nothing per step;
* continuous states live in one vector ``X`` (derivatives in ``DX``), each block gets views;
* outputs are scheduled per output port from the declared direct feedthrough (a block may be
  visited more than once per pass); only a true feedthrough cycle raises
  ``AlgebraicLoopError``, naming the ports along it;
* parameters that blocks declare coupled to their drivers' are checked (``couplings.py``).

Errors name the place in the diagram's tree (``PlanError``, ``places.py``); the compile step
writes them as file:line.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fmuloop.blocks.base import Block

from fmuloop.errors import AlgebraicLoopError, WiringError
from fmuloop.runner.engine.couplings import check_couplings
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
    #: [sig, X] in one buffer (sig and X are views of it)
    values: np.ndarray | None = None
    #: the output visits of one pass in evaluation order (per-port schedule): a block whose
    #: output ports become ready at different times appears more than once
    visits: tuple = ()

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


def build_plan(blocks: dict[str, Block], wires: list[Wire]) -> Plan:
    """Allocate buffers, resolve every wire to a view, and order the blocks; ``PlanError`` at
    the wire or block that is wrong."""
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
    # signals and states share one buffer so one reduction per step checks both for NaN/Inf
    values = np.zeros(nsig + off)
    sig, X, DX = values[:nsig], values[nsig:], np.zeros(off)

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
            u.append(sig[soff + a: soff + b].reshape(shp))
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
        for port, view in zip(ins[name], u):
            in_views[(name, port)] = view.reshape(-1)

    visits = schedule(blocks, drivers)
    last = {n: i for i, n in enumerate(visits)}
    order = sorted(blocks, key=last.__getitem__)
    return Plan([slots_by_name[n] for n in order], sig, X, DX, out_index, state_index, in_source,
                in_views, values, tuple(slots_by_name[n] for n in visits))


def schedule(blocks: dict[str, Block], drivers: dict[tuple[str, str], Wire]) -> list[str]:
    """The visit order of the blocks' ``output`` calls, computed per output port.

    An output port can be evaluated once the output ports driving the inputs it reads
    (``feedthrough``) are. A block whose ports become ready at different times is visited more
    than once per pass (``output`` is pure, so an early visit only has to get its ready ports
    right; the last visit gets them all), so only true feedthrough cycles are algebraic loops.
    Greedy and deterministic: visit the first block (diagram order) whose remaining ports are all
    ready; failing that, the first block with some ready port. Returns block names, a name
    repeated for each extra visit; a cycle raises ``AlgebraicLoopError`` naming its ports."""
    names = list(blocks)
    deps: dict[tuple[str, str], list[tuple[tuple[str, str], str]]] = {}
    for name in names:
        blk = blocks[name]
        for port in blk.out_ports:
            reads = blk.feedthrough.get(port, ())
            deps[(name, port)] = [((w.src.block, w.src.port),
                                   f"{w.src} -> {name}.{inp} ~> {name}.{port}")
                                  for inp in reads
                                  if (w := drivers.get((name, inp))) is not None]
    done: set[tuple[str, str]] = set()
    left = {n: [p for p in blocks[n].out_ports] for n in names}
    visits: list[str] = []
    pending = list(names)
    while pending:
        ready = {n: [p for p in left[n] if all(d in done for d, _ in deps[(n, p)])]
                 for n in pending}
        pick = next((n for n in pending if len(ready[n]) == len(left[n])), None)
        if pick is None:
            pick = next((n for n in pending if ready[n]), None)
        if pick is None:
            raise AlgebraicLoopError(_find_cycle(
                [(n, p) for n in pending for p in left[n]], deps))
        visits.append(pick)
        done.update((pick, p) for p in ready[pick])
        left[pick] = [p for p in left[pick] if p not in ready[pick]]
        if not left[pick]:
            pending.remove(pick)
    return visits


def _find_cycle(nodes: list[tuple[str, str]],
                deps: dict[tuple[str, str], list[tuple[tuple[str, str], str]]]) -> list[str]:
    """One feedthrough cycle among the unfinished output ports ``nodes``, as port names in
    signal-flow order: ``src.out -> dst.in ~> dst.out -> ...`` ending where it started."""
    todo = set(nodes)
    # walk backwards along unfinished dependencies until a port repeats
    cur, path, seen = nodes[0], [], {}
    while cur not in seen:
        seen[cur] = len(path)
        d, label = next((d, lab) for d, lab in deps[cur] if d in todo)
        path.append(label)
        cur = d
    labels = path[seen[cur]:][::-1]                 # forward (signal-flow) order
    ports: list[str] = []
    for lab in labels:
        src, rest = lab.split(" -> ")
        dst_in, dst_out = rest.split(" ~> ")
        if not ports:
            ports.append(src)
        ports += [dst_in, dst_out]
    ports[-1] = ports[0] if ports[-1].split("[")[0] == ports[0].split("[")[0] else ports[-1]
    return ports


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
