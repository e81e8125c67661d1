"""Algebraic loops of a diagram: found on the per-port feedthrough graph and torn.

The graph has one node per output port and an edge from each output port to every output port
that reads it directly (a wire into an input the reading port's ``feedthrough`` lists). Its
strongly connected components (Tarjan) with more than one port, or one port reading itself,
are the algebraic loops. Each loop is *torn*: a set of its output ports (the tear variables)
whose readers inside the loop read a guess ``z`` instead (a region of the plan's value buffer
of its own), so that the loop's other ports follow from ``z`` in signal-flow order and the
loop becomes the equation ``g(z) - z = 0`` that ``loop_solver.py`` solves at every evaluation
point. The tear set is a feedback vertex set of the loop's ports: the ports the user names
(``simulation.algebraic_loops.tear``) first, then greedily, on each cycle-carrying component
left, the port that closes the most paths per element it adds (in-degree x out-degree / size;
then the smaller port, then diagram order), until no cycle is left.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fmuloop.runner.engine.places import PlanError

Node = tuple[str, str]                       # (block, output port)


@dataclass(eq=False)
class Tear:
    """One tear variable: output port ``block.port`` of ``size`` elements; ``z`` is the guess
    its readers in the loop see, ``y`` the port's own (computed) signal; both flat views, set
    by ``graph.build_plan``."""

    block: str
    port: str
    size: int
    z: np.ndarray | None = None
    y: np.ndarray | None = None

    def __str__(self) -> str:
        return f"{self.block}.{self.port}"


@dataclass(eq=False)
class AlgebraicLoop:
    """One algebraic loop: its output ports and blocks, one cycle through it (port names in
    signal-flow order, for messages), its tear variables, and the span ``visits[start:stop]``
    of the plan's visits that evaluates it (set by the schedule)."""

    index: int
    ports: tuple[Node, ...]
    blocks: tuple[str, ...]
    cycle: list[str]
    tears: tuple[Tear, ...]
    named: frozenset = frozenset()
    start: int = 0
    stop: int = 0
    #: the input ports (block, input) of the loop's blocks that read a tear's guess
    readers: tuple[Node, ...] = field(default_factory=tuple)
    #: the loop's ports in the order its span evaluates them (signal flow from the guesses)
    order: tuple[Node, ...] = ()
    #: per input (block, input) of its blocks driven from inside the loop: ("guess", tear
    #: node, a, b) or ("loop", driving port, a, b), [a:b] the slice of the driver
    sources: dict = field(default_factory=dict)

    @property
    def size(self) -> int:
        """The number of unknowns (elements of the tear variables)."""
        return sum(t.size for t in self.tears)

    @property
    def name(self) -> str:
        return f"algebraic loop {self.index} ({' -> '.join(self.cycle)})"

    def describe(self) -> str:
        """One line for ``fmuloop validate``."""
        tears = ", ".join(f"{t} ({t.size} element{'s' * (t.size != 1)}"
                          f"{', named' if (t.block, t.port) in self.named else ''})"
                          for t in self.tears)
        return (f"algebraic loop {self.index}: {' -> '.join(self.cycle)} "
                f"[{len(self.blocks)} block{'s' * (len(self.blocks) != 1)}]; tear: {tears}")


def port_dependencies(blocks: dict, drivers: dict) -> dict[Node, list[tuple[Node, str]]]:
    """For every output port, the output ports it reads directly, each with the label
    ``src -> block.input ~> block.port`` that names the edge in messages."""
    deps: dict[Node, list[tuple[Node, str]]] = {}
    for name, blk in blocks.items():
        for port in blk.out_ports:
            reads = blk.feedthrough.get(port, ())
            deps[(name, port)] = [((w.src.block, w.src.port),
                                   f"{w.src} -> {name}.{inp} ~> {name}.{port}")
                                  for inp in reads
                                  if (w := drivers.get((name, inp))) is not None]
    return deps


def strongly_connected(nodes: list[Node], succ: dict[Node, list[Node]]) -> list[list[Node]]:
    """Tarjan's strongly connected components of the graph ``succ`` on ``nodes`` (iterative,
    so a long chain cannot exhaust the recursion limit), each in ``nodes`` order."""
    index: dict[Node, int] = {}
    low: dict[Node, int] = {}
    on, stack, out = set(), [], []
    for root in nodes:
        if root in index:
            continue
        work = [(root, iter(succ.get(root, ())))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            nxt = next(it, None)
            if nxt is not None:
                if nxt not in index:
                    index[nxt] = low[nxt] = len(index)
                    stack.append(nxt)
                    on.add(nxt)
                    work.append((nxt, iter(succ.get(nxt, ()))))
                elif nxt in on:
                    low[v] = min(low[v], index[nxt])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                order = {n: i for i, n in enumerate(nodes)}
                out.append(sorted(comp, key=order.__getitem__))
    return out


def _cyclic(comp: list[Node], succ: dict[Node, list[Node]]) -> bool:
    return len(comp) > 1 or comp[0] in succ.get(comp[0], ())


def _successors(deps, keep: set[Node], cut: set[Node]) -> dict[Node, list[Node]]:
    """Edges reader <- read as read -> reader among ``keep``, without the edges out of ``cut``."""
    succ: dict[Node, list[Node]] = {n: [] for n in keep}
    for n in keep:
        for d, _ in deps[n]:
            if d in keep and d not in cut and n not in succ[d]:
                succ[d].append(n)
    return succ


def choose_tears(comp: list[Node], deps, sizes: dict[Node, int], named: set[Node]) -> list[Node]:
    """A feedback vertex set of the loop ``comp``: ``named`` first, then greedy (module
    docstring)."""
    order = {n: i for i, n in enumerate(comp)}
    keep = set(comp)
    tears = [n for n in comp if n in named]
    while True:
        succ = _successors(deps, keep, set(tears))
        left = [c for c in strongly_connected(comp, succ) if _cyclic(c, succ)]
        if not left:
            return sorted(tears, key=order.__getitem__)
        sub = set(left[0])
        indeg = {n: 0 for n in sub}
        for n in sub:
            for m in succ[n]:
                if m in sub:
                    indeg[m] += 1
        outdeg = {n: sum(m in sub for m in succ[n]) for n in sub}
        best = min(sub, key=lambda n: (-indeg[n] * outdeg[n] / sizes[n], sizes[n], order[n]))
        tears.append(best)


def find_loops(blocks: dict, drivers: dict, deps, sizes: dict[Node, int],
               named: list[tuple[Node, tuple]] = ()) -> list[AlgebraicLoop]:
    """The algebraic loops of the diagram with their tear variables and the inputs that read
    the tears' guesses. ``named`` are user tear variables (node, path in the diagram tree); one
    that is no output port on a loop is a ``PlanError`` at its path."""
    nodes = list(deps)
    succ = _successors(deps, set(nodes), set())
    comps = [c for c in strongly_connected(nodes, succ) if _cyclic(c, succ)]
    on_loop = {n: i for i, c in enumerate(comps) for n in c}
    for node, path in named:
        if node not in deps:
            raise PlanError(path, f"tear variable {node[0]}.{node[1]} is not an output port "
                                  f"(outputs of {node[0]!r}: "
                                  f"{', '.join(p for b, p in deps if b == node[0]) or 'none'})")
        if node not in on_loop:
            where = "; the diagram has no algebraic loop" if not comps else (
                "; ports on loops: " + ", ".join(f"{b}.{p}" for c in comps for b, p in c))
            raise PlanError(path, f"tear variable {node[0]}.{node[1]} is on no algebraic "
                                  f"loop{where}")
    named_set = {n for n, _ in named}
    loops = []
    for i, comp in enumerate(comps):
        members = set(comp)
        tear_nodes = choose_tears(comp, deps, sizes, named_set & members)
        cycle = cycle_ports(comp, deps)
        readers = []
        for (blk, port) in comp:
            reads = blocks[blk].feedthrough.get(port, ())
            for inp in reads:
                w = drivers.get((blk, inp))
                if w is not None and (w.src.block, w.src.port) in tear_nodes \
                        and (blk, inp) not in readers:
                    readers.append((blk, inp))
        order = list(dict.fromkeys(b for b, _ in comp))
        loops.append(AlgebraicLoop(
            index=i + 1, ports=tuple(comp), blocks=tuple(n for n in blocks if n in order),
            cycle=cycle, tears=tuple(Tear(b, p, sizes[(b, p)]) for b, p in tear_nodes),
            named=frozenset(named_set & members), readers=tuple(readers)))
    return loops


def cycle_ports(nodes: list[Node], deps) -> list[str]:
    """One feedthrough cycle among the output ports ``nodes``, as port names in signal-flow
    order: ``src.out -> dst.in ~> dst.out -> ...`` ending where it started."""
    todo = set(nodes)
    # walk backwards along dependencies inside ``nodes`` until a port repeats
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
