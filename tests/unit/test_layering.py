"""Layering: every fmuloop module imports only from its own layer and the layers below it
(core < blocks < fmus < runner.results < runner.engine < runner.frontend < runner.app), the
modules import each other without cycles, the runner names no block type, and the registries
(blocks, solvers, metric kinds) are what the schema reads."""
from __future__ import annotations

import ast
import graphlib
from pathlib import Path

import numpy as np
import pytest

from fmuloop.blocks.registry import all_block_types, plugin_modules
from fmuloop.runner.engine.solvers import registry as solvers
from fmuloop.runner.engine.solvers.explicit_rk import ExplicitRK
from fmuloop.runner.frontend.json_schema import diagram_schema
from fmuloop.runner.results.metric_kinds import KIND_TABLE, Kind
from fmuloop.runner.results.metrics import KINDS, Metrics

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = {"core": "fmuloop", "blocks": "fmuloop.blocks", "fmus": "fmuloop.fmus",
            "runner": "fmuloop.runner"}
#: the layers, lowest first; a module belongs to the last (longest) prefix it starts with
LAYERS = ("fmuloop", "fmuloop.blocks", "fmuloop.fmus", "fmuloop.runner.results",
          "fmuloop.runner.engine", "fmuloop.runner.frontend", "fmuloop.runner.app")
#: modules outside the layer packages, and the layer they belong to: ``python -m
#: fmuloop.runner`` is the command line; the runner's ``__init__`` holds a docstring only
PLACED = {"fmuloop.runner.__main__": "fmuloop.runner.app",
          "fmuloop.runner": "fmuloop.runner.results"}


def modules() -> dict[str, Path]:
    """Every module of the four code folders (the bundled FMUs' sources excluded)."""
    out = {}
    for folder, pkg in PACKAGES.items():
        for f in (ROOT / folder).rglob("*.py"):
            rel = f.relative_to(ROOT / folder).with_suffix("")
            parts = [p for p in rel.parts if p != "__init__"]
            if "src" in parts or "pythonfmu" in parts:
                continue
            out[".".join([pkg, *parts])] = f
    return out


def imports(name: str, path: Path) -> dict[str, int]:
    """Every fmuloop module ``name`` imports, at module level or inside functions, with the
    line of the first such import."""
    found: dict[str, int] = {}
    pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
    for nd in ast.walk(ast.parse(path.read_text())):
        if isinstance(nd, ast.Import):
            names = [a.name for a in nd.names]
        elif isinstance(nd, ast.ImportFrom):
            base = nd.module or ""
            if nd.level:
                up = pkg.split(".")[: len(pkg.split(".")) - nd.level + 1]
                base = ".".join(up + ([base] if base else []))
            names = [base, *(f"{base}.{a.name}" for a in nd.names)]
        else:
            continue
        for m in names:
            if m.startswith("fmuloop"):
                found.setdefault(m, nd.lineno)
    return found


def layer(module: str) -> int:
    """The index in ``LAYERS`` of the layer ``module`` belongs to."""
    module = PLACED.get(module, module)
    return max(i for i, lay in enumerate(LAYERS)
               if module == lay or module.startswith(lay + "."))


MODULES = modules()


def test_every_module_is_in_a_layer():
    assert {"fmuloop.fmus.adapter", "fmuloop.runner.app.export.slave",
            "fmuloop.runner.app.ssp.importer", "fmuloop.runner.engine.compiled.jit"} <= \
        set(MODULES)
    for name in MODULES:
        layer(name)                                # ValueError for a module outside LAYERS


def test_no_module_imports_from_a_layer_above_its_own():
    """Lazy imports inside functions count too: a layer that needs a higher one at run time
    is still tied to it."""
    upward = [f"{MODULES[name].relative_to(ROOT)}:{line}: {name} imports {m}"
              for name in MODULES for m, line in imports(name, MODULES[name]).items()
              if layer(m) > layer(name)]
    assert not upward, "\n".join(upward)


def test_the_fmu_plant_layer_and_the_blocks_know_nothing_above_them():
    assert layer("fmuloop.fmus.block") < layer("fmuloop.runner.results.metrics")
    assert "fmuloop.fmus" not in (ROOT / "blocks" / "registry.py").read_text()
    from fmuloop.fmus.adapter import FMUInstance
    with pytest.raises(TypeError, match="open_fmu"):
        FMUInstance("plant.fmu")                   # the base of the version/kind classes


def test_fmu_block_registers_itself():
    assert "fmuloop.fmus.block" in plugin_modules()
    from fmuloop.fmus.block import FMUBlock
    assert all_block_types()["fmu"] is FMUBlock
    assert FMUBlock.yaml_keys == ("path", "kind", "inputs", "outputs", "start", "step",
                                  "tolerance", "validate", "interpolate_inputs")


def test_runner_names_no_block_type():
    types = set(all_block_types())
    for name, path in MODULES.items():
        if not name.startswith("fmuloop.runner"):
            continue
        for nd in ast.walk(ast.parse(path.read_text())):
            if isinstance(nd, ast.Compare):
                for c in [nd.left, *nd.comparators]:
                    assert not (isinstance(c, ast.Constant) and c.value in types), \
                        (name, nd.lineno, c.value)


def test_modules_import_each_other_without_cycles():
    """Over every fmuloop module, lazy imports inside functions included."""
    names = set(MODULES)
    graph = {}
    for name in names:
        deps = set()
        for m in imports(name, MODULES[name]):
            while m and m not in names:        # fmuloop.x.y.func -> fmuloop.x.y
                m = m.rpartition(".")[0]
            if m and m != name and not name.startswith(m + "."):
                deps.add(m)
        graph[name] = {d for d in deps if not (d + ".").startswith(name + ".")}
    try:
        graphlib.TopologicalSorter(graph).prepare()
    except graphlib.CycleError as err:
        raise AssertionError(f"import cycle: {' -> '.join(err.args[1])}") from err
    assert "fmuloop.runner.app.api" not in graph["fmuloop.runner.app.session"]


# ------------------------------------------------------------------ registries
class Heun(ExplicitRK):
    """Heun's method (order 2): a solver added by one registry entry, for this test."""
    name = "heun"
    A = ((), (1.0,))
    B = (0.5, 0.5)
    C = (0.0, 1.0)


LINEAR = """\
simulation: {stop_time: 1, step: STEP, solver: heun}
blocks:
  sys: {type: state_space, params: {A: [[0, 1], [-4, -0.4]], B: [[0], [0]], x0: [1, 0]}}
  zero: {type: constant, params: {value: [0]}}
connections: [zero.y -> sys.u]
log: [sys.y]
"""


def test_a_new_solver_is_one_registry_entry(monkeypatch):
    from scipy.linalg import expm

    from fmuloop.runner.app.api import load_text, run_diagram
    monkeypatch.setitem(solvers.SOLVERS, "heun", solvers.SolverEntry(Heun, "Heun, order 2"))
    solver = diagram_schema()["definitions"]["SimulationSpec"]["properties"]["solver"]
    assert "heun" in solver["anyOf"][0]["enum"]          # or a $name (anyOf[1])
    exact = (expm(np.array([[0, 1], [-4, -0.4]])) @ [1.0, 0.0])
    errs = []
    for h in (0.02, 0.01):
        r = run_diagram(load_text(LINEAR.replace("STEP", str(h))), plots=False)
        errs.append(np.max(np.abs(r.signals["sys.y"][-1] - exact)))
    assert 3.6 < errs[0] / errs[1] < 4.4                  # second order


def test_unknown_solver_lists_the_registry():
    from fmuloop.errors import DiagramError
    from fmuloop.runner.app.api import load_text
    with pytest.raises(DiagramError, match=r"unknown solver 'heun'; expected one of euler, "
                                           r"rk4, RK45"):
        load_text(LINEAR.replace("STEP", "0.01"))


def test_schema_reads_the_metric_kinds():
    kind = diagram_schema()["definitions"]["MetricSpec"]["properties"]["kind"]
    assert kind["anyOf"][0]["enum"] == list(KINDS)
    assert all(KIND_TABLE[k].group in Metrics._GROUPS for k in KINDS)   # an accumulator each


MEAN_SQUARE = """\
simulation: {stop_time: 1, step: 0.01, solver: rk4}
blocks:
  ref: {type: trajectory, params: {q: ["sin(3*t)", "2*t"]}}
metrics:
  ms: {kind: mean_square, signal: ref.q, window: [0.2, 1]}
  rms: {kind: rms, signal: ref.q, window: [0.2, 1]}
"""


def test_a_new_metric_kind_is_one_table_entry(monkeypatch):
    """The recipe of docs/architecture.md: one entry, and the schema, the loader and the
    results know the kind."""
    from fmuloop.runner.app.api import load_text, run_diagram
    monkeypatch.setitem(KIND_TABLE, "mean_square", Kind(
        "mean of s^2 over the window, per component", "sq", lambda a, c, s: a.sq / c * s * s))
    kind = diagram_schema()["definitions"]["MetricSpec"]["properties"]["kind"]
    assert "mean_square" in kind["anyOf"][0]["enum"]
    m = run_diagram(load_text(MEAN_SQUARE), plots=False).metrics
    np.testing.assert_allclose(m["ms"], np.square(m["rms"]), rtol=1e-14)


def test_no_python_file_is_over_500_lines():
    """A module (code, tests, benchmarks, studies) that grows past 500 lines mixes concerns:
    split it."""
    folders = [*PACKAGES, "tests", "bench", "studies"]
    files = [f for d in folders for f in (ROOT / d).rglob("*.py")
             if not {"src", "pythonfmu", ".venv", "build"} & set(f.relative_to(ROOT).parts)]
    assert len(files) > 100
    long = {str(f.relative_to(ROOT)): n for f in files
            if (n := len(f.read_text().splitlines())) > 500}
    assert not long, f"over 500 lines: {long}"
