"""Every file fmuloop opens is a regular file under a cap (issue 25, item 4): a FIFO, a device,
a folder or an oversized file given as a diagram, an ``extends:`` target, a sweep or tune
file, LTI data or an FMU is one line naming it, fast, in bounded memory, with nothing outside
the output folder changed; grids and memory budgets are capped, a diagram cannot raise its own.
Each case runs the real command line in a fresh process under an address-space limit
(bounded.py)."""
from __future__ import annotations

import os

import numpy as np
import pytest

from .bounded import probe, refused, sentinel_tree, tree_digest

DIAGRAM = """\
simulation: {stop_time: 0.1, step: 1.0e-3}
blocks:
  c: {type: constant, params: {value: 1}}
  g: {type: gain, params: {k: 2}}
connections: [c.y -> g.u]
log: [g.y]
"""


@pytest.fixture
def place(tmp_path):
    """A working folder with a sentinel tree beside it: (folder, check) where ``check()``
    asserts the sentinel tree is unchanged."""
    work = tmp_path / "work"
    work.mkdir()
    sentinel = sentinel_tree(tmp_path / "sentinel")
    before = tree_digest(sentinel)

    def check():
        assert tree_digest(sentinel) == before
    return work, check




def special(work, kind: str):
    """A FIFO, a folder or /dev/zero to give where a file is expected."""
    if kind == "fifo":
        path = work / "pipe.yaml"
        os.mkfifo(path)
        return path, "is a named pipe (FIFO)"
    if kind == "folder":
        path = work / "folder.yaml"
        path.mkdir()
        return path, "is a folder"
    return "/dev/zero", "is a character device"


KINDS = ["fifo", "folder", "zero"]


@pytest.mark.parametrize("kind", KINDS)
def test_diagrams_and_fmus_must_be_regular_files(place, kind):
    work, check = place
    path, what = special(work, kind)
    refused(probe("validate", path, cwd=work), f"{path}: {what}, expected a diagram file")
    refused(probe("fmu", "info", path, cwd=work), what, "expected an FMU file")
    ssp = ["the folder holds neither SystemStructure.ssd"] if kind == "folder" else \
        [what, "expected an SSP or OSP file"]            # an unpacked SSP may be a folder
    refused(probe("ssp", "import", path, "-o", work / "imp" / "d.yaml", cwd=work), *ssp)
    assert not (work / "imp").exists()
    check()


def test_a_missing_ssp_is_not_found(place):
    work, check = place
    refused(probe("ssp", "import", work / "none.ssp", "-o", work / "imp" / "d.yaml", cwd=work),
            f"{work / 'none.ssp'}: no such file")
    check()


def test_every_other_file_must_be_regular_too(place):
    """A FIFO (which would block a reader forever) as an ``extends:`` target, a sweep or tune
    file, LTI data or an FMU ``path:``."""
    work, check = place
    fifo, what = special(work, "fifo")
    child = work / "child.yaml"
    child.write_text(f"extends: {fifo}\n")
    refused(probe("validate", child, cwd=work), f"{child}:1: extends:", what)
    good = work / "d.yaml"
    good.write_text(DIAGRAM)
    refused(probe("sweep", good, fifo, "--out", work / "sw", cwd=work),
            f"{fifo}: {what}, expected a sweep file")
    refused(probe("tune", good, fifo, "--out", work / "tu", cwd=work),
            f"{fifo}: {what}, expected a tune file")
    assert not (work / "sw").exists() and not (work / "tu").exists()
    data = work / "data.npz"
    os.rename(fifo, data)
    lti = work / "lti.yaml"
    lti.write_text(DIAGRAM.replace("g: {type: gain, params: {k: 2}}",
                                   f"g: {{type: lti, params: {{path: {data}}}}}"))
    refused(probe("validate", lti, cwd=work), "block 'g'", f"{data}: {what}",
            "expected an LTI data file")
    fmu = work / "fmu.yaml"
    fmu.write_text(DIAGRAM.replace("g: {type: gain, params: {k: 2}}",
                                   f"g: {{type: fmu, path: '{data}'}}"))
    refused(probe("validate", fmu, cwd=work), "FMU 'g'", what, "expected an FMU file")
    check()


def test_oversized_files_are_refused_before_they_are_read(place):
    work, check = place
    big = work / "big.npz"
    np.savez(big, A=np.zeros((300, 300)), B=np.zeros((300, 1)), C=np.zeros((1, 300)))
    d = work / "d.yaml"
    d.write_text(DIAGRAM.replace("g: {type: gain, params: {k: 2}}",
                                 "g: {type: lti, params: {path: big.npz}}"))
    line = refused(probe("validate", d, "--limit", "file_mb=0.1", cwd=work),
                   "big.npz", "larger than the limit of 0.1 MB for an LTI data file",
                   "--limit file_mb=N raises it")
    assert "block 'g'" in line
    assert probe("validate", d, cwd=work).rc == 0               # the default cap takes it
    huge = work / "huge.yaml"
    with open(huge, "wb") as f:                                  # sparse: 5 GB, nothing read
        f.truncate(5 * 10**9)
    refused(probe("validate", huge, cwd=work), f"{huge}: the file is larger than 4000000 "
                                              "bytes")
    check()


def test_a_6000_character_path_is_one_line(place):
    work, check = place
    long = "x" * 6000 + ".fmu"
    d = work / "d.yaml"
    d.write_text(DIAGRAM.replace("g: {type: gain, params: {k: 2}}",
                                 f"g: {{type: fmu, path: {long}}}"))
    line = refused(probe("validate", d, cwd=work), "FMU 'g'", "characters): the",
                   "the path is too long for the file system")
    assert len(line) < 400
    line = refused(probe("run", work / long, cwd=work), "the path is too long")
    assert len(line) < 400
    check()


def test_a_grid_of_a_million_runs_is_refused_at_once(place):
    work, check = place
    d, s = work / "d.yaml", work / "s.yaml"
    d.write_text(DIAGRAM)
    axis = "[" + ", ".join(str(i) for i in range(100)) + "]"
    s.write_text(f"grid:\n  blocks.g.params.k: {axis}\n  simulation.seed: {axis}\n"
                 f"  blocks.c.params.value: {axis}\n")
    refused(probe("sweep", d, s, "--out", work / "sw", cwd=work),
            f"{s}:1: the sweep has 1000000 runs (100 x 100 x 100 grid), more than the "
            "limit of 10000 (--limit variants=N raises it)")
    s.write_text(f"grid:\n  blocks.g.params.k: {axis}\n"
                 "variants: [{simulation.seed: 1}, {simulation.seed: 2}]\n")
    p = probe("sweep", d, s, "--out", work / "sw", "--limit", "variants=150", cwd=work)
    refused(p, "the sweep has 200 runs (100 grid x 2 variants), more than the limit of 150")
    assert not (work / "sw").exists()
    check()


def test_the_diagram_cannot_raise_its_own_memory_budget(place):
    """``simulation.max_memory_mb`` may lower the budget, never raise it above the command
    line's ``memory_mb`` ceiling: a hostile diagram asking for 10^6 MB gets the ceiling."""
    work, check = place
    d = work / "d.yaml"
    d.write_text(DIAGRAM.replace("simulation: {", "simulation: {max_memory_mb: 1.0e+6, ")
                 .replace("g: {type: gain, params: {k: 2}}",
                          "g: {type: gain, params: {k: 2, n: 40000000}}"))      # 320 MB
    line = refused(probe("validate", d, "--limit", "memory_mb=200", cwd=work),
                   "the memory ceiling of 200 MB (simulation.max_memory_mb = 1e+06 MB asks "
                   "for more; --limit memory_mb=N raises it)")
    assert line.startswith(f"fmuloop: error: {d}:")
    check()


def test_limits_are_checked_names_and_values(place):
    work, _ = place
    d = work / "d.yaml"
    d.write_text(DIAGRAM)
    p = probe("validate", d, "--limit", "bogus=3", cwd=work)
    assert p.rc == 1 and p.line.startswith("fmuloop: error: --limit 'bogus=3': expected "
                                           "NAME=VALUE with NAME one of file_mb, members")
    p = probe("validate", d, "--limit", "members=-1", cwd=work)
    assert p.rc == 1 and "expected a positive whole number, got '-1'" in p.line
    assert probe("validate", d, "--limit", "xml_mb=1", "--limit", "variables=5",
                 cwd=work).rc == 0
