"""Model descriptions that fmpy cannot read, as broken exports write them: a ModelStructure entry
past the variables, an FMI 3 value reference used twice, a variable without a value reference,
no instantiation token. fmpy fails on them with a bare Python error (``IndexError: list index
out of range``, ``KeyError: 3``), with or without its validation; fmuloop refuses each with one
line that names the element, its line and what it refers to, and never advises
``validate: false`` when that cannot help."""
from __future__ import annotations

import re
import zipfile

import pytest

from fmuloop.runner.app.cli import main

DIAGRAM = """\
simulation: {{stop_time: 0.01, step: 1.0e-3, solver: euler}}
blocks:
  cnt: {{type: fmu, path: '{path}', kind: cs, outputs: {{y: [count, x]}}{extra}}}
log: [cnt.y]
"""


def _broken(src, out, edit):
    """``src`` with its modelDescription.xml rewritten by ``edit`` (a regex substitution)."""
    pattern, repl = edit
    with zipfile.ZipFile(src) as zi, zipfile.ZipFile(out, "w") as zo:
        for item in zi.infolist():
            data = zi.read(item.filename)
            if item.filename == "modelDescription.xml":
                text, n = re.subn(pattern, repl, data.decode("utf-8"), count=1)
                assert n == 1, pattern
                data = text.encode("utf-8")
            zo.writestr(item, data)
    return out


def _refusal(tmp_path, capsys, path, extra=""):
    """fmuloop validate and run of the broken FMU: both one line, exit 1, no traceback."""
    d = tmp_path / "d.yaml"
    d.write_text(DIAGRAM.format(path=path, extra=extra), encoding="utf-8")
    lines = []
    for args in (["validate", str(d)], ["run", str(d), "--out", str(tmp_path / "o"),
                                        "--no-plots", "--no-progress"]):
        assert main(args) == 1
        err = capsys.readouterr().err
        assert "Traceback" not in err
        errors = [ln for ln in err.splitlines() if ln.startswith("fmuloop: error")]
        assert len(errors) == 1, err
        lines.append(errors[0])
    return lines[0]


CASES = {
    # FMI 2: an Outputs entry pointing past the 6 ScalarVariables (fmpy: IndexError)
    "index_past_the_variables": ("counter", (r'<Unknown index="4" dependencies=""',
                                             '<Unknown index="9" dependencies=""'),
                                 ["IndexError", 'index="9" refers to 9, but there are 6 '
                                  "ScalarVariables", "<Unknown> (line"]),
    # FMI 3: x takes count's value reference 4; its own 5 (an output, a derivative) dangles
    "value_reference_twice": ("counter_fmi3", (r'name="x" valueReference="5"',
                                               'name="x" valueReference="4"'),
                              ["KeyError", "<Float64 'x'> (line", "has value reference 4, as "
                               "<Int32 'count'> (line", 'valueReference="5" refers to 5, but no '
                               "variable has that value reference"]),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_references_that_point_nowhere_are_named(test_fmus, tmp_path, capsys, case):
    from fmpy import read_model_description
    stem, edit, expected = CASES[case]
    bad = _broken(test_fmus[stem], tmp_path / f"{case}.fmu", edit)
    for validate in (True, False):           # fmpy fails with a bare error either way
        with pytest.raises((IndexError, KeyError)):
            read_model_description(str(bad), validate=validate)
    line = _refusal(tmp_path, capsys, bad)
    assert "fmpy cannot read its modelDescription.xml" in line
    for text in expected:
        assert text in line, (text, line)
    assert "validate: false" not in line
    assert main(["fmu", "info", str(bad)]) == 1
    tail = line.split(".fmu: ", 1)[1]
    assert capsys.readouterr().err.strip().splitlines()[-1].endswith(tail)


def test_a_variable_without_value_reference_under_validate_false(test_fmus, tmp_path, capsys):
    """Validation names the missing attribute and offers the override; with the override fmpy
    fails on int(None), and the refusal says which variable has no value reference."""
    bad = _broken(test_fmus["counter"], tmp_path / "novr.fmu",
                  (r'(name="x0") valueReference="3"', r"\1"))
    line = _refusal(tmp_path, capsys, bad)
    assert "'valueReference' is required but missing" in line and "validate: false" in line
    line = _refusal(tmp_path, capsys, bad, extra=", validate: false")
    assert "fmpy cannot read its modelDescription.xml (TypeError" in line
    assert "<ScalarVariable 'x0'> (line" in line and "has no valueReference" in line
    assert "set `validate: false`" not in line


def test_a_rule_fmpy_checks_even_without_validation_gets_no_override_advice(test_fmus, tmp_path,
                                                                           capsys):
    bad = _broken(test_fmus["counter"], tmp_path / "deriv.fmu",
                  (r'derivative="5"', 'derivative="8"'))
    line = _refusal(tmp_path, capsys, bad, extra=", validate: false")
    assert "even with validate: false, so it cannot be read" in line
    assert "references model variable index 8" in line and "set `validate: false`" not in line


def test_no_instantiation_token_is_refused_before_fmpy_instantiates(test_fmus, tmp_path,
                                                                    capsys):
    """fmpy's validate=False reads it and then fails inside instantiate ('NoneType' object
    has no attribute 'encode'); fmuloop says what is missing."""
    bad = _broken(test_fmus["counter_fmi3"], tmp_path / "notoken.fmu",
                  (r' instantiationToken="[^"]*"', ""))
    line = _refusal(tmp_path, capsys, bad, extra=", validate: false")
    assert "has no instantiationToken, which instantiation hands to the FMU" in line
