"""What ``fmuloop ssp import`` refuses, each with one line naming the file, line and element,
exit code 1, and nothing written: unsupported SSP features, broken structure (connections to
missing elements, two inputs joined, a doubly driven input), unsafe XML (a DTD, entity
expansion, deep nesting, a huge document), and whatever ``fmuloop run`` would refuse (with
run's message)."""
from __future__ import annotations

import zipfile

import pytest

from fmuloop.runner.app.cli import main



def one_error(capsys) -> str:
    err = capsys.readouterr().err
    assert err.startswith("fmuloop: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    return err[len("fmuloop: error: "):-1]


def refused(ssp, tmp_path, capsys, *args) -> str:
    out = tmp_path / "out"
    assert main(["ssp", "import", str(ssp), "-o", str(out / "d.yaml"), *args]) == 1
    assert not out.exists(), list(out.iterdir())
    return one_error(capsys)


def two_lags(k, connections: str, extra: str = "", root_body: str = "") -> str:
    c = k.connectors(("u", "input"), ("x", "output"))
    return k.ssd(k.system("root", k.component("a", "lag", c) + k.component("b", "lag", c)
                          + extra, connections, body=root_body, annotations=k.oms_step(0.1)))


def test_every_unsupported_element_in_one_message(ssp_fmus, ssp_kit, tmp_path, capsys):
    k = ssp_kit
    extra = ('<ssd:Component name="m" type="application/x-ssp-package" source="resources/'
             'lag.fmu"/><ssd:SignalDictionaryReference name="bus" dictionary="d"/>')
    body = ('<ssd:SignalDictionaries><ssd:SignalDictionary name="d" source="x.ssb"/>'
            "</ssd:SignalDictionaries>")
    bool_map = ("<ssc:BooleanMappingTransformation><ssc:MapEntry source=\"true\" "
                'target="false"/></ssc:BooleanMappingTransformation>')
    text = two_lags(k, k.connection("a.x", "b.u", bool_map), extra, body).replace("><", ">\n<")
    ssp = k.zip_ssp(tmp_path / "bad.ssp", text, {"lag": ssp_fmus["lag"]})
    msg = refused(ssp, tmp_path, capsys)
    keys = {"dict": "SignalDictionary name", "pkg": 'type="application/x-ssp',
            "ref": "SignalDictionaryRef", "conn": "<ssd:Connection "}
    lines = {k: i + 1 for i, line in enumerate(text.splitlines())
             for k, w in keys.items() if w in line}
    assert msg == ("bad.ssp: SystemStructure.ssd uses what fmuloop does not import: signal "
                   f"dictionary 'd' (bad.ssp: SystemStructure.ssd line "
                   f"{lines['dict']}); component 'm' of type "
                   "'application/x-ssp-package' (only FMUs, application/x-fmu-sharedlibrary, "
                   "are imported) (bad.ssp: SystemStructure.ssd line "
                   f"{lines['pkg']}); signal dictionary reference 'bus' "
                   "(to 'd') (bad.ssp: SystemStructure.ssd line "
                   f"{lines['ref']}); BooleanMappingTransformation on a "
                   "connection (not linear; fmuloop has no block for it) (bad.ssp: "
                   f"SystemStructure.ssd line {lines['conn']})")


@pytest.mark.parametrize("connections,expected", [
    ('<ssd:Connection startElement="ghost" startConnector="x" endElement="b" '
     'endConnector="u"/>', "line 2 <Connection>: names the element 'ghost', which system "
     "'root' does not have"),
    ('<ssd:Connection startElement="a" startConnector="nope" endElement="b" '
     'endConnector="u"/>', "line 2 <Connection>: names 'nope' of component 'a', which is not "
     "a variable of lag.fmu"),
    ('<ssd:Connection startElement="a" startConnector="u" endElement="b" endConnector="u"/>',
     "line 2 <Connection>: joins two inputs (a.u and b.u); one end must drive the other"),
    ('<ssd:Connection startElement="a" startConnector="x" endElement="b" endConnector="u"/>'
     '<ssd:Connection startElement="b" startConnector="x" endElement="b" endConnector="u"/>',
     "line 2 <Connection>: drives variable 'b.u' a second time (first at line 2); an input "
     "has one source"),
    ('<ssd:Connection startElement="a" startConnector="x" endConnector="nowhere"/>',
     "line 2 <Connection>: names the connector 'nowhere', which system 'root' does not have"),
    ('<ssd:Connection startElement="a" startConnector="x" endElement="b" endConnector="k"/>',
     "line 2 <Connection>: wires a signal to the parameter b.k; fmuloop sets parameters "
     "once, before initialization, so only a value (a system parameter connector) can "
     "reach one"),
    ('<ssd:Connection startElement="a" startConnector="x" endElement="b" endConnector="u">'
     '<ssc:LinearTransformation factor="abc"/></ssd:Connection>',
     "line 2 <LinearTransformation>: factor='abc' is not a number"),
])
def test_broken_structure_is_one_line_naming_the_element(ssp_fmus, ssp_kit, tmp_path, capsys,
                                                         connections, expected):
    ssp = ssp_kit.zip_ssp(tmp_path / "s.ssp", two_lags(ssp_kit, connections),
                          {"lag": ssp_fmus["lag"]})
    assert refused(ssp, tmp_path, capsys) == f"s.ssp: SystemStructure.ssd {expected}"


BOMB = b"""<?xml version="1.0"?>
<!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;">]>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructure\
Description" version="1.0" name="&lol2;"/>"""
XXE = b"""<?xml version="1.0"?>
<!DOCTYPE x [<!ENTITY e SYSTEM "file:///etc/passwd">]>
<ssd:SystemStructureDescription xmlns:ssd="x" version="1.0" name="&e;"/>"""


@pytest.mark.parametrize("data,expected", [
    (b"<ssd:SystemStructureDescription", "s.ssp: SystemStructure.ssd line 1: is not "
     "well-formed XML: "),
    (BOMB, "s.ssp: SystemStructure.ssd line 2: has a document type declaration (<!DOCTYPE>); "
     "an FMI or SSP document has none (entities are not expanded)"),
    (XXE, "s.ssp: SystemStructure.ssd line 2: has a document type declaration (<!DOCTYPE>); "
     "an FMI or SSP document has none (entities are not expanded)"),
    (b"<a>" * 3000 + b"</a>" * 3000, "s.ssp: SystemStructure.ssd line 1: nests elements more "
     "than 100 deep (--limit xml_depth=N raises it)"),
    (b'<x version="1.0"/>', "s.ssp: SystemStructure.ssd line 1 <x>: is not an SSP system "
     "structure description (expected ssd:SystemStructureDescription in the namespace "
     "http://ssp-standard.org/SSP1/SystemStructureDescription)"),
])
def test_unsafe_or_broken_xml_is_one_line(tmp_path, capsys, data, expected):
    ssp = tmp_path / "s.ssp"
    with zipfile.ZipFile(ssp, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", data)
    assert refused(ssp, tmp_path, capsys).startswith(expected)     # libxml2's own words vary


def test_an_oversized_document_is_held_to_the_xml_limit(tmp_path, capsys):
    """The documents of an SSP are capped by the shared ``xml_mb`` limit (fmuloop.limits)."""
    ssp = tmp_path / "s.ssp"
    with zipfile.ZipFile(ssp, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", b"<a>" + b" " * (2 << 20) + b"</a>")
    assert refused(ssp, tmp_path, capsys, "--limit", "xml_mb=2") == (
        "s.ssp: SystemStructure.ssd: the system structure description has 2097159 bytes or "
        "more, more than the cap of 2000000 bytes (--limit xml_mb=N raises it)")


def test_what_run_refuses_the_import_refuses_with_runs_message(ssp_fmus, ssp_kit, tmp_path,
                                                                capsys):
    """A 1e-300 step, a stop time that is not a whole number of steps and an infinite
    parameter: the import's message is the one ``fmuloop run`` prints for the diagram."""
    k = ssp_kit
    c = k.connectors(("x", "output"))
    good = k.ssd(k.system("root", k.component("a", "lag", c)), k.experiment(0, 1))
    ssp = k.zip_ssp(tmp_path / "s.ssp", good, {"lag": ssp_fmus["lag"]})
    d = tmp_path / "out" / "d.yaml"
    msg = refused(ssp, tmp_path, capsys, "--step", "0.3")
    rest = "(fmuloop run would refuse the diagram this import writes; nothing was written)"
    # the same diagram imported right, then run with those values: run's own messages
    assert main(["ssp", "import", str(ssp), "-o", str(d), "--step", "0.25"]) == 0
    capsys.readouterr()
    for step, line in (("0.3", "stop_time"), ("1e-300", "step")):
        assert main(["validate", str(d), "--set", f"simulation.step={step}"]) == 1
        run_msg = one_error(capsys)
        n = d.read_text().splitlines().index(f"  {line}: 0.25" if line == "step" else
                                             "  stop_time: 1.0") + 1
        assert run_msg.startswith(f"{d}:{n}: simulation.{line}: ")
        if step == "0.3":
            assert msg == f"{run_msg} {rest}"
    d.unlink()
    for f in d.parent.iterdir():
        f.unlink()
    d.parent.rmdir()
    msg = refused(ssp, tmp_path, capsys, "--step", "1e-300")
    assert msg == f"{run_msg} {rest}"
    inf = k.ssd(k.system("root", k.component("a", "lag", c + k.inline(("k", "INF")))),
                k.experiment(0, 1))
    ssp = k.zip_ssp(tmp_path / "inf.ssp", inf, {"lag": ssp_fmus["lag"]})
    out = tmp_path / "o2"
    assert main(["ssp", "import", str(ssp), "-o", str(out / "d.yaml"), "--step", "0.5"]) == 1
    msg = one_error(capsys)
    assert msg.startswith(f"{out / 'd.yaml'}:") and msg.endswith(
        ": block 'a': parameter 'start' must be finite, got an infinity (this parameter gives "
        f"inf no meaning) {rest}")
    assert not out.exists()


def test_nan_times_are_refused_at_their_element(ssp_fmus, ssp_kit, tmp_path, capsys):
    k = ssp_kit
    text = k.ssd(k.system("root", k.component("a", "lag", k.connectors(("x", "output")))),
                 k.experiment(0, "NaN"))
    ssp = k.zip_ssp(tmp_path / "s.ssp", text, {"lag": ssp_fmus["lag"]})
    assert refused(ssp, tmp_path, capsys, "--step", "0.1") == (
        "s.ssp: SystemStructure.ssd line 2 <DefaultExperiment>: stopTime='NaN' is not a "
        "finite number")
