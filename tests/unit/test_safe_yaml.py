"""safe_yaml: plain YAML (anchors, aliases, merge keys) still reads as PyYAML reads it, with
line numbers; the limits refuse what exceeds them at the line where it happens."""
from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from fmuloop.errors import DiagramError
from fmuloop.runner.frontend import safe_yaml
from fmuloop.runner.frontend.loader import apply_override, dump_text
from fmuloop.runner.frontend.safe_yaml import control_character, load_yaml

PLAIN = """\
defaults: &d {kp: 20, kd: 10}
gains: &g [1, 2.5, -3]
a: {<<: *d, kd: 11}
b:
  <<: [*d, {kp: 1, ki: 2}]
  extra: *g
c: [*g, *g]
s: &s text
t: *s
n: ~
yes_no: [true, false, 0x1F, 1_000, .inf]
"""


def test_plain_yaml_reads_as_pyyaml_reads_it():
    data, lm = load_yaml(PLAIN, "p.yaml")
    ref = yaml.safe_load(PLAIN)
    # a list of merged mappings: the earlier wins (the merge-key spec; PyYAML >= 6.0.5, while
    # 6.0.4 let the later win), so kp comes from *d
    assert data["b"] == {"kp": 20, "kd": 10, "ki": 2, "extra": [1, 2.5, -3]}
    assert {k: v for k, v in data.items() if k != "b"} == \
        {k: v for k, v in ref.items() if k != "b"}
    assert data["a"] == {"kp": 20, "kd": 11} and data["b"]["ki"] == 2
    assert lm.line(("a", "kd")) == 3 and lm.line(("b", "extra")) == 6
    assert lm.line(("c",)) == 7 and lm.line(("c", 1, 2)) == 2    # an alias: its anchor's line


def test_an_alias_gives_an_independent_copy():
    data, _ = load_yaml(PLAIN)
    data["c"][0].append(99)
    assert data["c"][1] == [1, 2.5, -3]


@pytest.mark.parametrize("text, line, msg", [
    ("a: 1\nb: 2\na: 3\n", 3, "duplicate key 'a'"),
    ("a: {b: [1, {c: &x [*x]}]}\n", 1, "recursive YAML"),
    ("a: 1\nb:\n  - !!binary aGk=\n", 3, "reads as a bytes"),
    ("a:\n  ? [1, 2]\n  : 3\n", 2, "a mapping key must be a plain value"),
    ("a: {<<: [1, 2]}\n", 1, "a merge key '<<' takes a mapping"),
    ('a: 1\nb: "\\e[31m"\n', 2, "U+001B (ESC)"),
    ("a: 1\nb: '\x1b[31m'\n", 2, "character U+001B is not allowed in YAML"),
    ("a: 1\n\nb: " + "1" * 101 + "\n", 3, "a number of 101 characters"),
])
def test_refusals_name_the_line(text, line, msg):
    with pytest.raises(DiagramError) as ei:
        load_yaml(text, "f.yaml")
    assert ei.value.line == line and msg in str(ei.value), str(ei.value)
    assert "\n" not in str(ei.value)


def test_limits_are_the_documented_constants(monkeypatch):
    monkeypatch.setattr(safe_yaml, "MAX_DEPTH", 3)
    load_yaml("a: {b: [1]}")
    with pytest.raises(DiagramError, match="nested more than 3 levels deep$"):
        load_yaml("a: {b: [[1]]}")
    with pytest.raises(DiagramError, match=r"levels deep \(after expanding aliases\)"):
        load_yaml("x: &x [1]\na: {b: *x, c: [*x]}")
    monkeypatch.setattr(safe_yaml, "MAX_ALIASES", 2)
    with pytest.raises(DiagramError, match="more than 2 aliases"):
        load_yaml("a: &a 1\nb: [*a, *a, *a]\n")


def test_control_characters():
    assert control_character("tab\tand\nnewline\r") is None
    assert control_character("a\x00b") == "U+0000 (NUL)"
    assert control_character("\x7f") == "U+007F (DEL)"
    assert control_character("caf\u00e9 \u03c0") is None


@pytest.mark.parametrize("setting, expected", [
    ("a.b.c=3", {"a": {"b": {"c": 3}}, "l": [1, {"x": 2}]}),
    ("l.1.x=[1, 2]", {"a": {}, "l": [1, {"x": [1, 2]}]}),
    ("l.0=q", {"a": {}, "l": ["q", {"x": 2}]}),
    ("a=", {"a": None, "l": [1, {"x": 2}]}),
])
def test_overrides(setting, expected):
    data = {"a": {}, "l": [1, {"x": 2}]}
    apply_override(data, setting)
    assert data == expected


def test_a_diagram_file_read_again_is_its_current_text_and_a_fresh_copy(tmp_path):
    """Diagram files are parsed once per text (a sweep reads its diagram once per variant):
    an edited file is read anew, and changing a returned tree (as --set does) does not
    change what the next read returns."""
    from fmuloop.runner.frontend.loader import read_diagram_file

    f = tmp_path / "d.yaml"
    f.write_text("blocks:\n  c: {type: constant, params: {value: [1.0]}}\n")
    data, lm = read_diagram_file(f)
    data["blocks"]["c"]["params"]["value"] = [9.0]
    lm.lines[("added",)] = 99
    again, lm2 = read_diagram_file(f)
    assert again["blocks"]["c"]["params"]["value"] == [1.0] and ("added",) not in lm2.lines
    assert lm2.line(("blocks", "c")) == 2
    f.write_text("blocks:\n  c: {type: constant, params: {value: [2.0]}}\n")
    assert read_diagram_file(f)[0]["blocks"]["c"]["params"]["value"] == [2.0]


def test_a_copied_line_map_is_independent_and_equal():
    """``read_diagram_file`` hands out copies of a parsed file: the line map's copy has its
    own dicts (what a caller records does not reach the cache) and the same lines."""
    import copy

    from fmuloop.runner.frontend.loader import read_diagram_file

    path = Path(__file__).resolve().parents[2] / "diagrams" / "ch4_observer.yaml"
    tree, lm = read_diagram_file(path)
    tree2, lm2 = read_diagram_file(path)
    assert lm2 is not lm and lm2.lines == lm.lines and lm2.files == lm.files
    assert lm2.file == lm.file and tree2 == tree and tree2 is not tree
    lm.lines[("new",)] = 1
    lm.files[("new",)] = "x.yaml"
    assert ("new",) not in read_diagram_file(path)[1].lines
    c = copy.deepcopy(lm)
    assert c.lines == lm.lines and c.lines is not lm.lines and c.line(("new", "x")) == 1


@pytest.mark.parametrize("data", [
    {"blocks": {"n": {"type": "noise", "params": {"snr_db": 50, "seed": None}}},
     "text": "Θ̂ and ẋ (4-1)", "odd": ["yes", "no", "null", "1e3", "", " lead", "a: b", "#"],
     "floats": [1e-300, -0.0, 1.5e300, 0.1], "long": "w" * 300 + " " + "x" * 300,
     "lines": "one\ntwo\n", "nested": [[1, [2, {"a": [3]}]]]},
    {"z": 1, "a": 2},                    # key order kept
])
def test_dump_text_parses_back_to_the_data(data):
    """The resolved diagram's writer (libyaml's emitter when PyYAML has it) keeps every value
    and the key order."""
    text = dump_text(data)
    back, _ = load_yaml(text)
    assert back == data and list(back) == list(data)


def test_dump_text_writes_the_bundled_diagrams_as_pyyaml_does():
    from fmuloop.runner.frontend.diagram import load_diagram

    root = Path(__file__).resolve().parents[2] / "diagrams"
    for name in ("ch3_identifier_rise", "ch4_observer", "ch5_ofb", "ch6_delay"):
        d = load_diagram(root / f"{name}.yaml")
        assert dump_text(d.data) == yaml.safe_dump(d.data, sort_keys=False), name


def _chain(n: int) -> str:
    """A diagram of ``n`` state_space blocks in a chain (about 20 values a block)."""
    blocks = "".join(f"  b{k}: {{type: state_space, params: {{A: [[-1.0]], B: [[1.0]], "
                     f"C: [[1.0]], D: [[0.0]]}}}}\n" for k in range(1, n + 1))
    conns = "".join(f"  - b{k}.y -> b{k + 1}.u\n" for k in range(1, n))
    return f"simulation: {{stop_time: 1}}\nblocks:\n{blocks}connections:\n{conns}"


def test_the_value_limits_grow_with_the_blocks_a_document_declares():
    """A 1000-block diagram (some 25000 values) loads; more values than MAX_NODES without
    blocks, or a billion laughs beside the 1000 blocks, are refused at the limit the blocks
    allow."""
    text = _chain(1000)
    data, lm = load_yaml(text, "chain.yaml")
    assert len(data["blocks"]) == 1000 and lm.line(("blocks", "b1000", "params", "A")) == 1002
    assert safe_yaml.node_limit(1000) == safe_yaml.MAX_NODES + 1000 * safe_yaml.PER_BLOCK
    with pytest.raises(DiagramError, match=f"more than {safe_yaml.MAX_NODES} values"):
        load_yaml("x: [" + "1, " * safe_yaml.MAX_NODES + "1]\n", "flat.yaml")
    lol = ["a0: &a0 [" + ", ".join(["lol"] * 9) + "]"]
    lol += [f"a{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * 9) + "]" for k in range(1, 9)]
    with pytest.raises(DiagramError, match=f"more than {safe_yaml.node_limit(1000)} values "
                                           "after expanding aliases"):
        load_yaml(text + "\n".join(lol) + "\n", "laughs.yaml")
