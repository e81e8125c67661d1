"""Diagram pictures: laid out from their SVG's own geometry, every wire segment is horizontal or
vertical, lies inside the canvas and outside every block, and runs from its source's output
side to its target's input side; for every bundled diagram, for both placement engines, and
for random diagrams (feedback, self-loops, branches)."""
from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fmuloop.runner.app.diagram_picture import compiled_structure, tree_structure
from fmuloop.runner.frontend.diagram import load_diagram
from fmuloop.runner.results.drawing import diagram_svg, draw_diagram
from fmuloop.runner.results.placement import graphviz_available
from fmuloop.runner.results.routing import layout_diagram

ROOT = Path(__file__).resolve().parents[2]
SVG = "{http://www.w3.org/2000/svg}"
ENGINES = ["builtin"] + (["graphviz"] if graphviz_available() else [])


def bundled_diagrams() -> list[Path]:
    out = []
    for f in sorted((ROOT / "diagrams").glob("*.yaml")):
        text = f.read_text()
        if re.search(r"^blocks:", text, re.M) or re.search(r"^extends:", text, re.M):
            out.append(f)
    return out


def geometry(svg: str) -> tuple[tuple[float, float], dict, list]:
    """``(W, H)``, ``{block: (x, y, w, h)}`` and ``[(src_block, dst_block, points)]`` read
    back from the SVG text."""
    root = ET.fromstring(svg)
    W, H = (float(v) for v in root.get("viewBox").split()[2:])
    blocks = {}
    for g in root.iter(SVG + "g"):
        if g.get("class") == "block":
            r = next(e for e in g.iter(SVG + "rect") if e.get("class") == "block-box")
            blocks[g.get("data-block")] = tuple(float(r.get(k)) for k in ("x", "y", "width",
                                                                           "height"))
    wires = []
    for g in root.iter(SVG + "g"):
        if g.get("class") == "wire":
            path = next(e for e in g.iter(SVG + "path") if e.get("class") == "wire-line")
            pts = [tuple(float(v) for v in p.split(","))
                   for p in re.findall(r"-?[0-9.]+,-?[0-9.]+", path.get("d"))]
            assert g.find(SVG + "title").text.count("->") == 1
            wires.append((g.get("data-src").split(".")[0], g.get("data-dst").split(".")[0], pts))
    return (W, H), blocks, wires


def check_geometry(svg: str, n_wires: int) -> None:
    (W, H), blocks, wires = geometry(svg)
    assert len(wires) == n_wires
    eps = 1e-6
    for src, dst, pts in wires:
        assert len(pts) >= 2
        x0, y0, w0, h0 = blocks[src]
        assert abs(pts[0][0] - (x0 + w0)) < 0.1 and y0 < pts[0][1] < y0 + h0   # output side
        x1, y1, w1, h1 = blocks[dst]
        assert abs(pts[-1][0] - x1) < 0.1 and y1 < pts[-1][1] < y1 + h1         # input side
        assert pts[-2][0] < pts[-1][0]                 # it enters from the left
        for (ax, ay), (bx, by) in zip(pts, pts[1:]):
            assert abs(ax - bx) < eps or abs(ay - by) < eps, (src, dst, pts)   # orthogonal
            for x, y in ((ax, ay), (bx, by)):
                assert 0 <= x <= W and 0 <= y <= H, (src, dst, (x, y), (W, H))
            lo_x, hi_x, lo_y, hi_y = min(ax, bx), max(ax, bx), min(ay, by), max(ay, by)
            for name, (x, y, w, h) in blocks.items():
                # the open interior of every block, its own ends' included, stays clear
                inside = lo_x < x + w - eps and hi_x > x + eps and lo_y < y + h - eps \
                    and hi_y > y + eps
                assert not inside, f"wire {src} -> {dst} segment {(ax, ay)}-{(bx, by)} " \
                                   f"crosses block {name}"


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("path", bundled_diagrams(), ids=lambda p: p.stem)
def test_bundled_diagrams_route_inside_the_canvas_and_around_blocks(path, engine):
    d = load_diagram(str(path), [])
    blocks, wires = tree_structure(d.data)
    assert len(wires) == len(d.data["connections"])
    check_geometry(diagram_svg(layout_diagram(blocks, wires, path.name, engine=engine)),
                   len(wires))


@pytest.mark.parametrize("engine", ENGINES)
def test_compiled_ports_draw_and_png(tmp_path, engine):
    from fmuloop.runner.app.compile import compile_diagram
    d = load_diagram(str(ROOT / "diagrams" / "ch6_delay.yaml"), [])
    with compile_diagram(d) as c:
        blocks, wires = compiled_structure(d, c)
    svg = draw_diagram(blocks, wires, tmp_path / "d.svg", engine=engine)
    check_geometry(svg.read_text(), len(wires))
    assert 'id="block-filter"' in svg.read_text()
    png = draw_diagram(blocks, wires, tmp_path / "d.png", engine=engine)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.png", "d.svg"]


@st.composite
def random_diagrams(draw):
    n = draw(st.integers(1, 8))
    names = [f"b{i}" for i in range(n)]
    blocks = {b: ("t" * draw(st.integers(1, 12)),
                  [f"i{j}" for j in range(draw(st.integers(0, 4)))],
                  [f"o{j}" for j in range(draw(st.integers(0, 3)))]) for b in names}
    inputs = [(b, p) for b in names for p in blocks[b][1]]
    outputs = [(b, p) for b in names for p in blocks[b][2]]
    wires = []
    if outputs:
        for dst in draw(st.lists(st.sampled_from(inputs), unique=True)) if inputs else []:
            src = draw(st.sampled_from(outputs))
            label = draw(st.sampled_from(["", "[0]", "[2:4]"]))
            wires.append((src[0], src[1], dst[0], dst[1], label))
    return blocks, wires


@pytest.mark.parametrize("engine", ENGINES)
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(diagram=random_diagrams())
def test_random_diagrams_route_inside_the_canvas_and_around_blocks(engine, diagram):
    blocks, wires = diagram
    check_geometry(diagram_svg(layout_diagram(blocks, wires, engine=engine)), len(wires))


def test_feedback_and_self_loop_go_around():
    blocks = {"a": ("gain", ["u"], ["y"]), "b": ("integrator", ["u"], ["y"])}
    wires = [("a", "y", "b", "u", ""), ("b", "y", "a", "u", ""), ("b", "y", "b", "u", "")]
    for engine in ENGINES:
        lay = layout_diagram(blocks, wires, engine=engine)
        back = lay.wires[1].points
        assert back[1][0] > lay.blocks["b"].x + lay.blocks["b"].w      # out to the right
        assert back[-2][0] < lay.blocks["a"].x                          # in from the left
        check_geometry(diagram_svg(lay), 3)
