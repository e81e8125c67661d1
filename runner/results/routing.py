"""The geometry of a diagram picture: block boxes with their ports on the sides, and
orthogonal wires that never leave the canvas and never cross a block.

The blocks stand in columns (placement.py); a *channel* is the free strip left of each column
(and right of the last). A wire leaves its source's output port (right side) into the next
channel, crosses every column between it and its target through a *gap* of that column (above,
between or below its blocks), jogging vertically only inside channels, and enters the target's
input port (left side). A feedback wire (target column <= source column) turns back in the
channel right of its source and crosses the columns from there to its target's, the target's
own included, so it runs around the blocks. Since vertical segments lie only in channels and
horizontal ones only at a port's height (beside its own block) or inside a gap, no segment can
enter a block: the guarantee is by construction, whatever the placement.

Gaps grow to hold their wires (the column's blocks keep their order and stay as near their
placed heights as they can: an isotonic least-squares fit); inside each channel every vertical
segment gets its own track (wires from one output port share theirs: a branch, with junction
dots), ordered to cross as few other wires as a greedy insertion finds.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

from fmuloop.runner.results.placement import place

__all__ = ["BlockBox", "Wire", "Layout", "layout_diagram", "block_size"]

NAME_PX, TEXT_PX = 13.0, 10.5           # font sizes of block names and of types/ports
HEADER, PITCH, FOOT = 36.0, 18.0, 6.0   # block header, port spacing, bottom padding
GAP_MIN, TRACK_Y = 28.0, 12.0           # gap between blocks of a column; wire spacing in a gap
TRACK_X, CHANNEL_MIN, PAD = 11.0, 44.0, 12.0   # wire spacing in a channel; its least width
MARGIN = 10.0


def text_width(text: str, px: float, bold: bool = False) -> float:
    """A generous estimate of the width of ``text`` in a sans-serif font of ``px``."""
    return len(text) * px * (0.66 if bold else 0.6)


def block_size(name: str, typ: str, ins: Sequence[str], outs: Sequence[str]) -> tuple[float, float]:
    """``(width, height)`` in px of a block's box: room for its name, type and port labels."""
    ports = max((text_width(p, TEXT_PX) for p in ins), default=0.0) + \
        max((text_width(p, TEXT_PX) for p in outs), default=0.0) + 18
    w = max(text_width(name, NAME_PX, True), text_width(typ, TEXT_PX), ports) + 20
    return max(90.0, round(w)), HEADER + PITCH * max(len(ins), len(outs), 1) + FOOT


@dataclass
class BlockBox:
    """A block's box (top-left ``x, y``, size ``w, h``) and its ports' anchor points."""

    name: str
    type: str
    x: float
    y: float
    w: float
    h: float
    ins: dict[str, tuple[float, float]] = field(default_factory=dict)
    outs: dict[str, tuple[float, float]] = field(default_factory=dict)


@dataclass
class Wire:
    """One connection: source and target ``(block, port)``, its label (a slice of the source,
    or ""), and its polyline from the source port to the target port."""

    src: tuple[str, str]
    dst: tuple[str, str]
    label: str
    points: list[tuple[float, float]]


@dataclass
class Layout:
    width: float
    height: float
    blocks: dict[str, BlockBox]
    wires: list[Wire]
    junctions: list[tuple[float, float]]
    engine: str
    title: str | None = None


@dataclass
class _Segment:
    """A vertical run in a channel: its stubs ``(side, y)`` (side -1 left, +1 right) and the
    ``(wire, index)`` runs it carries (several for a branch)."""

    channel: int
    stubs: list[tuple[int, float]]
    runs: list[tuple[int, int]]
    x: float = 0.0

    @property
    def lo(self) -> float:
        return min(y for _, y in self.stubs)

    @property
    def hi(self) -> float:
        return max(y for _, y in self.stubs)


def _isotonic(values: list[float]) -> list[float]:
    """The nondecreasing least-squares fit of ``values`` (pool adjacent violators)."""
    pools: list[list[float]] = []
    for v in values:
        pools.append([v, 1.0])
        while len(pools) > 1 and pools[-2][0] / pools[-2][1] > pools[-1][0] / pools[-1][1]:
            s, c = pools.pop()
            pools[-1][0] += s
            pools[-1][1] += c
    return [s / c for s, c in pools for _ in range(int(c))]


def _port_y(top: float, h: float, i: int, n: int, nmax: int) -> float:
    body = PITCH * max(nmax, 1)
    return top + HEADER + body * (i + 0.5) / max(n, 1)


class _Router:
    def __init__(self, blocks: dict, connections: Sequence, engine: str):
        self.spec = {n: (b[0], list(b[1]), list(b[2])) for n, b in blocks.items()}
        self.conns = []
        for c in connections:
            sb, sp, db, dp = c[0], c[1], c[2], c[3]
            if sb not in self.spec or db not in self.spec:
                continue
            if sp not in self.spec[sb][2]:
                self.spec[sb][2].append(sp)
            if dp not in self.spec[db][1]:
                self.spec[db][1].append(dp)
            self.conns.append((sb, sp, db, dp, c[4] if len(c) > 4 else ""))
        self.size = {n: block_size(n, *s) for n, s in self.spec.items()}
        self.pl = place(list(self.spec), [(c[0], c[2]) for c in self.conns], self.size, engine)
        k = max(self.pl.column.values(), default=-1) + 1
        self.cols = [sorted((n for n in self.spec if self.pl.column[n] == j),
                            key=lambda n: self.pl.y[n]) for j in range(k)]
        self.top = {n: self.pl.y[n] - self.size[n][1] / 2 for n in self.spec}

    # ---------------------------------------------------------------- helpers
    def port_y(self, n: str, port: str, out: bool) -> float:
        _, ins, outs = self.spec[n]
        side = outs if out else ins
        return _port_y(self.top[n], self.size[n][1], side.index(port), len(side),
                       max(len(ins), len(outs)))

    def gap_centre(self, k: int, g: int) -> float:
        col = self.cols[k]
        if g == 0:
            return self.top[col[0]] - TRACK_Y
        if g == len(col):
            return self.top[col[-1]] + self.size[col[-1]][1] + TRACK_Y
        return (self.top[col[g - 1]] + self.size[col[g - 1]][1] + self.top[col[g]]) / 2

    def route_columns(self, cs: int, cd: int) -> tuple[list[int], list[int]]:
        """Columns crossed and channels used between source column ``cs`` and target ``cd``."""
        if cd > cs:
            return list(range(cs + 1, cd)), list(range(cs + 1, cd + 1))
        return list(range(cs, cd - 1, -1)), list(range(cs + 1, cd - 1, -1))

    # ---------------------------------------------------------------- steps
    def choose_gaps(self) -> None:
        """For every wire and crossed column the gap it passes through (greedy: near the
        straight line between its ports, near its previous height)."""
        self.gaps: list[list[tuple[int, int]]] = []
        for sb, sp, db, dp, _ in self.conns:
            cs, cd = self.pl.column[sb], self.pl.column[db]
            ys, yd = self.port_y(sb, sp, True), self.port_y(db, dp, False)
            crossed, _ = self.route_columns(cs, cd)
            prev, chosen = ys, []
            for i, k in enumerate(crossed):
                frac = (i + 1) / (len(crossed) + 1)
                hint = ys + frac * (yd - ys)
                last = i == len(crossed) - 1

                def cost(g, k=k, hint=hint, prev=prev, last=last):
                    c = self.gap_centre(k, g)
                    return abs(c - hint) + 0.5 * abs(c - prev) + (abs(c - yd) if last else 0.0)
                g = min(range(len(self.cols[k]) + 1), key=cost)
                chosen.append((k, g))
                prev = self.gap_centre(k, g)
            self.gaps.append(chosen)

    def space_columns(self) -> None:
        """Move the blocks of each column apart so that every gap holds its wires."""
        count: dict[tuple[int, int], int] = {}
        for chosen in self.gaps:
            for kg in chosen:
                count[kg] = count.get(kg, 0) + 1
        self.count = count
        for k, col in enumerate(self.cols):
            off, targets, offs = 0.0, [], []
            for i, n in enumerate(col):
                if i:
                    prev = col[i - 1]
                    off += self.size[prev][1] + max(GAP_MIN, (count.get((k, i), 0) + 1) * TRACK_Y)
                targets.append(self.top[n] - off)
                offs.append(off)
            for n, z, o in zip(col, _isotonic(targets), offs):
                self.top[n] = z + o

    def gap_tracks(self) -> dict[tuple[int, int], float]:
        """The height of every wire's crossing of every column: ``{(wire, k): y}``."""
        levels = []
        for w, (sb, sp, db, dp, _) in enumerate(self.conns):
            levels.append([self.port_y(sb, sp, True)]
                          + [self.gap_centre(k, g) for k, g in self.gaps[w]]
                          + [self.port_y(db, dp, False)])
        members: dict[tuple[int, int], list[tuple[float, int]]] = {}
        for w, chosen in enumerate(self.gaps):
            for i, kg in enumerate(chosen):
                key = (levels[w][i] + levels[w][i + 2]) / 2
                members.setdefault(kg, []).append((key, w))
        out = {}
        for (k, g), ws in members.items():
            ws.sort()
            col, n = self.cols[k], len(ws)
            for j, (_, w) in enumerate(ws):
                if g == 0:
                    y = self.top[col[0]] - TRACK_Y * (n - j)
                elif g == len(col):
                    y = self.top[col[-1]] + self.size[col[-1]][1] + TRACK_Y * (j + 1)
                else:
                    a = self.top[col[g - 1]] + self.size[col[g - 1]][1]
                    y = a + (self.top[col[g]] - a) * (j + 1) / (n + 1)
                out[(w, k)] = y
        return out

    def segments(self, tracks) -> list[list[float]]:
        """The vertical runs of every wire grouped by channel (branches merged); returns every
        wire's levels (the heights it runs at, port to port)."""
        self.levels, self.segs = [], []
        branch: dict[tuple[str, str], _Segment] = {}
        for w, (sb, sp, db, dp, _) in enumerate(self.conns):
            cs, cd = self.pl.column[sb], self.pl.column[db]
            crossed, chans = self.route_columns(cs, cd)
            lv = [self.port_y(sb, sp, True)] + [tracks[(w, k)] for k in crossed] + \
                [self.port_y(db, dp, False)]
            self.levels.append(lv)
            for i, ch in enumerate(chans):
                if cd > cs:
                    sides = (-1, 1)
                else:
                    sides = (-1 if i == 0 else 1, 1 if i == len(chans) - 1 else -1)
                if i == 0 and (sb, sp) in branch:
                    seg = branch[(sb, sp)]
                    seg.stubs.append((sides[1], lv[1]))
                    seg.runs.append((w, 0))
                    continue
                seg = _Segment(ch, [(sides[0], lv[i]), (sides[1], lv[i + 1])], [(w, i)])
                if i == 0:
                    branch[(sb, sp)] = seg
                self.segs.append(seg)
        return self.levels

    def order_channel(self, segs: list[_Segment]) -> list[_Segment]:
        """Left-to-right order of a channel's runs with few crossings (greedy insertion,
        then moves of single runs while they help)."""
        def cross(s: _Segment, t: _Segment) -> int:      # s left of t
            n = sum(1 for side, y in s.stubs if side > 0 and t.lo <= y <= t.hi)
            return n + sum(1 for side, y in t.stubs if side < 0 and s.lo <= y <= s.hi)

        def total(order):
            return sum(cross(order[i], order[j]) for i in range(len(order))
                       for j in range(i + 1, len(order)))
        order: list[_Segment] = []
        for s in sorted(segs, key=lambda s: (s.lo, s.hi)):
            best = min(range(len(order) + 1), key=lambda i: total(order[:i] + [s] + order[i:]))
            order.insert(best, s)
        improved = True
        while improved:
            improved = False
            for s in list(order):
                rest = [t for t in order if t is not s]
                best = min(range(len(rest) + 1), key=lambda i: total(rest[:i] + [s] + rest[i:]))
                cand = rest[:best] + [s] + rest[best:]
                if total(cand) < total(order):
                    order, improved = cand, True
        return order

    # ---------------------------------------------------------------- assemble
    def run(self, title: str | None) -> Layout:
        self.choose_gaps()
        self.space_columns()
        tracks = self.gap_tracks()
        levels = self.segments(tracks)
        k = len(self.cols)
        by_channel: dict[int, list[_Segment]] = {}
        for s in self.segs:
            by_channel.setdefault(s.channel, []).append(s)
        label_pad = [0.0] * (k + 1)
        for sb, sp, db, dp, label in self.conns:
            if label:
                c = self.pl.column[db]
                label_pad[c] = max(label_pad[c], text_width(label, 9.0) + 6)
        x = MARGIN
        col_x = []
        for c in range(k + 1):
            order = self.order_channel(by_channel.get(c, []))
            for j, s in enumerate(order):
                s.x = x + PAD + TRACK_X * j
            width = 2 * PAD + TRACK_X * max(len(order) - 1, 0) + label_pad[c]
            x += max(CHANNEL_MIN, width)
            if c < k:
                col_x.append(x)
                x += max(self.size[n][0] for n in self.cols[c])
        width = x + MARGIN
        ys = [self.top[n] for n in self.spec] + [self.top[n] + self.size[n][1] for n in self.spec]
        ys += [y for lv in levels for y in lv]
        head = 26.0 if title else 0.0
        shift = MARGIN + head - min(ys, default=0.0) + TRACK_Y / 2
        height = max(ys, default=0.0) + shift + MARGIN + TRACK_Y / 2
        boxes = {}
        for c, col in enumerate(self.cols):
            cw = max(self.size[n][0] for n in col)
            for n in col:
                w, h = self.size[n]
                typ, ins, outs = self.spec[n]
                bx, by = col_x[c] + (cw - w) / 2, self.top[n] + shift
                boxes[n] = BlockBox(n, typ, bx, by, w, h,
                                    {p: (bx, self.port_y(n, p, False) + shift) for p in ins},
                                    {p: (bx + w, self.port_y(n, p, True) + shift) for p in outs})
        xs_of = {}
        for s in self.segs:
            for run in s.runs:
                xs_of[run] = s.x
        wires = []
        for w, (sb, sp, db, dp, label) in enumerate(self.conns):
            lv = [y + shift for y in levels[w]]
            pts = [boxes[sb].outs[sp]]
            for i in range(len(lv) - 1):
                pts += [(xs_of[(w, i)], lv[i]), (xs_of[(w, i)], lv[i + 1])]
            pts.append(boxes[db].ins[dp])
            wires.append(Wire((sb, sp), (db, dp), label, _simplify(pts)))
        junctions = [(s.x, y + shift) for s in self.segs if len(s.runs) > 1
                     for y in _branch_points(s)]
        return Layout(width, height, boxes, wires, junctions, self.pl.engine, title)


def _branch_points(s: _Segment) -> list[float]:
    """Heights on a branch's trunk where three or more lines meet."""
    lo, hi = s.lo, s.hi
    out = []
    for y in sorted({y for _, y in s.stubs}):
        degree = sum(1 for _, yy in s.stubs if yy == y) + (y > lo) + (y < hi)
        if degree >= 3:
            out.append(y)
    return out


def _simplify(pts: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Drop repeated points and the middle points of straight runs."""
    out: list[tuple[float, float]] = []
    for p in pts:
        if out and abs(out[-1][0] - p[0]) < 1e-9 and abs(out[-1][1] - p[1]) < 1e-9:
            continue
        if len(out) >= 2:
            a, b = out[-2], out[-1]
            if (abs(a[0] - b[0]) < 1e-9 and abs(b[0] - p[0]) < 1e-9) or \
                    (abs(a[1] - b[1]) < 1e-9 and abs(b[1] - p[1]) < 1e-9):
                out[-1] = p
                continue
        out.append(p)
    return out


def layout_diagram(blocks: dict[str, tuple[str, Sequence[str], Sequence[str]]],
                   connections: Sequence, title: str | None = None,
                   engine: str = "auto") -> Layout:
    """Lay out ``blocks`` ({name: (type, in_ports, out_ports)}) and ``connections``
    ([(src_block, src_port, dst_block, dst_port, label)]); see the module docstring."""
    return _Router(blocks, connections, engine).run(title)
