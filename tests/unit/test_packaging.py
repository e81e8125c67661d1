"""The wheel holds every package of the four code folders under ``fmuloop`` (setup.py finds
them; none is listed by hand) and nothing generic such as ``blocks`` at the top level: built
from a copy of the project, as pip builds it."""
from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
FOLDERS = {"core": "fmuloop", "blocks": "fmuloop/blocks", "fmus": "fmuloop/fmus",
           "runner": "fmuloop/runner"}


def test_the_wheel_holds_every_subpackage_and_nothing_at_top_level(tmp_path):
    src = tmp_path / "src"
    skip = shutil.ignore_patterns("__pycache__", "*.pyc")
    src.mkdir()
    for name in ("pyproject.toml", "setup.py", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    for folder in FOLDERS:
        shutil.copytree(ROOT / folder, src / folder, ignore=skip)
    (src / "runner" / "engine" / "newpkg").mkdir()            # a subpackage nobody listed
    (src / "runner" / "engine" / "newpkg" / "__init__.py").write_text('"""New."""\n')
    out = tmp_path / "dist"
    # pip builds it as `pip install .` does: in an isolated environment with the build-system
    # requirements of pyproject.toml (the venv's own setuptools may be older, without wheel)
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                           str(out), str(src)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-3000:]
    wheel, = out.glob("fmuloop-*.whl")
    with zipfile.ZipFile(wheel) as whl:
        names = whl.namelist()
    top = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert top == {"fmuloop"}, top
    expected = {f"{FOLDERS[f.parts[0]]}/{f.relative_to(f.parts[0]).as_posix()}"
                for f in (p.relative_to(src) for folder in FOLDERS
                          for p in (src / folder).rglob("__init__.py"))}
    assert expected <= set(names), sorted(expected - set(names))
    assert "fmuloop/runner/engine/newpkg/__init__.py" in names
    assert "fmuloop/runner/app/export/slave.py" in names
    assert "fmuloop/fmus/src/common/fmu_core.c" in names        # the FMU sources (package data)
