"""Build the bundled FMUs from C source with the machine's C compiler.

Each model is a folder ``fmus/src/<name>/`` with a ``model.json`` (the variables: value
references follow the list order, starting at 1; 0 is the time) and its ``model.c`` (the
equations).  The FMI plumbing is shared (``fmus/src/common/``): ``fmu_core.c`` (states, fixed-step
RK4 co-simulation with event location) and one wrapper per FMI version.  From ``model.json`` this
module generates both the C header ``model_vars.h`` and ``modelDescription.xml``, so the two
always agree; it compiles against the FMI headers that fmpy ships and zips the ``.fmu``.

    build("two_link_robot")  ->  [build/fmus/two_link_robot.fmu, build/fmus/two_link_robot_fmi3.fmu]

Every FMU offers ModelExchange and CoSimulation.  FMI 2.0 goes to ``<name>.fmu``
(``binaries/linux64/<name>.so``), FMI 3.0 to ``<name>_fmi3.fmu``
(``binaries/x86_64-linux/<name>.so``).  The compiler is ``$CC`` or ``gcc``.
"""
from __future__ import annotations

import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from fmuloop.errors import FMUError
from fmuloop.output_folder import owned_temp

from .model_xml import _UNITS, _to_bytes, model_description_fmi2, model_description_fmi3

SRC = Path(__file__).parent / "src"
COMMON = SRC / "common"
PYTHONFMU_DIR = Path(__file__).parent / "pythonfmu"
PYTHONFMU_SCRIPT = PYTHONFMU_DIR / "two_link_robot.py"
#: PythonFMU models (scripts in fmus/pythonfmu/) -> the other scripts they import
PYTHONFMU_MODELS = {"two_link_robot": [], "crashing_robot": ["two_link_robot.py"]}
DEFAULT_OUT = Path("build") / "fmus"

_CAUSALITIES = {"parameter", "input", "output", "local"}
_VARIABILITIES = {"fixed", "tunable", "continuous", "constant"}


def builtin_models() -> list[str]:
    """Names of the bundled models (folders of fmus/src with a model.json)."""
    return sorted(p.parent.name for p in SRC.glob("*/model.json"))


def fmu_platform(fmi_version: str) -> tuple[str, str]:
    """(binaries folder, library suffix) of this machine for FMI 2.0 or 3.0."""
    system, machine = platform.system(), platform.machine().lower()
    arch = {"amd64": "x86_64", "x86_64": "x86_64", "arm64": "aarch64",
            "aarch64": "aarch64"}.get(machine)
    fmi2 = {("Linux", "x86_64"): "linux64", ("Darwin", "x86_64"): "darwin64",
            ("Windows", "x86_64"): "win64"}
    os3 = {"Linux": "linux", "Darwin": "darwin", "Windows": "windows"}.get(system)
    suffix = {"Linux": ".so", "Darwin": ".dylib", "Windows": ".dll"}.get(system)
    if system == "Windows":
        raise FMUError("build", f"building FMUs on Windows is not supported (platform "
                                f"{system}/{machine}); build on Linux or macOS")
    folder = fmi2.get((system, arch)) if fmi_version == "2.0" else (
        f"{arch}-{os3}" if arch and os3 else None)
    if folder is None or suffix is None:
        raise FMUError("build", f"no FMI {fmi_version} platform name for {system}/{machine}; "
                                "supported: Linux/macOS x86_64 (FMI 2.0 and 3.0), "
                                "aarch64 (FMI 3.0 only)")
    return folder, suffix


# ---------------------------------------------------------------- model.json
def _load_spec(model_dir: Path) -> dict:
    path = model_dir / "model.json"
    try:
        spec = json.loads(path.read_text())
    except FileNotFoundError:
        raise FMUError(model_dir.name, f"no model.json in {model_dir}; bundled models: "
                                       f"{', '.join(builtin_models())}") from None
    except json.JSONDecodeError as exc:
        raise FMUError(model_dir.name, f"{path}: invalid JSON: {exc}") from None
    names = set()
    for v in spec.get("variables", []):
        n = v.get("name")
        if not n or n in names or n == "time":
            raise FMUError(model_dir.name, f"{path}: variable name {n!r} missing or duplicated")
        names.add(n)
        if v.get("causality") not in _CAUSALITIES or v.get("variability") not in _VARIABILITIES:
            raise FMUError(model_dir.name, f"{path}: variable {n!r}: causality must be one of "
                                           f"{sorted(_CAUSALITIES)}, variability one of "
                                           f"{sorted(_VARIABILITIES)}")
    for v in spec["variables"]:
        for ref in v.get("depends", []) + ([v["derivative"]] if "derivative" in v else []):
            if ref not in names:
                raise FMUError(model_dir.name, f"{path}: variable {v['name']!r} refers to "
                                               f"unknown variable {ref!r}")
        if v.get("unit") not in (None, "1") and v["unit"] not in _UNITS:
            raise FMUError(model_dir.name, f"{path}: unknown unit {v['unit']!r} (known: "
                                           f"{', '.join(_UNITS)})")
    spec["name"] = model_dir.name
    for i, v in enumerate(spec["variables"]):
        v["vr"] = i + 1
        v["c"] = v["name"].replace("der(", "der_").replace(")", "")
    spec["states"] = [v["derivative"] for v in spec["variables"] if "derivative" in v]
    sources = [(model_dir / s).resolve() for s in spec.get("sources", ["model.c"])]
    digest = hashlib.sha256(path.read_bytes())
    for f in sources + sorted(COMMON.glob("*")):
        digest.update(f.read_bytes())
    spec["sources_abs"] = sources
    spec["token"] = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, "fmuloop:" + digest.hexdigest())) + "}"
    return spec


def _kind(v: dict) -> str:
    if "derivative" in v:
        return "KIND_DERIVATIVE"
    if v["causality"] == "input":
        return "KIND_INPUT"
    if v["causality"] == "parameter":
        return {"fixed": "KIND_FIXED", "tunable": "KIND_TUNABLE"}.get(v["variability"],
                                                                      "KIND_CONSTANT")
    return "KIND_CALCULATED"


def _header(spec: dict) -> str:
    V, vr = spec["variables"], {v["name"]: v["vr"] for v in spec["variables"]}
    nr, nx, nz = len(V) + 1, len(spec["states"]), len(spec.get("event_indicators", []))
    der = [v["vr"] for v in V if "derivative" in v]
    inputs = [v["vr"] for v in V if v["causality"] == "input"]
    starts = ["0.0"] + [repr(float(v.get("start", 0.0))) for v in V]
    lines = [
        "/* generated by fmuloop.fmus.build from model.json: do not edit */",
        "#ifndef FMULOOP_MODEL_VARS_H", "#define FMULOOP_MODEL_VARS_H",
        f'#define MODEL_NAME "{spec["name"]}"',
        f'#define INSTANTIATION_TOKEN "{spec["token"]}"',
        f"#define NR {nr}", f"#define NX {nx}", f"#define NZ {nz}", "#define vr_time 0",
        *[f"#define vr_{v['c']} {v['vr']}" for v in V],
        "enum { KIND_INDEPENDENT, KIND_CONSTANT, KIND_FIXED, KIND_TUNABLE, KIND_INPUT,",
        "       KIND_CALCULATED, KIND_DERIVATIVE };",
        f"static const double START_VALUES[NR] = {{{', '.join(starts)}}};",
        f"static const unsigned char VAR_KIND[NR] = {{KIND_INDEPENDENT, "
        f"{', '.join(_kind(v) for v in V)}}};",
        'static const char *const VAR_NAMES[NR] = {"time", '
        + ", ".join(f'"{v["name"]}"' for v in V) + "};",
        f"static const unsigned STATE_VRS[{max(nx, 1)}] = "
        f"{{{', '.join(str(vr[s]) for s in spec['states']) or '0'}}};",
        f"static const unsigned DER_VRS[{max(nx, 1)}] = {{{', '.join(map(str, der)) or '0'}}};",
        f"#define NU {len(inputs)}",
        f"static const unsigned INPUT_VRS[{max(len(inputs), 1)}] = "
        f"{{{', '.join(map(str, inputs)) or '0'}}};",
        "#endif", ""]
    return "\n".join(lines)


# ---------------------------------------------------------------- compile + zip
def _fmi_headers() -> Path:
    import fmpy
    inc = Path(fmpy.__file__).parent / "c-code"
    if not (inc / "fmi2Functions.h").is_file() or not (inc / "fmi3Functions.h").is_file():
        raise FMUError("build", f"the FMI headers are missing from fmpy's {inc}; reinstall fmpy")
    return inc


def _compiler() -> str:
    cc = os.environ.get("CC") or "gcc"
    path = shutil.which(cc)
    if path is None:
        raise FMUError("build", f"C compiler {cc!r} not found on PATH; install gcc (e.g. "
                                "`apt-get install gcc`) or set CC to a C compiler")
    return path


def _compile(spec: dict, version: str, work: Path) -> tuple[Path, str]:
    folder, suffix = fmu_platform(version)
    (work / "model_vars.h").write_text(_header(spec))
    lib = work / f"{spec['name']}{suffix}"
    wrapper = COMMON / ("fmi2_wrapper.c" if version == "2.0" else "fmi3_wrapper.c")
    defines = [f"-D{k}={v}" for k, v in spec.get("defines", {}).items()]
    cmd = [_compiler(), "-shared", "-fPIC", "-O2", "-std=c99", "-Wall", "-Wextra",
           "-ffp-contract=off", "-fvisibility=hidden", *defines,
           f"-I{work}", f"-I{COMMON}", f"-I{_fmi_headers()}",
           *map(str, spec["sources_abs"]), str(COMMON / "fmu_core.c"), str(wrapper),
           "-o", str(lib), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise FMUError(spec["name"], f"compilation for FMI {version} failed (exit "
                                     f"{proc.returncode}):\n$ {' '.join(cmd)}\n{proc.stderr}")
    return lib, f"binaries/{folder}/{spec['name']}{suffix}"


def _source_files(spec: dict, version: str, work: Path) -> dict[str, bytes | Path]:
    """sources/ of the FMU: everything needed to rebuild it, as one translation unit all.c
    (listed in <SourceFiles> for FMI 2.0, in sources/buildDescription.xml for FMI 3.0)."""
    wrapper = COMMON / ("fmi2_wrapper.c" if version == "2.0" else "fmi3_wrapper.c")
    units = [*spec["sources_abs"], COMMON / "fmu_core.c", wrapper]
    files: dict[str, bytes | Path] = {f"sources/{f.name}": f for f in units}
    files["sources/fmu_core.h"] = COMMON / "fmu_core.h"
    files["sources/model_vars.h"] = work / "model_vars.h"
    all_c = ["/* single translation unit of this FMU (generated by fmuloop.fmus.build) */",
             *[f"#define {k} {v}" for k, v in spec.get("defines", {}).items()],
             *[f'#include "{f.name}"' for f in units], ""]
    files["sources/all.c"] = "\n".join(all_c).encode()
    if version == "3.0":
        bd = ET.Element("fmiBuildDescription", fmiVersion="3.0")
        conf = ET.SubElement(bd, "BuildConfiguration", modelIdentifier=spec["name"])
        sfs = ET.SubElement(conf, "SourceFileSet", language="C99")
        ET.SubElement(sfs, "SourceFile", name="all.c")
        ET.SubElement(conf, "Library", name="m")
        files["sources/buildDescription.xml"] = _to_bytes(bd)
    return files


def _write_fmu(target: Path, files: dict[str, bytes | Path]) -> None:
    """Zip atomically: a failed build leaves no half-written .fmu."""
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, name = owned_temp(target)       # in the owned output folder's temporary folder
    os.close(fd)
    tmp = Path(name)
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            for arc, data in files.items():
                if isinstance(data, Path):
                    z.write(data, arc)
                else:
                    z.writestr(arc, data)
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)


def _versions(fmi_version: str, spec: dict) -> list[str]:
    wanted = {"all": None, "2": "2.0", "2.0": "2.0", "3": "3.0", "3.0": "3.0"}
    if str(fmi_version) not in wanted:
        raise FMUError(spec["name"], f"fmi_version must be 'all', '2.0' or '3.0', "
                                     f"got {fmi_version!r}")
    offered = spec.get("fmi_versions", ["2.0", "3.0"])
    v = wanted[str(fmi_version)]
    if v is not None and v not in offered:
        raise FMUError(spec["name"], f"model offers FMI {', '.join(offered)} only, not {v}")
    return offered if v is None else [v]


def build(name_or_dir: str, out: str | os.PathLike | None = None,
          fmi_version: str = "all") -> list[Path]:
    """Build a bundled model (by name) or a model folder (with model.json + model.c).

    Writes ``<out>/<name>.fmu`` (FMI 2.0) and/or ``<out>/<name>_fmi3.fmu`` (FMI 3.0); ``out``
    defaults to ``build/fmus`` under the current directory. An ``out`` ending in ``.fmu`` is
    the file to write, for one FMI version. Returns the written paths.
    """
    cand = Path(name_or_dir)
    model_dir = SRC / str(name_or_dir) if (SRC / str(name_or_dir) / "model.json").is_file() \
        else cand
    if not (model_dir / "model.json").is_file():
        raise FMUError(str(name_or_dir), f"unknown model: not a bundled model ("
                                         f"{', '.join(builtin_models())}) nor a folder with a "
                                         f"model.json")
    spec = _load_spec(model_dir)
    versions = _versions(fmi_version, spec)
    out_file = _out_file(out, spec["name"], len(versions))
    out_dir = Path(out) if out is not None else DEFAULT_OUT
    written = []
    for version in versions:
        with tempfile.TemporaryDirectory(prefix="fmuloop_build_") as tmp:
            lib, arc = _compile(spec, version, Path(tmp))
            xml = model_description_fmi2(spec) if version == "2.0" else \
                model_description_fmi3(spec)
            files: dict[str, bytes | Path] = {"modelDescription.xml": xml, arc: lib}
            files.update(_source_files(spec, version, Path(tmp)))
            suffix = "" if version == "2.0" else "_fmi3"
            target = out_file or out_dir / f"{spec['name']}{suffix}.fmu"
            _write_fmu(target, files)
        written.append(target)
    return written


def _out_file(out, name: str, n_versions: int) -> Path | None:
    """``out`` when it names an .fmu file (one FMU is built), else None (a folder)."""
    if out is None or Path(out).suffix.lower() != ".fmu" or Path(out).is_dir():
        return None
    if n_versions != 1:
        raise FMUError(name, f"-o {out} names one file, but {name} builds FMI 2.0 and 3.0; "
                             "add --fmi 2 or --fmi 3, or give -o a folder")
    return Path(out)


def build_all(out: str | os.PathLike | None = None) -> dict[str, Path]:
    """Build every bundled model (all its FMI versions) and the PythonFMU models.

    Returns {fmu stem: path}, e.g. {"two_link_robot": ..., "two_link_robot_fmi3": ...,
    "two_link_robot_pythonfmu": ...}.
    """
    paths = [p for name in builtin_models() for p in build(name, out)]
    paths += [build_pythonfmu(out, name) for name in PYTHONFMU_MODELS]
    return {p.stem: p for p in paths}


def build_pythonfmu(out: str | os.PathLike | None = None, name: str = "two_link_robot") -> Path:
    """Export fmus/pythonfmu/<name>.py with PythonFMU (FMI 2.0 CoSimulation).

    Runs ``python -m pythonfmu build -f <script> -d <out> <scripts it imports>`` in a
    subprocess (no byte-code is written next to the script) and returns
    ``<out>/<name>_pythonfmu.fmu``.
    """
    if name not in PYTHONFMU_MODELS:
        known = ", ".join(f"{m}_pythonfmu" for m in PYTHONFMU_MODELS)
        raise FMUError(f"{name}_pythonfmu", f"unknown PythonFMU model; known: {known}")
    target = _out_file(out, f"{name}_pythonfmu", 1)
    if target is None:
        target = (Path(out) if out is not None else DEFAULT_OUT) / f"{name}_pythonfmu.fmu"
    target.parent.mkdir(parents=True, exist_ok=True)
    try:
        import pythonfmu  # noqa: F401
    except ImportError:
        raise FMUError(target.stem, "pythonfmu is not installed; `pip install pythonfmu`") \
            from None
    cmd = [sys.executable, "-m", "pythonfmu", "build", "-f", str(PYTHONFMU_DIR / f"{name}.py"),
           "-d", str(target.absolute()), *(str(PYTHONFMU_DIR / f) for f in PYTHONFMU_MODELS[name])]
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    with tempfile.TemporaryDirectory(prefix="fmuloop_pythonfmu_") as tmp:
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=tmp)
    if proc.returncode != 0 or not target.is_file():
        raise FMUError(target.stem, f"pythonfmu build failed (exit {proc.returncode}):\n"
                                    f"$ {' '.join(cmd)}\n{proc.stdout}{proc.stderr}")
    return target
