"""``fmuloop export DIAGRAM --outputs B.P ... [--inputs B.P ...] [--params B.PARAM ...] -o
NAME.fmu``: a diagram, or the part that computes the named outputs, as an FMI 2.0
co-simulation FMU built with PythonFMU (``pythonfmu build``).

The exported part is every block the outputs depend on through wires, stopping at the named
inputs (input ports of blocks of the part; each gets an ``external_input`` block that the
FMU's input variables write). Log, metrics, tables and plots are dropped; the simulation
settings (step, solver, seed, tolerances) and block names are kept, so random draws (seeded per
block name) are those of the full diagram. FMUs used by the part are copied into the FMU's
``resources/``. FMU variables are Reals named after the ports, one per element
(``dnn.dxhat[0]``, zero-based as in fmuloop; ``b.p`` for a scalar port); the listed block
parameters are fixed parameters (arrays flattened, ``b.p[i]``). At run time the FMU's
``do_step`` advances the diagram by whole grid steps (``Master.advance``) with the inputs held;
the importer's communication step must be a multiple of ``simulation.step``.

What the user's environment needs: PythonFMU FMUs run inside a Python interpreter (the
importer's, e.g. fmpy, or one the importing tool loads) that can import fmuloop and its
dependencies (numpy, scipy, sympy, pydantic, PyYAML, and fmpy if the part holds FMUs):
``pip install fmuloop`` in that environment (the version of the export is checked at load and
a mismatch is logged). On Linux a tool that is not a Python process needs libpython on its
library path (``LD_PRELOAD=libpython3.X.so``) and ``PYTHONHOME``/``PYTHONPATH`` of that
environment.
"""
from __future__ import annotations

import inspect
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

from fmuloop.errors import FmuloopError

SLAVE_SCRIPT = '''"""{doc}"""
from fmuloop.runner.app.export.slave import DiagramSlave

# PythonFMU (0.6-0.7) releases this module's globals once per instantiation (a reference it
# does not own); this one, and the one DiagramSlave adds per instance, keep them alive
_GLOBALS = globals()


class {cls}(DiagramSlave):
    """fmuloop diagram {source!r} as a co-simulation FMU (see fmuloop.runner.app.export.slave)."""
'''


class ExportError(FmuloopError, ValueError):
    """A diagram part that cannot be exported as asked."""


def _element_names(ref: str, size: int, shape) -> list[str]:
    return [ref] if size == 1 and not shape else [f"{ref}[{i}]" for i in range(size)]


def _refs(d, blocks, texts, key: str) -> list:
    from fmuloop.runner.frontend.ports import parse_ref
    out = []
    for text in texts:
        try:
            ref = parse_ref(text)
        except ValueError as err:
            raise ExportError(f"--{key} {text!r}: {err}") from err
        blk = blocks.get(ref.block)
        ports = (blk.in_ports if key == "inputs" else blk.out_ports) if blk else {}
        if ref.port not in ports:
            kind = "input" if key == "inputs" else "output"
            have = ", ".join(ports) if blk else f"blocks: {', '.join(blocks)}"
            raise ExportError(f"--{key} {text!r}: no {kind} port {ref.port!r} of "
                              f"{'block ' + repr(ref.block) if blk else 'an unknown block'} "
                              f"({have})")
        if key == "inputs" and not ref.whole:
            raise ExportError(f"--inputs {text!r}: name a whole input port (no slice)")
        out.append(ref)
    return out


def select_part(wires, inputs, outputs) -> list[str]:
    """Blocks the outputs depend on through wires, not crossing the cut inputs (in diagram
    wire order, outputs' blocks first)."""
    cut = {(r.block, r.port) for r in inputs}
    part, todo = [], [r.block for r in outputs]
    while todo:
        b = todo.pop(0)
        if b in part:
            continue
        part.append(b)
        todo += [w.src.block for w in wires if w.dst.block == b and (b, w.dst.port) not in cut]
    return part


def _param_value(d, blocks, text: str):
    """(YAML path, start values as a float array) of the block parameter ``block.param``."""
    from fmuloop.runner.frontend.expr import parse_value
    if text.count(".") != 1:
        raise ExportError(f"--params {text!r}: expected block.parameter")
    bname, pname = text.split(".")
    blk = blocks.get(bname)
    if blk is None:
        raise ExportError(f"--params {text!r}: unknown block {bname!r}")
    sig = type(blk).parameters()
    if pname not in sig or pname in ("name", "base_dir"):
        raise ExportError(f"--params {text!r}: block {bname!r} ({d.spec.blocks[bname].type}) has "
                          f"no parameter {pname!r}; it has: "
                          + ", ".join(k for k in sig if k not in ("name", "base_dir")))
    given = (d.data["blocks"][bname].get("params") or {})
    if pname in given:
        raw = parse_value(given[pname], text)
    elif sig[pname].default is not inspect.Parameter.empty:
        raw = sig[pname].default
    else:
        raise ExportError(f"--params {text!r} has no value")
    try:
        if np.asarray(raw).dtype.kind not in "iuf":
            raise TypeError(raw)
        a = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        raise ExportError(f"--params {text!r}: only numeric parameters can be FMU parameters, "
                          f"got {raw!r}") from None
    if a.ndim > 2 or not np.all(np.isfinite(a)):
        raise ExportError(f"--params {text!r}: needs finite numbers (scalar, vector or matrix)")
    return f"blocks.{bname}.params.{pname}", a


def export_fmu(diagram: str | Path, outputs: list[str], inputs: list[str] = (),
               params: list[str] = (), out: str | Path = "diagram.fmu",
               overrides: list[str] = ()) -> Path:
    """Export the part of ``diagram`` computing ``outputs`` from ``inputs`` as ``out``."""
    from fmuloop.runner.app.api import build, load_diagram, parse_wires

    out = Path(out)
    if out.suffix.lower() != ".fmu":
        raise ExportError(f"-o {out}: the FMU file must end in .fmu")
    if not outputs:
        raise ExportError("name at least one output port: --outputs block.port ...")
    model = re.sub(r"\W", "_", out.stem)
    if not re.match(r"^[A-Za-z_]", model):
        model = f"fmu_{model}"
    d = load_diagram(diagram, list(overrides))
    blocks, plan = build(d)
    try:
        outs, ins = _refs(d, blocks, outputs, "outputs"), _refs(d, blocks, inputs, "inputs")
        wires = parse_wires(d)
        part = select_part(wires, ins, outs)
        for r in ins:
            if r.block not in part:
                raise ExportError(f"--inputs {r}: block {r.block!r} is not in the part that "
                                  f"computes the outputs ({', '.join(part)})")
        cfg_params = []
        for text in params:
            path, a = _param_value(d, blocks, text)
            if text.split(".")[0] not in part:
                raise ExportError(f"--params {text!r}: block {text.split('.')[0]!r} is not in "
                                  f"the exported part ({', '.join(part)})")
            cfg_params.append({"path": path, "shape": list(a.shape), "start": a.ravel().tolist(),
                               "names": _element_names(text, a.size, a.shape)})
        cfg_outs = []
        for r in outs:
            view = plan.signal_view(r)
            shape = blocks[r.block].out_shapes()[r.port]
            cfg_outs.append({"ref": str(r), "names": _element_names(str(r), view.size,
                                                                    shape if r.whole else ())})
        cfg_ins, taken = [], set(d.spec.blocks)
        for r in ins:
            name = f"in_{r.block}_{r.port}"
            while name in taken:
                name += "_"
            taken.add(name)
            shape = blocks[r.block].in_shapes()[r.port]
            cfg_ins.append({"block": name, "port": str(r), "shape": list(shape),
                            "names": _element_names(str(r), int(np.prod(shape)), shape)})
    finally:
        for b in blocks.values():
            b.stop()
    cut = {(r.block, r.port) for r in ins}
    sub_blocks, files = {}, {}
    for name in part:
        spec = json.loads(json.dumps(d.data["blocks"][name]))
        if "path" in type(blocks[name]).yaml_keys:      # a block over a file (the fmu block)
            src = Path(str(spec["path"])).expanduser()
            src = src if src.is_absolute() else d.base_dir / src
            files[f"{name}_{src.name}"] = src
            spec["path"] = f"{name}_{src.name}"
        sub_blocks[name] = spec
    for c in cfg_ins:
        sub_blocks[c["block"]] = {"type": "external_input", "params": {"shape": c["shape"]}}
    conns = [w.text for w in wires if w.src.block in part and w.dst.block in part
             and (w.dst.block, w.dst.port) not in cut]
    conns += [f"{c['block']}.y -> {c['port']}" for c in cfg_ins]
    sim = dict(d.data.get("simulation") or {})
    for k in ("log_interval", "format"):
        sim.pop(k, None)
    sub = {"description": f"exported from {d.file} by fmuloop export: outputs "
                          f"{', '.join(outputs)}; inputs {', '.join(inputs) or 'none'}",
           "simulation": sim, "blocks": sub_blocks, "connections": conns}
    spec = d.spec.simulation
    version = fmuloop_version()
    cfg = {"model": model, "diagram": "fmuloop_export.yaml", "source": str(d.file),
           "fmuloop_version": version, "description": sub["description"],
           "start_time": spec.start_time, "stop_time": spec.stop_time, "step": spec.step,
           "inputs": cfg_ins, "outputs": cfg_outs, "params": cfg_params}
    return _build(model, sub, cfg, files, out)


def fmuloop_version() -> str:
    from importlib import metadata
    try:
        return metadata.version("fmuloop")
    except metadata.PackageNotFoundError:
        return "unknown"


def _build(model: str, sub: dict, cfg: dict, files: dict, out: Path) -> Path:
    try:
        import pythonfmu  # noqa: F401
    except ImportError:
        raise ExportError("fmuloop export builds with PythonFMU: pip install pythonfmu") from None
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="fmuloop_export_") as tmp:
        stage = Path(tmp) / "stage"
        stage.mkdir()
        (stage / "fmuloop_export.yaml").write_text(yaml.safe_dump(sub, sort_keys=False))
        (stage / "fmuloop_export.json").write_text(json.dumps(cfg, indent=1))
        for name, src in files.items():
            shutil.copy2(src, stage / name)
        cls = "".join(p.capitalize() for p in model.split("_") if p) or "Diagram"
        script = stage / f"{model}.py"
        script.write_text(SLAVE_SCRIPT.format(doc=cfg["description"].replace('"', "'"),
                                              cls=cls if cls.isidentifier() else "Diagram",
                                              source=cfg["source"]))
        project = [str(stage / n) for n in ("fmuloop_export.yaml", "fmuloop_export.json",
                                             *files)]
        target = out.resolve()
        tmp_fmu = Path(tmp) / f"{model}.fmu"
        cmd = [sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(tmp_fmu),
               *project]
        env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=tmp)
        if proc.returncode != 0 or not tmp_fmu.is_file():
            raise ExportError(f"pythonfmu build failed (exit {proc.returncode}): "
                              + " ".join((proc.stderr or proc.stdout).split())[-2000:])
        from fmuloop.runner.results.atomic import write_bytes_atomic
        write_bytes_atomic(target, _with_initial_unknowns(tmp_fmu))
    return out


def _with_initial_unknowns(fmu: Path) -> bytes:
    """The FMU's bytes with ModelStructure/InitialUnknowns listing the outputs (calculated in
    initialization mode), which PythonFMU leaves out and FMI 2.0 requires."""
    import io
    import zipfile
    from xml.etree import ElementTree as ET

    buf = io.BytesIO()
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml":
                root = ET.fromstring(data)
                ms = root.find("ModelStructure")
                outs = ms.find("Outputs")
                if outs is not None and ms.find("InitialUnknowns") is None:
                    init = ET.Element("InitialUnknowns")
                    for u in outs.findall("Unknown"):
                        ET.SubElement(init, "Unknown", index=u.get("index"))
                    ms.insert(list(ms).index(outs) + 1, init)
                ET.indent(root, "  ")
                data = (b'<?xml version="1.0" encoding="UTF-8"?>\n'
                        + ET.tostring(root, encoding="utf-8"))
            dst.writestr(item, data)
    return buf.getvalue()


__all__ = ["export_fmu", "select_part", "ExportError", "fmuloop_version"]
