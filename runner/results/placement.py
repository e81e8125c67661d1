"""Where the blocks of a diagram picture go: a column (layer) per block and an order and
preferred height inside each column. The wires are routed afterwards (routing.py).

Two engines give the same ``Placement``:

* ``graphviz``: Graphviz's ``dot`` through pygraphviz (``pip install 'fmuloop[graphviz]'``,
  whose wheel carries Graphviz itself): network-simplex layering, crossing minimisation over
  virtual nodes and coordinate assignment, ``rankdir=LR``. Only the node positions are read:
  dot's own orthogonal routing (``splines=ortho``) ignores ports and runs edges through nodes.
* ``builtin`` (the fallback, no dependency): longest-path layers over the wiring with the
  feedback (back) edges of a depth-first search removed, sources as late as possible, order
  inside a layer by barycentre sweeps over the neighbours.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

__all__ = ["Placement", "place", "place_builtin", "place_graphviz", "graphviz_available",
           "back_edges"]

Edge = tuple[str, str]


@dataclass
class Placement:
    """``column[n]`` (0 = left), ``y[n]`` the preferred centre height (px, downwards) of every
    block; blocks of one column are ordered by ``y``. ``engine`` names who placed them."""

    column: dict[str, int]
    y: dict[str, float]
    engine: str


def graphviz_available() -> bool:
    try:
        import pygraphviz  # noqa: F401
    except ImportError:
        return False
    return True


def place(names: Sequence[str], edges: Sequence[Edge], sizes: dict[str, tuple[float, float]],
          engine: str = "auto") -> Placement:
    """Place the blocks ``names`` (``sizes[n] = (width, height)`` in px) linked by ``edges``
    (source block, target block); ``engine``: ``auto`` (graphviz where importable, else
    builtin), ``graphviz`` or ``builtin``."""
    if engine not in ("auto", "graphviz", "builtin"):
        raise ValueError(f"unknown layout engine {engine!r}; expected auto, graphviz or builtin")
    if engine == "graphviz" or (engine == "auto" and graphviz_available()):
        return place_graphviz(names, edges, sizes)
    return place_builtin(names, edges, sizes)


def place_graphviz(names: Sequence[str], edges: Sequence[Edge],
                   sizes: dict[str, tuple[float, float]], gap: float = 40.0) -> Placement:
    """``dot`` (rankdir=LR) on boxes of the blocks' sizes, wires leaving east and entering
    west; columns are dot's ranks (distinct x), heights dot's y."""
    import pygraphviz

    g = pygraphviz.AGraph(directed=True, strict=False, rankdir="LR", nodesep=gap / 72,
                          ranksep=1.2, splines="false")
    for n in names:
        w, h = sizes[n]
        g.add_node(n, shape="box", width=w / 72, height=h / 72, fixedsize="true", label="")
    for a, b in edges:
        g.add_edge(a, b, tailport="e", headport="w")
    g.layout(prog="dot")
    pos = {}
    for n in names:
        x, y = (float(v) for v in g.get_node(n).attr["pos"].split(","))
        pos[n] = (x, -y)                      # dot's y points up
    xs = sorted({round(p[0], 1) for p in pos.values()})
    col = {n: xs.index(round(pos[n][0], 1)) for n in names}
    return Placement(col, {n: pos[n][1] for n in names}, "graphviz")


def back_edges(names: Sequence[str], edges: Sequence[Edge]) -> set[Edge]:
    """Edges closing a cycle in a DFS from the blocks in declaration order (sources first)."""
    succ: dict[str, list[str]] = {n: [] for n in names}
    indeg = {n: 0 for n in names}
    for a, b in edges:
        if b not in succ[a]:
            succ[a].append(b)
            indeg[b] += a != b
    order = [n for n in names if indeg[n] == 0] + [n for n in names if indeg[n] > 0]
    state: dict[str, int] = {}
    back: set[Edge] = set()
    for root in order:
        if root in state:
            continue
        stack = [(root, iter(succ[root]))]
        state[root] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
            elif state.get(nxt) == 1:
                back.add((node, nxt))
            elif nxt not in state:
                state[nxt] = 1
                stack.append((nxt, iter(succ[nxt])))
    return back


def _layers(names: Sequence[str], fwd: list[Edge]) -> dict[str, int]:
    """Longest path over the acyclic ``fwd`` edges; sources moved up to just before their
    first successor (shorter wires)."""
    layer = {n: 0 for n in names}
    for _ in range(len(names)):
        changed = False
        for a, b in fwd:
            if layer[b] < layer[a] + 1:
                layer[b] = layer[a] + 1
                changed = True
        if not changed:
            break
    has_pred = {b for _, b in fwd}
    for n in names:
        succ_layers = [layer[b] for a, b in fwd if a == n]
        if n not in has_pred and succ_layers:
            layer[n] = max(layer[n], min(succ_layers) - 1)
    return layer


def place_builtin(names: Sequence[str], edges: Sequence[Edge],
                  sizes: dict[str, tuple[float, float]], gap: float = 40.0) -> Placement:
    """The fallback placement (module docstring): layers, then four barycentre sweeps, then
    each column stacked around height 0."""
    names = list(names)
    edges = [(a, b) for a, b in edges if a in sizes and b in sizes]
    back = back_edges(names, edges)
    layer = _layers(names, [(a, b) for a, b in edges if (a, b) not in back and a != b])
    cols: dict[int, list[str]] = {}
    for n in names:
        cols.setdefault(layer[n], []).append(n)
    pos = {n: float(i) for col in cols.values() for i, n in enumerate(col)}
    nbrs: dict[str, list[str]] = {n: [] for n in names}
    for a, b in edges:
        if a != b:
            nbrs[a].append(b)
            nbrs[b].append(a)
    for _ in range(4):
        for k in sorted(cols):
            col = cols[k]
            bary = {n: (sum(pos[m] for m in nbrs[n]) / len(nbrs[n]) if nbrs[n] else pos[n])
                    for n in col}
            col.sort(key=lambda n: (bary[n], pos[n]))
            for i, n in enumerate(col):
                pos[n] = float(i)
    y = {}
    for col in cols.values():
        total = sum(sizes[n][1] for n in col) + gap * (len(col) - 1)
        top = -total / 2
        for n in col:
            y[n] = top + sizes[n][1] / 2
            top += sizes[n][1] + gap
    ks = sorted(cols)
    return Placement({n: ks.index(layer[n]) for n in names}, y, "builtin")
