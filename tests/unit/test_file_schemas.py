"""The JSON Schemas of ``fmuloop schema`` (diagram, sweep, tune) against the loaders that read
those files: every file under diagrams/ validates against the schema of its kind (the kind its
loader accepts, the one its modeline names) and no other; invalid files of each kind are
refused by the schema and by the loader; a sweep or tune file the loader accepts is never
flagged by the schema (hypothesis)."""
from __future__ import annotations

import re
from pathlib import Path

import jsonschema
import pytest
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from fmuloop.errors import DiagramError, FmuloopError
from fmuloop.runner.app.compile import check_diagram
from fmuloop.runner.app.file_schemas import KINDS, schema
from fmuloop.runner.app.sweep import load_sweep
from fmuloop.runner.app.tune_file import load_tune
from fmuloop.runner.frontend.diagram import load_diagram
from fmuloop.runner.frontend.safe_yaml import load_yaml

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted((ROOT / "diagrams").rglob("*.yaml"))
LOADERS = {"diagram": load_diagram, "sweep": load_sweep, "tune": load_tune}
#: what the tool refuses of a file before it runs it (a diagram: what `fmuloop validate` does)
CHECKS = {**LOADERS, "diagram": lambda f: check_diagram(load_diagram(f))}
MODELINE = re.compile(r"^# yaml-language-server: \$schema=\.\./build/schemas/(\w+)\.json$")


@pytest.fixture(scope="module")
def validators() -> dict[str, jsonschema.Draft7Validator]:
    out = {}
    for kind in KINDS:
        s = schema(kind)
        assert s["$schema"] == "http://json-schema.org/draft-07/schema#"
        jsonschema.Draft7Validator.check_schema(s)
        out[kind] = jsonschema.Draft7Validator(s)
    return out


def loader_kinds(path: Path) -> list[str]:
    """The kinds whose loader reads ``path`` without an error."""
    ok = []
    for kind, load in LOADERS.items():
        try:
            load(path)
        except DiagramError:
            continue
        ok.append(kind)
    return ok


def test_diagrams_folder_has_every_kind():
    kinds = {k for p in SHIPPED for k in loader_kinds(p)}
    assert kinds == set(KINDS) and len(SHIPPED) >= 20


@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_every_shipped_file_validates_against_the_schema_of_its_kind(path, validators):
    text = path.read_text()
    data, _ = load_yaml(text, str(path))
    (kind,) = loader_kinds(path)                          # exactly one loader reads it
    m = MODELINE.match(text.splitlines()[0])
    assert (m.group(1) if m else "diagram") == kind       # its modeline (if any) names it
    errors = [f"{'/'.join(map(str, e.absolute_path))}: {e.message}"
              for e in validators[kind].iter_errors(data)]
    assert not errors, errors
    assert [k for k, v in validators.items() if v.is_valid(data)] == [kind]


def refused(validators, kind: str, text: str, tmp_path: Path) -> str:
    """Assert the schema of ``kind`` and the tool both refuse ``text``; the tool's message."""
    data = yaml.safe_load(text)
    assert not validators[kind].is_valid(data), text
    f = tmp_path / f"bad_{kind}.yaml"
    f.write_text(text)
    with pytest.raises(FmuloopError) as err:
        CHECKS[kind](f)
    return str(err.value)


def first_error(validator, text: str) -> tuple[str, str]:
    e = jsonschema.exceptions.best_match(validator.iter_errors(yaml.safe_load(text)))
    return "/".join(map(str, e.absolute_path)), e.message


PD = (ROOT / "diagrams" / "pd_robot.yaml").as_posix()


def test_extends_diagrams_are_partial_but_checked(validators, tmp_path):
    v = validators["diagram"]
    child = f"extends: {PD}\nsimulation: {{step: 0.002}}\n"
    assert v.is_valid(yaml.safe_load(child))              # no stop_time, no blocks: partial
    f = tmp_path / "child.yaml"
    f.write_text(child)
    assert load_diagram(f).spec.simulation.step == 0.002
    assert not v.is_valid(yaml.safe_load("simulation: {step: 0.002}\n"))   # no extends: whole
    msg = refused(validators, "diagram", child + "blocks:\n  ctrl: {type: pd_controller, "
                  "params: {kp: 20, kq: 3}}\n", tmp_path)
    assert "kq" in msg
    assert first_error(v, child + "bogus: 1\n") == \
        ("", "Additional properties are not allowed ('bogus' was unexpected)")
    refused(validators, "diagram", child + "bogus: 1\n", tmp_path)
    assert first_error(v, "extends: 3\n")[0] == "extends"


def test_parameter_references_are_values_anywhere(validators, tmp_path):
    v = validators["diagram"]
    text = (ROOT / "diagrams" / "pd_robot.yaml").read_text()
    text = text.replace("parameters", "x") + "parameters: {T: 2, kp: 30, gains: {kp: 5, kd: 3}}\n"
    ok = text.replace("stop_time: 10", "stop_time: $T").replace("kp: 20, kd: 10", "kp: $kp, "
                                                                 "kd: 10")
    assert v.is_valid(yaml.safe_load(ok))
    f = tmp_path / "ok.yaml"
    f.write_text(ok)
    d = load_diagram(f)
    assert d.spec.simulation.stop_time == 2 and d.spec.blocks["ctrl"].params["kp"] == 30
    whole = text.replace("params: {kp: 20, kd: 10}", "params: $gains")
    assert v.is_valid(yaml.safe_load(whole))
    f.write_text(whole)
    assert load_diagram(f).spec.blocks["ctrl"].params == {"kp": 5, "kd": 3}
    # a reference inside a longer text is not a value (the loader says so)
    msg = refused(validators, "diagram", text.replace("stop_time: 10", "stop_time: 2*$T"),
                  tmp_path)
    assert "$T must be the whole value" in msg
    msg = refused(validators, "diagram", text.replace("{T: 2,", "{2T: 2,"), tmp_path)
    assert "parameter name '2T' must be an identifier" in msg


@pytest.mark.parametrize("edit, where", [
    (("solver: rk4", "solver: rk5"), "simulation/solver"),
    (("stop_time: 10", "stop_time: ten"), "simulation/stop_time"),
    (("type: pd_controller", "type: pd_controler"), "blocks/ctrl"),
    (("kind: final", "kind: last"), "metrics/q_final/kind"),
    (("window: [1, 10]", "window: [1, 10, 20]"), "metrics/rms_tracking_1_10s/window"),
])
def test_invalid_diagrams_are_refused(validators, tmp_path, edit, where):
    text = (ROOT / "diagrams" / "pd_robot.yaml").read_text()
    assert edit[0] in text
    bad = text.replace(*edit)
    assert first_error(validators["diagram"], bad)[0] == where
    refused(validators, "diagram", bad, tmp_path)


SWEEP = "grid:\n  simulation.seed: [1, 2]\n"


@pytest.mark.parametrize("text, where, loader_says", [
    ("grid:\n  simulation.seed: 3\n", "grid/simulation.seed", "expects a list of values"),
    ("grid:\n  label: [a, b]\n", "grid", "is a key of a variant item"),
    ("grid:\n  blocks..kp: [1]\n", "grid", "is not a dotted path"),
    ("variants: []\n", "variants", "non-empty list"),
    ("variants:\n  - {label: \"\", simulation.seed: 1}\n", "variants/0/label",
     "expects a one-line name"),
    (SWEEP + "grids: {}\n", "", "unknown key 'grids'"),
    (SWEEP + "metrics: []\n", "metrics", "non-empty list"),
    (SWEEP + "table:\n  columns: {e: \"x[a]\"}\n", "table/columns/e", "expects a metric name"),
    (SWEEP + "table:\n  columns: {e: x}\n  digits: 20\n", "table/digits", "1..15"),
    (SWEEP + "table:\n  colums: {e: x}\n", "table", "did you mean 'columns'"),
    ("metrics: [a]\n", "", "needs 'grid'"),
    # falsy values are not "absent" (found by the property test below)
    (SWEEP + "table:\n  columns: {e: x}\n  reference: 0\n", "table/reference",
     "expects a mapping of row labels"),
    (SWEEP + "table:\n  columns: {e: x}\n  reference: []\n", "table/reference",
     "expects a mapping of row labels"),
])
def test_invalid_sweep_files_are_refused(validators, tmp_path, text, where, loader_says):
    assert first_error(validators["sweep"], text)[0] == where
    assert loader_says in refused(validators, "sweep", text, tmp_path)


TUNE = """\
parameters:
  kp: {set: blocks.ctrl.params.kp, bounds: [5, 50]}
objective:
  distance: {"q_final[0]": 0.1}
optimizer: {method: nelder_mead, budget: 4}
"""


@pytest.mark.parametrize("edit, where, loader_says", [
    (("method: nelder_mead", "method: bfgs"), "optimizer/method", "unknown key 'bfgs'"),
    (("budget: 4}", "budget: 4, options: {popsize: 3}}"), "optimizer/options",
     "unknown key 'popsize'"),
    (("{\"q_final[0]\": 0.1}", "{\"q_final[0]\": 0}"), "objective/distance/q_final[0]",
     "the target of q_final[0] is 0"),
    (("distance: {", "weighted_sum: {a: 1}\n  distance: {"), "objective",
     "give exactly one of"),
    (("bounds: [5, 50]", "bounds: [5, 50, 500]"), "parameters/kp/bounds",
     "expects [low, high]"),
    (("kp: {set", "2kp: {set"), "parameters", "must be an identifier"),
    (("bounds: [5, 50]}", "bounds: [5, 50], log: \"yes\"}"), "parameters/kp/log",
     "expects true or false"),
    (("set: blocks.ctrl.params.kp", "set: \"blocks.ctrl.params.kp=3\""),
     "parameters/kp/set", "is not a --set path"),
    (("optimizer: {method: nelder_mead, budget: 4}\n", ""), "", "no optimizer:"),
    # found by the hypothesis test below: the loader took options: 0 as no options and
    # failed with a TypeError on a list as the method
    (("budget: 4}", "budget: 4, options: 0}"), "optimizer/options",
     "optimizer: options: expects a mapping"),
    (("method: nelder_mead", "method: [nelder_mead]"), "optimizer/method",
     "unknown key ['nelder_mead'] (did you mean 'nelder_mead'?); optimizer: method takes"),
    # scenarios (tune_scenarios.py) and how the objective combines them (tune_objective.py)
    (("objective:", "scenarios: 3\nobjective:"), "scenarios",
     "scenarios: expects a sweep file (relative to the tune file), a list of variants"),
    (("objective:", "scenarios: {variants: [{label: a}], table: {}}\nobjective:"),
     "scenarios", "unknown key 'table'; scenarios: takes grid, variants"),
    (("objective:", "scenarios: [{label: a, simulation.seed: 1}]\nobjective:\n  combine: "
                    "minimax"), "objective/combine", "unknown key 'minimax'"),
    (("objective:", "scenarios: [{label: a, simulation.seed: 1}]\nobjective:\n  weights: "
                    "{a: -1}"), "objective/weights/a", "a weight must be > 0"),
    (("distance: {\"q_final[0]\": 0.1}", "metric: 3"), "objective/metric",
     "objective: metric: expects a metric cell"),
    (("{\"q_final[0]\": 0.1}", "{\"q_final[0]\": {a: 0}}"),       # a: not a scenario
     "objective/distance/q_final[0]/a", "must be a finite number, got {'a': 0}"),
])
def test_invalid_tune_files_are_refused(validators, tmp_path, edit, where, loader_says):
    assert edit[0] in TUNE
    bad = TUNE.replace(*edit)
    assert first_error(validators["tune"], bad)[0] == where
    assert loader_says in refused(validators, "tune", bad, tmp_path)


# ------------------------------------------------------------------ the schemas never flag
# what the loaders read: valid sweep and tune files in every form the loaders take (blanks in
# paths and cells, numbers as labels, nulls where a default applies), some with one mutation
VALUES = st.one_of(st.integers(-3, 3), st.floats(-1e3, 1e3), st.booleans(), st.none(),
                   st.sampled_from(["x", "", "a\nb", "ss[0]", "x[a]", "$k"]),
                   st.lists(st.integers(0, 3), max_size=3),
                   st.fixed_dictionaries({"a": st.just(1)}))   # fresh: _mutate edits it
BAD = st.one_of(VALUES, st.sampled_from(["a..b", "a=b", " ", "x[1", "2k", "bogus"]))
GRID_PATHS = ["simulation.seed", " blocks . ctrl.params.kp ", "parameters.k"]
VARIANT_PATHS = ["simulation.step", "blocks.plant.params.q0.0", "log"]
CELLS = st.sampled_from(["x", "x[1]", " e [2] ", "rms_a", "ss_rms_error[0]"])
LABELS = st.one_of(st.sampled_from(["PID", "proposed", " x ", "Table 5-1"]),
                   st.integers(0, 9), st.floats(0.5, 9.5))


def _yaml_text(v) -> str:
    from fmuloop.runner.frontend.loader import yaml_text
    return yaml_text(v)


def _mutate(draw, node: dict) -> None:
    """Replace one value somewhere in ``node`` (or add an unknown key) by something odd."""
    spots, stack = [], [node]
    while stack:
        n = stack.pop()
        if isinstance(n, dict):
            spots += [(n, k) for k in n] + [(n, "bogus")]
            stack += list(n.values())
        elif isinstance(n, list):
            spots += [(n, i) for i in range(len(n))]
            stack += n
    parent, key = draw(st.sampled_from(spots))
    value = draw(BAD)
    if isinstance(parent, dict) and draw(st.booleans()) and key in parent:
        parent[value if isinstance(value, str) else str(value)] = parent.pop(key)   # the key
    else:
        parent[key] = value


@st.composite
def sweep_files(draw) -> dict:
    d: dict = {}
    if draw(st.booleans()):
        keys = draw(st.lists(st.sampled_from(GRID_PATHS), min_size=1, max_size=2, unique=True))
        d["grid"] = {k: draw(st.lists(VALUES, min_size=1, max_size=3, unique_by=_yaml_text))
                     for k in keys}
    labels = []
    if "grid" not in d or draw(st.booleans()):
        items = []
        for _ in range(draw(st.integers(1, 2))):
            keys = draw(st.lists(st.sampled_from(VARIANT_PATHS), min_size=1, max_size=2,
                                 unique=True))
            item = {k: draw(VALUES) for k in keys}
            if draw(st.booleans()):
                item["label"] = draw(LABELS)
                labels.append(str(item["label"]))
            if draw(st.booleans()):
                item["diagram"] = "base.yaml"
            items.append(item)
        d["variants"] = items
    if draw(st.booleans()):
        d["metrics"] = draw(st.lists(st.sampled_from(["a", "rms.x", "q_final"]), min_size=1,
                                     max_size=2))
    if draw(st.booleans()):
        cols = draw(st.dictionaries(st.sampled_from(["e1", "error link 2", "3"]), CELLS,
                                    min_size=1, max_size=2))
        table: dict = {"columns": cols}
        for key, values in (("title", st.one_of(st.none(), st.sampled_from(["T", ""]))),
                            ("digits", st.integers(1, 15)),
                            ("reference_label", st.sampled_from(["paper", " p "]))):
            if draw(st.booleans()):
                table[key] = draw(values)
        if draw(st.booleans()):
            table["reference"] = None if not labels or draw(st.booleans()) else {
                lab: draw(st.lists(st.floats(-9, 9), min_size=len(cols), max_size=len(cols)))
                for lab in labels[:1]}
        d["table"] = table
    if draw(st.booleans()):
        _mutate(draw, d)
    return d


#: the sweep file a drawn tune file may name as its scenarios (written beside it)
SCENARIO_SWEEP = """\
variants:
  - {label: a, simulation.seed: 1}
  - {label: b, simulation.seed: 2}
table:
  columns: {x: "x"}
  reference: {a: [1.5], b: [2]}
"""


@st.composite
def scenario_specs(draw) -> tuple[list[str], object]:
    """No scenarios, the sweep file ``SCENARIO_SWEEP``, or inline ones (a list of variants,
    or a mapping with variants: and/or grid:); with the scenario names."""
    form = draw(st.sampled_from(["none", "file", "list", "variants", "grid"]))
    if form == "none":
        return [], None
    if form == "file":
        return ["a", "b"], "scen.yaml"
    if form == "grid":
        return ["000", "001"], {"grid": {"simulation.seed": [1, 2]}}
    items = [{"label": lab, draw(st.sampled_from(VARIANT_PATHS)): draw(VALUES)}
             for lab in ("p", "q")]
    return ["p", "q"], items if form == "list" else {"variants": items}


PATH_POOL = ["blocks.ctrl.params.kp", " blocks.ctrl.params.kd ", "parameters.k",
             "blocks.f.params.k.0", "simulation.seed"]


@st.composite
def tune_files(draw) -> dict:
    from fmuloop.runner.app.tune_file import METHODS

    names = draw(st.lists(st.sampled_from(["kp", "k1", "_x"]), min_size=1, max_size=2,
                          unique=True))
    pool = draw(st.permutations(PATH_POOL))
    params = {}
    for i, name in enumerate(names):
        paths = pool[2 * i: 2 * i + draw(st.integers(1, 2))]
        lo = draw(st.integers(1, 50))
        hi = lo + draw(st.one_of(st.integers(1, 50), st.floats(0.5, 50)))
        p = {"set": paths[0] if len(paths) == 1 and draw(st.booleans()) else paths,
             "bounds": [lo, hi]}
        for key, values in (("log", st.booleans()), ("integer", st.booleans()),
                            ("start", st.one_of(st.none(), st.floats(lo, hi)))):
            if draw(st.booleans()):
                p[key] = draw(values)
        params[name] = p
    names, scenarios = draw(scenario_specs())
    kind = draw(st.sampled_from(["distance", "weighted_sum", "metric"]))
    nonzero = st.one_of(st.integers(1, 9), st.floats(-9, -0.1), st.floats(0.1, 9))
    per = st.fixed_dictionaries({n: nonzero for n in names}) if names else nonzero
    if kind == "metric":
        spec = draw(st.one_of(CELLS, st.fixed_dictionaries({n: CELLS for n in names}))
                    if names else CELLS)
    elif kind == "distance" and scenarios == "scen.yaml" and draw(st.booleans()):
        spec = "reference"
    else:
        spec = draw(st.dictionaries(CELLS, st.one_of(nonzero, per), min_size=1, max_size=2))
    objective: dict = {kind: spec}
    if names and draw(st.booleans()):
        objective["combine"] = draw(st.sampled_from(["sum", "worst"]))
    if names and draw(st.booleans()):
        objective["weights"] = {n: draw(st.floats(0.1, 9)) for n in names[:1]}
    if draw(st.booleans()):
        objective["penalty"] = draw(st.integers(0, 10 ** 4))
    stages = []
    for _ in range(draw(st.integers(1, 2))):
        m = draw(st.sampled_from(sorted(METHODS)))
        stage: dict = {"method": m}
        if draw(st.booleans()):
            stage["budget"] = draw(st.integers(1, 9))
        if draw(st.booleans()):
            stage["options"] = None if draw(st.booleans()) else {
                o: 1 for o in draw(st.lists(st.sampled_from(METHODS[m]), max_size=2))}
        stages.append(stage)
    given = sum(s.get("budget", 0) for s in stages)
    d = {"parameters": params, "objective": objective,
         "optimizer": stages[0] if len(stages) == 1 and draw(st.booleans()) else stages}
    if scenarios is not None:
        d["scenarios"] = scenarios
    if any("budget" not in s for s in stages) or draw(st.booleans()):
        d["budget"] = given + draw(st.integers(1, 3)) * any("budget" not in s for s in stages)
    if draw(st.booleans()):
        _mutate(draw, d)
    return d


def _accepted(validators, kind: str, data: dict, folder: Path) -> bool:
    """Whether the loader reads ``data``; if it does, the schema must accept it too."""
    f = folder / f"{kind}.yaml"
    f.write_text(yaml.safe_dump(data, sort_keys=False))
    try:
        LOADERS[kind](f)
    except DiagramError:
        return False
    errors = [e.message for e in validators[kind].iter_errors(data)]
    assert not errors, (data, errors)
    return True


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                   HealthCheck.filter_too_much])
@given(data=sweep_files())
def test_the_sweep_schema_never_flags_what_load_sweep_reads(validators, tmp_path_factory,
                                                             data):
    folder = tmp_path_factory.mktemp("sweep")
    (folder / "base.yaml").write_text("x: 1\n")
    assume(_accepted(validators, "sweep", data, folder))     # only files the loader reads


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                   HealthCheck.filter_too_much])
@given(data=tune_files())
def test_the_tune_schema_never_flags_what_load_tune_reads(validators, tmp_path_factory, data):
    folder = tmp_path_factory.mktemp("tune")
    (folder / "scen.yaml").write_text(SCENARIO_SWEEP)
    assume(_accepted(validators, "tune", data, folder))


def test_schema_command_writes_each_kind(tmp_path):
    import json

    from tests.cli.inproc import fmuloop
    for kind in KINDS:
        rc, out, _ = fmuloop("schema", "--kind", kind, "-o", tmp_path / f"{kind}.json")
        assert rc == 0 and f"{kind}.json" in out
        assert json.loads((tmp_path / f"{kind}.json").read_text()) == schema(kind)
    rc, _, err = fmuloop("schema", "--kind", "plot")
    assert rc == 2 and "invalid choice: 'plot'" in err
