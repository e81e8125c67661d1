"""The co-simulation test FMUs that behave like other tools' exports (tests/fmus/
exporter_fmus.py, typed_fmus.py), run by fmuloop and by libcosim (Open Simulation Platform's C++
master, through libcosimpy), at the same communication step and start values; prints the
largest difference per case.

libcosimpy is not a dependency: ``pip install libcosimpy`` into the environment first (it runs
FMI 2.0 co-simulation FMUs). Run: ``python studies/libcosim_compare.py [--out DIR]``.
"""
from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
STEP = 1e-3
#: (stem, outputs, start values, stop time, what it checks)
CASES = [
    ("crane_20sim", ["mt0", "x"], {"mt0_init": 69.0}, 1.0, "start value after setupExperiment"),
    ("names", ["x y", "yes", "1e3", "#n", "ü"], {"u[1]": 1.5}, 1.0, "names that YAML quotes"),
    ("stair", ["counter"], {}, 1.0, "no continuous states"),
    ("fmikit_enum", ["q", "y"], {"mode": 2, "u": 1.5}, 1.0, "breaks fmpy's rules"),
    ("fixed_step", ["x"], {"u": 2.0}, 1.0, "fixed communication step"),
    ("tolerance", ["tol_seen", "stop_seen"], {}, 0.5, "tolerance and stop time handed on"),
    ("resource_gain", ["gain_read"], {}, 0.2, "resources (file URI)"),
]


def _load(name: str, path: Path):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def build(out: Path) -> dict:
    typed = _load("fmuloop_tests_typed_fmus", ROOT / "tests/fmus/typed_fmus.py")
    exporters = _load("fmuloop_tests_exporter_fmus", ROOT / "tests/fmus/exporter_fmus.py")
    return {**typed.build_all(out), **exporters.build_exporter_fmus(out, typed)}


def run_fmuloop(path: Path, outputs, start, stop) -> np.ndarray:
    import fmuloop
    from fmuloop.fmus.description import read_description
    md = read_description(path, validate=False)
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    block = {"type": "fmu", "path": str(path), "kind": "cs", "outputs": {"y": outputs},
             "validate": path.stem != "fmikit_enum"}
    block["start"] = {k: v for k, v in start.items() if k not in inputs} or None
    blocks, wires = {"f": block}, []
    if inputs & set(start):
        block["inputs"] = {}
        for i, k in enumerate(sorted(inputs & set(start))):
            blocks[f"c{i}"] = {"type": "constant", "params": {"value": start[k]}}
            block["inputs"][f"u{i}"] = k
            wires.append(f"c{i}.y -> f.u{i}")
    d = fmuloop.load({"simulation": {"stop_time": stop, "step": STEP}, "blocks": blocks,
                      "connections": wires, "log": ["f.y"]})
    return d.run(plots=False).signals["f.y"]


def run_libcosim(path: Path, outputs, start, stop) -> np.ndarray:
    from fmuloop.fmus.description import read_description
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
    log_output_level(CosimLogLevel.WARNING)
    md = read_description(path, validate=False)
    vars_ = {v.name: v for v in md.modelVariables}
    ns = int(round(STEP * 1e9))
    ex = CosimExecution.from_step_size(step_size=ns)
    slave = CosimLocalSlave(fmu_path=str(path), instance_name="f")
    idx = ex.add_local_slave(local_slave=slave)
    for k, val in start.items():
        v = vars_[k]
        if v.type == "Real":
            ex.real_initial_value(idx, v.valueReference, float(val))
        else:
            ex.integer_initial_value(idx, v.valueReference, int(val))
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    rows = []

    def sample():
        row = []
        for name in outputs:
            v = vars_[name]
            get = obs.last_real_values if v.type == "Real" else obs.last_integer_values
            row.append(float(get(idx, [v.valueReference])[0]))
        rows.append(row)
    n = int(round(stop / STEP))
    ex.step(1)            # initializes, then one step: libcosim has no step 0 to observe
    sample()
    for _ in range(n - 1):
        ex.step(1)
        sample()
    return np.asarray(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", help="folder for the built FMUs (default: a temporary one)")
    a = ap.parse_args(argv)
    try:
        import libcosimpy  # noqa: F401
    except ImportError:
        print("libcosimpy is not installed: pip install libcosimpy", file=sys.stderr)
        return 1
    with tempfile.TemporaryDirectory() as tmp:
        fmus = build(Path(a.out or tmp))
        print(f"{'case':16s} {'checks':36s} max |fmuloop - libcosim|")
        for stem, outputs, start, stop, what in CASES:
            ours = run_fmuloop(fmus[stem], outputs, start, stop)
            try:
                theirs = run_libcosim(fmus[stem], outputs, start, stop)
            except Exception as err:  # noqa: BLE001 - report and go on
                print(f"{stem:16s} {what:36s} libcosim failed: {err}")
                continue
            # libcosim's rows are after each step (t = h, 2h, ...); fmuloop's from t = 0
            n = min(len(theirs), len(ours) - 1)
            diff = np.max(np.abs(ours[1:n + 1] - theirs[:n]), axis=0)
            cols = ", ".join(f"{c}: {d:.3g}" for c, d in zip(outputs, diff)) if diff.max() else ""
            print(f"{stem:16s} {what:36s} {diff.max():.3g}" + (f" ({cols})" if cols else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
