"""No traceback for any input (issue 25, item 5), from the command line or the Python API:
what once recursed without bound is iterative or stops at a depth limit with a message, every
message is bounded, fmuloop reads back what it writes, and summary.csv cannot smuggle a
formula into a spreadsheet. Each case in a fresh, measured process (bounded.py)."""
from __future__ import annotations

import csv
import json
import textwrap

import pytest

from .bounded import PEAK_MB, SECONDS, probe, refused

DIAGRAM = """\
simulation: {stop_time: 0.05, step: 1.0e-3}
blocks:
  c: {type: constant, params: {value: 1}}
  g: {type: gain, params: {k: KVALUE}}
connections: [c.y -> g.u]
log: [g.y]
metrics:
  y: {kind: final, signal: g.y}
"""




def test_a_3000_long_chain_of_parameters(tmp_path):
    chain = "\n".join(f"  p{i}: $p{i + 1}" for i in range(3000))
    f = tmp_path / "d.yaml"
    f.write_text(DIAGRAM.replace("KVALUE", "$p0") + f"parameters:\n{chain}\n  p3000: 2\n")
    refused(probe("validate", f), f"{f}:", "parameters refer to each other more than 64 deep "
                                           "($p0 -> $p1 -> ... -> $p64); write a value in one")
    ok = tmp_path / "ok.yaml"                       # 60 links are fine
    ok.write_text(DIAGRAM.replace("KVALUE", "$p0") + "parameters:\n" + "\n".join(
        f"  p{i}: $p{i + 1}" for i in range(60)) + "\n  p60: 2\n")
    assert probe("validate", ok).rc == 0


def test_a_2000_deep_set_path(tmp_path):
    f = tmp_path / "d.yaml"
    f.write_text(DIAGRAM.replace("KVALUE", "2"))
    refused(probe("run", f, "--set", "a." * 2000 + "b=1", "--out", tmp_path / "o"),
            "(4003 characters): a path of 2001 components, more than 64")
    assert not (tmp_path / "o").exists()


def test_a_1500_file_extends_chain_says_so(tmp_path):
    (tmp_path / "d0.yaml").write_text(DIAGRAM.replace("KVALUE", "2"))
    for i in range(1, 1500):
        (tmp_path / f"d{i}.yaml").write_text(f"extends: d{i - 1}.yaml\n")
    line = refused(probe("validate", tmp_path / "d1499.yaml"),
                   "extends: a chain of more than 32 diagram files")
    assert "64 levels" not in line


API = textwrap.dedent("""\
    import sys
    import fmuloop
    from fmuloop.errors import FmuloopError
    try:
        {body}
    except FmuloopError as err:
        print(len(str(err)), type(err).__name__, str(err)[:300])
    """)


def api(body: str, *args) -> tuple[int, str, str]:
    """``body`` in a fresh measured Python: the length, type and start of the FmuloopError it
    raised (any other exception is a traceback: asserted absent)."""
    p = probe(*args, code=API.format(body=body))
    assert p.rc == 0 and "Traceback" not in p.stderr, p.stderr
    assert p.seconds < SECONDS and p.peak_mb < PEAK_MB, (p.seconds, p.peak_mb)
    n, kind, text = p.stdout.strip().split(" ", 2)
    return int(n), kind, text


@pytest.mark.parametrize("body, needle", [
    ("fmuloop.load([1, 2, 3])", "expected the path of a diagram file or a dict of its tree, "
                                "got list [1, 2, 3]"),
    ("d = {}; d['x'] = d; fmuloop.load(d)", "nested more than 64 levels deep (or a value "
                                            "that contains itself)"),
    ("d = x = {}\n    for _ in range(100000): x['a'] = {}; x = x['a']\n"
     "    fmuloop.load(d)", "nested more than 64 levels deep"),
    ("fmuloop.load(sys.argv[1], {'blocks.g.params.k': b'2'})",
     "--set blocks.g.params.k: bytes b'2' are not a diagram value; decode them to a text"),
    ("fmuloop.load(sys.argv[1], {'log': {'g.y'}})",
     "--set log: a set is not a diagram value"),
    ("fmuloop.load({'simulation': {'stop_time': 1}, 'tags': frozenset([1])})",
     "diagram.tags: a set is not a diagram value"),
    ("fmuloop.load(sys.argv[1]).set('blocks.g.params.k', 'x' * 15_000_000)",
     "is refused: the document has 15000000 characters"),
    ("fmuloop.load(sys.argv[1], {'blocks.g.params.k': object()})",
     "--set blocks.g.params.k: object <object object at"),
    ("fmuloop.load(sys.argv[1], 5)", "overrides: expected a mapping {path: value} or texts"),
])
def test_python_objects_that_are_no_diagram_values(tmp_path, body, needle):
    f = tmp_path / "d.yaml"
    f.write_text(DIAGRAM.replace("KVALUE", "2"))
    n, kind, text = api(body, f)
    assert kind == "DiagramError" and needle in text and n < 2500, (n, text)


def test_fmuloop_reads_back_what_it_writes(tmp_path):
    """NumPy values, tuples and unicode given to the API are written as plain YAML that a
    new load reads back to the same tree (no !!binary, !!set, !!python tags)."""
    f = tmp_path / "d.yaml"
    f.write_text(DIAGRAM.replace("KVALUE", "2"))
    code = textwrap.dedent(f"""\
        import numpy as np, fmuloop
        d = fmuloop.load({str(f)!r}, {{"blocks.g.params.k": np.float32(2.5),
                                      "description": "r\\u00e9sum\\u00e9 \\u2014 2\\u00b2",
                                      "log": ("g.y",)}})
        d.run({str(tmp_path / 'out')!r}, plots=False)
        back = fmuloop.load({str(tmp_path / 'out' / 'diagram.resolved.yaml')!r})
        assert back.data == d.data, (back.data, d.data)
        print("same")
        """)
    p = probe(code=code)
    assert p.rc == 0 and p.stdout.strip() == "same", p.stderr
    text = (tmp_path / "out" / "diagram.resolved.yaml").read_text()
    assert "!!" not in text and "k: 2.5" in text


def test_sweep_labels_cannot_be_formulas(tmp_path):
    f, s = tmp_path / "d.yaml", tmp_path / "s.yaml"
    f.write_text(DIAGRAM.replace("KVALUE", "2"))
    s.write_text('variants:\n'
                 '  - {label: "=HYPERLINK(\\"http://x\\")", blocks.g.params.k: 1}\n'
                 '  - {label: "+1+2", blocks.g.params.k: -3}\n'
                 '  - {label: "@SUM(A1)", blocks.g.params.k: 2}\n'
                 '  - {label: "-x", blocks.g.params.k: 4}\n'
                 '  - {label: "plain", description: "=cmd|calc"}\n')
    p = probe("sweep", f, s, "--out", tmp_path / "sw", "--workers", "1")
    assert p.rc == 0, p.stderr
    with open(tmp_path / "sw" / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["label"] for r in rows] == ["'=HYPERLINK(\"http://x\")", "'+1+2", "'@SUM(A1)",
                                          "'-x", "plain"]
    assert [r["blocks.g.params.k"] for r in rows[:4]] == ["1", "-3", "2", "4"]  # numbers
    assert rows[1]["y"] == "-3.0"                # a negative number stays a number
    assert rows[4]["description"] == "'=cmd|calc"
    labels = [r["label"] for r in json.loads((tmp_path / "sw" / "summary.json").read_text())]
    assert labels[0] == '=HYPERLINK("http://x")'   # JSON keeps the text as it is


def test_a_variant_diagram_without_a_summary_metric(tmp_path):
    """A table variant whose own diagram lacks a metric of the summary is one line naming the
    variant and its diagram (it was a NameError)."""
    f, other, s = tmp_path / "d.yaml", tmp_path / "other.yaml", tmp_path / "s.yaml"
    f.write_text(DIAGRAM.replace("KVALUE", "2"))
    other.write_text(DIAGRAM.replace("KVALUE", "3").replace("  y: {", "  z: {"))
    s.write_text("metrics: [y]\nvariants:\n  - {label: base}\n"
                 "  - {label: other, diagram: other.yaml}\n")
    refused(probe("sweep", f, s, "--out", tmp_path / "sw", "--workers", "1"),
            "s.yaml:4: variant 001 (", "other.yaml) has no metric y")
