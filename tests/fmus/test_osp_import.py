"""``fmuloop ssp import`` of OSP system structure files (``OspSystemStructure.xml``,
libcosim's own format) with their FMUs beside them: base step (1e-4 s, the FMUs' default is
1e-3) and per-simulator steps, initial values, LinearTransformation, Sum and VectorSum
functions, variable connections and variable-group connections (OspModelDescription). fmpy
does not read this format; the logged signals obey the exact relations the connections state
(co-simulation in parallel: each input reads its sources one base step earlier), and
``bench/bench_ssp_libcosim.py`` compares the runs with libcosim itself."""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from fmuloop.runner.app.cli import main


def osp_folder(tmp_path, k, fmus, connections=None, functions=None):
    return k.osp_folder(tmp_path / "osp", fmus, connections, functions)


def test_osp_system_structure_imports_and_runs(ssp_fmus, ssp_kit, tmp_path, capsys):
    folder = osp_folder(tmp_path, ssp_kit, ssp_fmus)
    diagram = tmp_path / "imp" / "osp.yaml"
    assert main(["ssp", "import", str(folder / "OspSystemStructure.xml"), "-o",
                 str(diagram)]) == 0
    assert capsys.readouterr().err == ""
    d = yaml.safe_load(diagram.read_text())
    assert d["simulation"] == {"start_time": 0.0, "stop_time": 2e-3, "step": 1e-4,
                               "solver": "rk4"}
    b = d["blocks"]
    assert b["src"]["start"] == {"u": 1.0, "tau": 1e-3}
    assert b["b"]["step"] == pytest.approx(2e-4, rel=1e-15) and "step" not in b["d"]
    assert (b["lt__gain"]["params"], b["lt__offset"]["params"]) == ({"k": 2.0}, {"value": 1.0})
    assert b["s__sum"]["params"] == {"signs": "++"} and b["vs_0__sum"]["params"]["signs"] == "++"
    assert "d.x" in d["log"] and "d.y" in d["log"] and "d.k_out" in d["log"]
    assert "# - the communication step: the file's BaseStepSize (0.0001 s)" in diagram.read_text()
    # the folder imports to the same diagram
    again = tmp_path / "again" / "osp.yaml"
    assert main(["ssp", "import", str(folder), "-o", str(again)]) == 0
    assert again.read_text() == diagram.read_text()
    out = tmp_path / "run"
    assert main(["run", str(diagram), "--out", str(out), "--no-plots", "--set",
                 "simulation.format=npz"]) == 0
    with np.load(out / "signals.npz") as z:
        s = {k: z[k][:, 0] if z[k].ndim == 2 else z[k] for k in z.files}
    assert len(s["t"]) == 21 and s["src.x"][-1] > 0.8
    x, ax, bx = s["src.x"], s["a.x"], s["b.x"]
    np.testing.assert_allclose(s["a.y"][1:], 2 * x[:-1] + 1, rtol=1e-14)      # lt
    np.testing.assert_allclose(s["add.y"][1:], ax[:-1] + x[:-1] + bx[:-1], rtol=1e-14)
    np.testing.assert_allclose(s["c.y"][1:], x[:-1] + ax[:-1], rtol=1e-14)    # vs
    # b steps every 2e-4 s from src.x held at its hits: it changes at even steps only
    assert set(np.flatnonzero(np.diff(bx)) % 2) == {1}
    assert np.all(s["d.x"] == 0)


@pytest.mark.parametrize("connections,functions,expected", [
    ("", '<Sum name="s" inputCount="2"/>\n', "<Sum name='s'>: has no SignalConnection to its "
     "signal 'in[0]' (libcosim: 'Missing expected connection')"),
    ('<VariableGroupConnection><VariableGroup simulator="src" name="pair"/><VariableGroup '
     'simulator="b" name="input"/></VariableGroupConnection>\n', "", "<VariableGroupConnection>"
     ": connects variable groups of different sizes (src: 2 variables, 0 groups; b: 1, 0)"),
    ('<VariableConnection><Variable simulator="ghost" name="x"/><Variable simulator="a" '
     'name="u"/></VariableConnection>\n', "", "<Variable name='x'>: names the simulator "
     "'ghost', which the file does not have"),
    ('<VariableConnection><Variable simulator="src" name="x"/><Variable simulator="a" '
     'name="x"/></VariableConnection>\n', "", "<VariableConnection>: connects src.x (output) "
     "and a.x (output); one must be an output, the other an input"),
])
def test_osp_mistakes_are_one_line(ssp_fmus, ssp_kit, tmp_path, capsys, connections, functions,
                                   expected):
    folder = osp_folder(tmp_path, ssp_kit, ssp_fmus, connections, functions)
    out = tmp_path / "o"
    assert main(["ssp", "import", str(folder), "-o", str(out / "d.yaml")]) == 1
    err = capsys.readouterr().err
    text = (folder / "OspSystemStructure.xml").read_text().splitlines()
    tag = expected.split(">")[0].split()[0]
    line = next(i for i, t in enumerate(text, 1) if tag in t and "Functions" not in t)
    assert err == f"fmuloop: error: osp: OspSystemStructure.xml line {line} {expected}\n"
    assert not out.exists()
