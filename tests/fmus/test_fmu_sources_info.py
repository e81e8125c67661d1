"""Where an FMU's files come from and what `fmu info` prints: resources read through a path
that needs URI escaping, an FMU shipping only C sources (compiled, cached, run, equal to fmpy
on the same C built as a binary), and the `fmu info` block of every test FMU loading as YAML
and passing `fmuloop validate`."""
from __future__ import annotations

import sys
import zipfile

import numpy as np
import pytest
import yaml

from fmuloop.runner.app.cli import main

STEP = 1e-3
#: a folder name that needs escaping in a file URI: space, %, #, non-ASCII
ODD = "a b%41 #c ü"


def run_cli(tmp_path, text: str, capsys, out, name: str = "d"):
    f = tmp_path / f"{name}.yaml"
    f.write_text(text, encoding="utf-8")
    code = main(["run", str(f), "--out", str(out), "--no-plots", "--no-progress"])
    cap = capsys.readouterr()
    return code, cap.err


def signals(out) -> dict:
    with np.load(out / "signals.npz") as z:
        return {k: z[k] for k in z.files}


def case(name: str, diff: float) -> None:
    sys.__stdout__.write(f"CASE {name}: max |fmuloop - fmpy| = {diff:.3g}\n")


# ---------------------------------------------------------------- resources
@pytest.mark.parametrize("kind", ["me", "cs"])
@pytest.mark.parametrize("stem", ["resource_gain", "resource_gain_fmi3"])
def test_resources_through_a_location_that_needs_escaping(test_fmus, tmp_path, capsys, stem,
                                                          kind):
    """The run extracts the FMU inside its output folder (supervised), here one whose path
    holds a space, %, # and ü: FMI 2 gets a percent-encoded file URI, FMI 3 the plain path; the
    FMU reads resources/gain.txt through it, as it does under fmpy from such a folder."""
    from fmpy import extract, simulate_fmu
    text = f"""\
simulation: {{stop_time: 0.2, step: 1.0e-3, solver: euler, format: npz}}
blocks:
  u: {{type: expression, params: {{expr: ["1 + t"]}}}}
  g: {{type: fmu, path: '{test_fmus[stem]}', kind: {kind}, inputs: {{u: u}},
      outputs: {{y: [y, gain_read]}}}}
connections: [u.y -> g.u]
log: [g.y]
"""
    out = tmp_path / ODD / "out"
    code, err = run_cli(tmp_path, text, capsys, out)
    assert code == 0, err
    y = signals(out)["g.y"]
    assert np.all(y[:, 1] == 2.5)                             # read from resources/gain.txt
    assert not any(p.name.startswith(".fmuloop-tmp") for p in out.iterdir())
    unzipped = tmp_path / ODD / "fmpy"
    extract(str(test_fmus[stem]), str(unzipped))
    t = np.arange(201) * STEP
    sig = np.zeros(201, dtype=[("time", np.float64), ("u", np.float64)])
    sig["time"], sig["u"] = t, 1 + t
    ref = simulate_fmu(str(unzipped), fmi_type="ModelExchange" if kind == "me" else
                       "CoSimulation", stop_time=0.2, output_interval=STEP, input=sig,
                       output=["y", "gain_read"], solver="CVode", record_events=False)
    assert np.all(ref["gain_read"] == 2.5)
    got, want = y[:, 0], ref["y"]
    if kind == "cs":    # fmpy reads after doStep: y(t_k+1) = 2.5 u(t_k); fmuloop reads at t_k
        got, want = got[:-1], want[1:]
    n = min(len(want), len(got))
    diff = float(np.max(np.abs(want[:n] - got[:n])))
    assert diff <= 1e-12
    case(f"{stem} {kind} (resources under '{ODD}')", diff)


# ---------------------------------------------------------------- C sources only
COUNTER = """\
simulation: {{stop_time: 0.35, step: 1.0e-3, solver: euler, format: npz}}
blocks:
  cnt: {{type: fmu, path: '{path}', kind: {kind}, outputs: {{y: [count, x]}}}}
log: [cnt.y]
"""


@pytest.mark.parametrize("kind", ["me", "cs"])
@pytest.mark.parametrize("stem", ["counter_src", "counter_src_fmi3"])
def test_an_fmu_with_only_c_sources_is_compiled_cached_and_run(exporter_fmus, test_fmus,
                                                               tmp_path, capsys, stem, kind):
    """No binaries/: the sources (FMI 2: listed in the model description; FMI 3:
    sources/buildDescription.xml) are compiled with fmpy's CMake recipe, cached by content,
    and the run equals fmpy on the same C compiled as a binary (the counter test FMU)."""
    from fmpy import simulate_fmu
    from fmuloop.cachedir import cache_root
    path = exporter_fmus[stem]
    with zipfile.ZipFile(path) as zf:
        assert not any(n.startswith("binaries/") for n in zf.namelist())
    code, err = run_cli(tmp_path, COUNTER.format(path=path, kind=kind), capsys, tmp_path / "a")
    assert code == 0, err
    libs = sorted((cache_root() / "fmu-binaries").glob("*/counter_src.so"))
    libs = [p for p in libs if _entry_of(path) == p.parent.name]
    assert len(libs) == 1
    built = libs[0].stat().st_mtime_ns
    code, err = run_cli(tmp_path, COUNTER.format(path=path, kind=kind), capsys, tmp_path / "b")
    assert code == 0, err
    assert libs[0].stat().st_mtime_ns == built                  # the cached library, reused
    y = signals(tmp_path / "b")["cnt.y"]
    binary = test_fmus["counter" if stem == "counter_src" else "counter_fmi3"]
    ref = simulate_fmu(str(binary), fmi_type="ModelExchange" if kind == "me" else "CoSimulation",
                       stop_time=0.35, output_interval=STEP, output=["count", "x"],
                       solver="Euler", step_size=STEP, record_events=False)
    n = min(len(ref), len(y))
    assert n >= 350
    np.testing.assert_array_equal(ref["count"][:n], y[:n, 0])
    diff = float(np.max(np.abs(ref["x"][:n] - y[:n, 1])))
    assert diff <= 1e-12
    case(f"{stem} {kind} (compiled from sources)", diff)


def _entry_of(path) -> str:
    from fmpy import platform, platform_tuple
    from fmuloop.fmus.sources import _key
    return _key(path, platform_tuple if str(path).endswith("_fmi3.fmu") else platform)


def test_sources_that_do_not_compile_are_one_error(exporter_fmus, tmp_path, capsys):
    src = exporter_fmus["counter_src"]
    bad = tmp_path / "broken_src.fmu"
    with zipfile.ZipFile(src) as zi, zipfile.ZipFile(bad, "w") as zo:
        for item in zi.infolist():
            data = zi.read(item.filename)
            zo.writestr(item, data + b"\n#error broken on purpose\n"
                        if item.filename == "sources/counter.c" else data)
    code, err = run_cli(tmp_path, COUNTER.format(path=bad, kind="cs"), capsys, tmp_path / "o")
    assert code == 1 and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert "no binary for this platform" in err and "compiling its C sources failed" in err
    assert "broken on purpose" in err


@pytest.mark.parametrize("stem", ["counter_src", "counter_src_fmi3"])
def test_sources_listed_but_not_shipped_are_refused_with_the_platforms(
        exporter_fmus, tmp_path, capsys, stem):
    """Binary exports often keep the model description's ``<SourceFiles>`` (or a
    buildDescription.xml) without shipping ``sources/``: with no binary for this platform the
    FMU is refused with the platforms it has and the files it lacks (as fmpy refuses it), not
    with CMake's error; ``fmu info`` says there is nothing to compile."""
    from fmpy import simulate_fmu
    from fmuloop.fmus.info import describe
    src = exporter_fmus[stem]
    other = "win64" if stem == "counter_src" else "x86_64-windows"
    bad = tmp_path / f"{stem}_win.fmu"
    with zipfile.ZipFile(src) as zi, zipfile.ZipFile(bad, "w") as zo:
        for item in zi.infolist():     # FMI 3 keeps its buildDescription.xml, FMI 2 its list
            if not item.filename.endswith((".c", ".h")):
                zo.writestr(item, zi.read(item.filename))
        zo.writestr(f"binaries/{other}/counter_src.dll", b"a library for another platform")
    code, err = run_cli(tmp_path, COUNTER.format(path=bad, kind="cs"), capsys, tmp_path / "o")
    assert code == 1 and "Traceback" not in err and "CMake" not in err, err
    assert len(err.strip().splitlines()) == 1
    assert "has no binary for this platform" in err and "sources/counter.c" in err
    assert f"it has binaries for: {other}" in err
    assert "not in the archive (counter.c, harness_core.c" in describe(bad)
    with pytest.raises(Exception, match="cannot be simulated on the current platform"):
        simulate_fmu(str(bad))


# ---------------------------------------------------------------- fmu info of every FMU
def _block(text: str) -> str:
    return text.split("drive the FMU):\n", 1)[1]


def test_fmu_info_block_loads_and_validates_for_every_test_fmu(exporter_fmus, test_fmus,
                                                               tmp_path, capsys):
    """Every test FMU: `fmu info` prints no traceback; its block is YAML whose names read back
    as the FMU's (quoted where YAML needs it), and `fmuloop validate` passes on a diagram of
    that block alone; an FMU fmuloop cannot run gets the reason instead of a block."""
    from fmpy import read_model_description
    fmus = {**test_fmus, **exporter_fmus}
    checked = 0
    for stem, path in sorted(fmus.items()):
        args = ["fmu", "info", str(path)] + (["--no-validate"] if stem == "fmikit_enum" else [])
        assert main(args) == 0, stem
        text = capsys.readouterr().out
        md = read_model_description(str(path), validate=False)
        if stem == "scheduled_fmi3":
            assert "fmuloop cannot run this FMU: scheduled_fmi3.fmu: offers only FMI 3 " \
                   "scheduled execution" in text and "YAML block" not in text
            continue
        block = _block(text)
        spec = yaml.safe_load(block)
        (name, body), = spec.items()
        names = {v.name for v in md.modelVariables}
        assert set(body.get("start", {})) <= names, stem
        assert set(body.get("outputs", {"y": []})["y"]) <= names, stem
        d = tmp_path / f"{stem}.yaml"
        d.write_text("simulation: {stop_time: 0.01, step: 1.0e-3}\nblocks:\n" + block,
                     encoding="utf-8")
        assert main(["validate", str(d)]) == 0, (stem, capsys.readouterr().err)
        capsys.readouterr()
        checked += 1
    assert checked == len(fmus) - 1


def test_fmu_info_header_tells_the_truth(exporter_fmus, capsys):
    from fmuloop.fmus.info import describe
    text = describe(exporter_fmus["tolerance"])
    assert "  default experiment: tolerance=1e-07\n" in text       # only what it has
    src = describe(exporter_fmus["counter_src_fmi3"])
    assert "  binaries    : none\n" in src and "  sources     : 2 C file(s)" not in src
    assert "  sources     : 3 C file(s)" in src
    po = describe(exporter_fmus["params_only"])
    assert "inputs (0):\n    (none)" in po and "outputs (0):\n    (none)" in po
    body = yaml.safe_load(_block(po))["params_only"]
    assert body["start"] == {"a.b": 1.0, "on": 2.0, "text": "x: y # z"} and "outputs" not in body
