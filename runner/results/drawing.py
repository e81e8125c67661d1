"""Draw a block diagram's ``Layout`` (routing.py) as SVG or PNG; used by ``fmuloop graph``
and the HTML report.

The SVG names everything so a page can link it: each block is ``<g class="block"
id="block-NAME" data-block="NAME">`` with a ``<title>``, its box ``<rect class="block-box">``;
each wire ``<g class="wire" id="wire-I" data-src="B.P" data-dst="B.P">`` with a ``<title>``
(``plant.x[0:2] -> ctrl.q``) and its polyline ``<path class="wire-line" d="M x,y L x,y ...">``.
The PNG is the same geometry drawn by matplotlib. Files are written atomically.
"""
from __future__ import annotations

import re
from html import escape
from pathlib import Path
from typing import Sequence

from fmuloop.runner.results.routing import NAME_PX, TEXT_PX, Layout, layout_diagram

__all__ = ["draw_diagram", "diagram_svg", "block_id"]

COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2",
          "#17becf", "#7f7f7f", "#bcbd22"]
BOX_FILL, BOX_EDGE = "#eef3fa", "#34495e"


def block_id(name: str) -> str:
    """The SVG id of block ``name`` (``block-`` and the name, other characters as ``_``)."""
    return "block-" + re.sub(r"[^A-Za-z0-9_-]", "_", name)


def _arrow(x: float, y: float) -> str:
    return f"{x - 8:.1f},{y - 4:.1f} {x:.1f},{y:.1f} {x - 8:.1f},{y + 4:.1f}"


def _wire_text(w) -> str:
    src = f"{w.src[0]}.{w.src[1]}{w.label}"
    return f"{src} -> {w.dst[0]}.{w.dst[1]}"


def _colors(lay: Layout) -> list[str]:
    """A colour per wire, the same for the wires of one output port (one signal)."""
    seen: dict[tuple[str, str], str] = {}
    return [seen.setdefault(w.src, COLORS[len(seen) % len(COLORS)]) for w in lay.wires]


def diagram_svg(lay: Layout) -> str:
    """The SVG document of ``lay`` (see the module docstring for its ids)."""
    W, H = lay.width, lay.height
    colors = _colors(lay)
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" class="fmuloop-diagram" '
           f'width="{W:.0f}" height="{H:.0f}" viewBox="0 0 {W:.1f} {H:.1f}" '
           f'font-family="DejaVu Sans, Arial, sans-serif" data-engine="{lay.engine}">',
           f"<title>{escape(lay.title or 'block diagram')}</title>",
           f'<rect class="canvas" x="0" y="0" width="{W:.1f}" height="{H:.1f}" fill="white"/>']
    if lay.title:
        out.append(f'<text x="{W / 2:.1f}" y="20" text-anchor="middle" font-size="15">'
                   f"{escape(lay.title)}</text>")
    out.append('<g class="wires">')
    for i, (w, col) in enumerate(zip(lay.wires, colors)):
        d = "M " + " L ".join(f"{x:.1f},{y:.1f}" for x, y in w.points)
        ex, ey = w.points[-1]
        out.append(f'<g class="wire" id="wire-{i}" data-src="{escape(".".join(w.src))}" '
                   f'data-dst="{escape(".".join(w.dst))}"><title>{escape(_wire_text(w))}</title>'
                   f'<path class="wire-line" d="{d}" fill="none" stroke="{col}" '
                   f'stroke-width="1.4"/><polygon points="{_arrow(ex, ey)}" fill="{col}"/>')
        if w.label:
            out.append(f'<text x="{ex - 10:.1f}" y="{ey - 3:.1f}" text-anchor="end" '
                       f'font-size="9" fill="{col}">{escape(w.label)}</text>')
        out.append("</g>")
    for x, y in lay.junctions:
        out.append(f'<circle class="junction" cx="{x:.1f}" cy="{y:.1f}" r="2.6" fill="#333"/>')
    out.append('</g><g class="blocks">')
    for n, b in lay.blocks.items():
        cx = b.x + b.w / 2
        out.append(f'<g class="block" id="{block_id(n)}" data-block="{escape(n)}">'
                   f"<title>{escape(n)} ({escape(b.type)})</title>"
                   f'<rect class="block-box" x="{b.x:.1f}" y="{b.y:.1f}" width="{b.w:.1f}" '
                   f'height="{b.h:.1f}" rx="6" fill="{BOX_FILL}" stroke="{BOX_EDGE}" '
                   f'stroke-width="1.3"/>'
                   f'<text x="{cx:.1f}" y="{b.y + 16:.1f}" text-anchor="middle" '
                   f'font-size="{NAME_PX}" font-weight="bold">{escape(n)}</text>'
                   f'<text x="{cx:.1f}" y="{b.y + 29:.1f}" text-anchor="middle" '
                   f'font-size="{TEXT_PX}" font-style="italic" fill="#555">'
                   f"{escape(b.type)}</text>")
        for p, (x, y) in b.ins.items():
            out.append(f'<text class="port in" x="{x + 5:.1f}" y="{y + 3.5:.1f}" '
                       f'font-size="{TEXT_PX}">{escape(p)}</text>')
        for p, (x, y) in b.outs.items():
            out.append(f'<text class="port out" x="{x - 5:.1f}" y="{y + 3.5:.1f}" '
                       f'text-anchor="end" font-size="{TEXT_PX}">{escape(p)}</text>')
        out.append("</g>")
    out.append("</g></svg>")
    return "\n".join(out) + "\n"


def _png(lay: Layout, path: Path, dpi: int) -> Path:
    """The layout drawn with matplotlib (1 layout px = 1/80 inch)."""
    from matplotlib.figure import Figure
    from matplotlib.patches import FancyBboxPatch, Polygon

    from fmuloop.runner.results.plots import save_figure_atomic
    pt = 72 / 80
    fig = Figure(figsize=(lay.width / 80, lay.height / 80))
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(0, lay.width)
    ax.set_ylim(lay.height, 0)
    ax.axis("off")
    if lay.title:
        ax.text(lay.width / 2, 20, lay.title, ha="center", va="baseline", fontsize=15 * pt)
    for w, col in zip(lay.wires, _colors(lay)):
        xs, ys = zip(*w.points)
        ax.plot(xs, ys, color=col, lw=1.2, zorder=1, solid_capstyle="butt")
        ex, ey = w.points[-1]
        ax.add_patch(Polygon([(ex - 8, ey - 4), (ex, ey), (ex - 8, ey + 4)], closed=True,
                             fc=col, ec="none", zorder=4))
        if w.label:
            ax.text(ex - 10, ey - 3, w.label, ha="right", va="baseline", fontsize=9 * pt,
                    color=col, zorder=4)
    for x, y in lay.junctions:
        ax.plot([x], [y], "o", color="#333", ms=3.5, zorder=5)
    for n, b in lay.blocks.items():
        ax.add_patch(FancyBboxPatch((b.x, b.y), b.w, b.h,
                                    boxstyle="round,pad=0,rounding_size=6", fc=BOX_FILL,
                                    ec=BOX_EDGE, lw=1.3, zorder=2))
        cx = b.x + b.w / 2
        ax.text(cx, b.y + 16, n, ha="center", va="baseline", fontsize=NAME_PX * pt,
                weight="bold", zorder=3)
        ax.text(cx, b.y + 29, b.type, ha="center", va="baseline", fontsize=TEXT_PX * pt,
                style="italic", color="#555", zorder=3)
        for p, (x, y) in b.ins.items():
            ax.text(x + 5, y, p, ha="left", va="center", fontsize=TEXT_PX * pt, zorder=3)
        for p, (x, y) in b.outs.items():
            ax.text(x - 5, y, p, ha="right", va="center", fontsize=TEXT_PX * pt, zorder=3)
    return save_figure_atomic(fig, path, dpi=dpi)


def draw_diagram(blocks: dict[str, tuple[str, Sequence[str], Sequence[str]]],
                 connections: Sequence, path: Path | str, title: str | None = None,
                 dpi: int = 110, engine: str = "auto") -> Path:
    """Lay out ``blocks`` ({name: (type, in_ports, out_ports)}) and ``connections``
    ([(src_block, src_port, dst_block, dst_port, label)]) and write ``path`` atomically:
    SVG if it ends in ``.svg``, else PNG."""
    from fmuloop.runner.results.atomic import write_text_atomic
    lay = layout_diagram(blocks, connections, title=title, engine=engine)
    path = Path(path)
    if path.suffix.lower() == ".svg":
        return write_text_atomic(path, diagram_svg(lay))
    return _png(lay, path, dpi)
