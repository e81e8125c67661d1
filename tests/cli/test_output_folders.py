"""A command owns its output folder (issue 25, item 2): a second one is refused naming the
first, a dead owner's lock is taken over with a note, only what the manifest lists is
removed, the results of an earlier run are replaced (or refused with --existing refuse), no
symbolic link is followed out of it (sweep variant folders included), and every command
with -o gets one clean line for a path it cannot write. Nothing outside changes (a checksum
of a sentinel tree)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest

from fmuloop.output_folder import LOCK, MANIFEST, OutputFolder
from fmuloop.errors import OutputError

from .bounded import probe, sentinel_tree, tree_digest

DIAGRAM = """\
simulation: {stop_time: 0.05, step: 1.0e-3}
blocks:
  c: {type: constant, params: {value: 1}}
  g: {type: gain, params: {k: 2}}
connections: [c.y -> g.u]
log: [g.y]
metrics:
  y: {kind: final, signal: g.y}
"""
CMD = [sys.executable, "-m", "fmuloop.runner"]


@pytest.fixture
def place(tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    (work / "d.yaml").write_text(DIAGRAM)
    sentinel = sentinel_tree(tmp_path / "sentinel")
    before = tree_digest(sentinel)
    yield work, sentinel
    assert tree_digest(sentinel) == before


def test_a_second_command_into_a_busy_folder_is_refused_naming_the_first(place):
    work, _ = place
    long = work / "long.yaml"
    long.write_text(DIAGRAM.replace("stop_time: 0.05", "stop_time: 2000"))
    out = work / "out"
    first = subprocess.Popen(CMD + ["run", str(long), "--out", str(out), "--no-plots"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        while not (out / "signals.csv.part").exists():
            assert first.poll() is None, first.communicate()
            time.sleep(0.02)
        for cmd in (["run", work / "d.yaml", "--out", out],
                    ["sweep", work / "d.yaml", work / "s.yaml", "--out", out]):
            (work / "s.yaml").write_text("grid: {simulation.seed: [1, 2]}\n")
            p = probe(*cmd, cwd=work)
            assert p.rc == 1 and p.line.startswith(f"fmuloop: error: {out} is in use by "
                                                   "another fmuloop command: `")
            assert f"(pid {first.pid} on " in p.line and ", started 20" in p.line
            assert "wait for it to end or choose another output" in p.line
    finally:
        first.send_signal(15)
        first.communicate(timeout=120)
    assert first.returncode == 130
    assert json.loads((out / "run.json").read_text())["status"] == "interrupted"
    assert sorted(os.listdir(out)) == [MANIFEST, "diagram.resolved.yaml", "metrics.json",
                                       "run.json", "signals.csv"]


def test_a_dead_owners_lock_is_taken_over_and_its_temporary_files_removed(place):
    """What a killed run left (its lock, its temporary folder, its half-written signals,
    listed in its manifest) goes; a user's own look-alike files stay."""
    work, _ = place
    out = work / "out"
    long = work / "long.yaml"
    long.write_text(DIAGRAM.replace("stop_time: 0.05", "stop_time: 2000"))
    first = subprocess.Popen(CMD + ["run", str(long), "--out", str(out), "--no-plots"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    while not (out / "signals.csv.part").exists():
        assert first.poll() is None, first.communicate()
        time.sleep(0.02)
    first.kill()                                   # SIGKILL: nothing is cleaned up
    first.communicate()
    left = set(os.listdir(out))
    assert {LOCK, "signals.csv.part", MANIFEST} <= left
    assert any(n.startswith(".fmuloop-tmp-") for n in left)
    mine = sentinel_tree(out / "mine")             # a user's files inside the folder
    (out / ".notes.part").write_text("mine\n")
    (out / ".fmuloop-tmp-user").mkdir()
    before = tree_digest(mine)
    p = probe("run", work / "d.yaml", "--out", out, "--no-plots", cwd=work)
    assert p.rc == 0, p.stderr
    assert "fmuloop: note: " in p.stderr and "took over the lock of a fmuloop command that " \
        "ended without releasing it: `" in p.stderr and f"(pid {first.pid} on " in p.stderr
    assert sorted(os.listdir(out)) == sorted(
        [".fmuloop-manifest.json", ".fmuloop-tmp-user", ".notes.part", "diagram.resolved.yaml",
         "metrics.json", "mine", "run.json", "signals.csv"])
    assert tree_digest(mine) == before


def test_results_of_an_earlier_run_are_replaced_or_refused(place):
    work, _ = place
    out = work / "out"
    d = work / "d.yaml"
    d.write_text(DIAGRAM.replace("stop_time: 0.05", "stop_time: 0.05, format: npz"))
    assert probe("run", d, "--out", out, "--no-plots", cwd=work).rc == 0
    assert (out / "signals.npz").exists()
    d.write_text(DIAGRAM)                          # csv only now: the old npz is stale
    p = probe("run", d, "--out", out, "--no-plots", "--existing", "refuse", cwd=work)
    assert p.rc == 1 and p.line == (
        f"fmuloop: error: {out} holds the results of an earlier `fmuloop run` "
        "(diagram.resolved.yaml, metrics.json, run.json, signals.csv, signals.npz); choose "
        "another output folder, remove them, or use --existing replace")
    assert (out / "signals.npz").exists()
    assert probe("run", d, "--out", out, "--no-plots", cwd=work).rc == 0
    assert not (out / "signals.npz").exists()
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["kind"] == "run" and manifest["temp"] == []
    assert sorted(manifest["written"]) == ["diagram.resolved.yaml", "metrics.json", "run.json",
                                          "signals.csv"]
    # a folder of another kind of command is never replaced by this one
    (work / "s.yaml").write_text("grid: {simulation.seed: [1, 2]}\n")
    p = probe("sweep", d, work / "s.yaml", "--out", out, cwd=work)
    assert p.rc == 1 and p.line == (f"fmuloop: error: {out} holds the results of `fmuloop "
                                    "run`; `fmuloop sweep` does not replace them: choose "
                                    "another output folder")


def test_a_sweep_never_follows_a_link_planted_as_a_variant_folder(place):
    """The issue's ``sw/001 -> victim/``: refused before anything runs; the victim (the
    sentinel tree) is untouched."""
    work, sentinel = place
    sw = work / "sw"
    sw.mkdir()
    (sw / "001").symlink_to(sentinel)
    (work / "s.yaml").write_text("grid: {simulation.seed: [1, 2, 3]}\n")
    p = probe("sweep", work / "d.yaml", work / "s.yaml", "--out", sw, cwd=work)
    assert p.rc == 1 and p.line == (f"fmuloop: error: {sw / '001'}: is a symbolic link (to "
                                    f"{sentinel}); fmuloop writes only into folders it "
                                    "creates: remove it or choose another output folder")
    assert sorted(os.listdir(sw)) == ["001"]
    (sw / "001").unlink()
    (sw / "002").write_text("a file where a variant's folder goes")
    p = probe("sweep", work / "d.yaml", work / "s.yaml", "--out", sw, cwd=work)
    assert p.rc == 1 and f"{sw / '002'}: is a file;" in p.line


def test_a_sweep_replaces_its_stale_variants_and_keeps_the_ones_it_resumes(place):
    work, _ = place
    sw = work / "sw"
    (work / "s.yaml").write_text("grid: {simulation.seed: [1, 2, 3, 4]}\n")
    assert probe("sweep", work / "d.yaml", work / "s.yaml", "--out", sw, cwd=work).rc == 0
    assert sorted(os.listdir(sw)) == [MANIFEST, "000", "001", "002", "003", "summary.csv",
                                      "summary.json"]
    (work / "s.yaml").write_text("grid: {simulation.seed: [1, 2]}\n")
    p = probe("sweep", work / "d.yaml", work / "s.yaml", "--out", sw, cwd=work)
    assert p.rc == 0 and p.stderr.count("not run again") == 2, p.stderr
    assert sorted(os.listdir(sw)) == [MANIFEST, "000", "001", "summary.csv", "summary.json"]


@pytest.mark.parametrize("cmd", [
    ["run", "{d}", "--out", "{f}/out"],
    ["sweep", "{d}", "{s}", "--out", "{f}/out"],
    ["tune", "{d}", "{t}", "--out", "{f}/out"],
    ["graph", "{d}", "-o", "{f}/g.png"],
    ["schema", "-o", "{f}/s.json"],
    ["fmu", "build", "bouncing_ball", "-o", "{f}/fmus"],
    ["fmu", "build", "bouncing_ball", "--fmi", "2", "-o", "{f}/b.fmu"],
    ["linearize", "{d}", "--inputs", "g.u", "--outputs", "g.y", "-o", "{f}/l.npz"],
], ids=lambda c: " ".join(c[:2]))
def test_an_output_path_through_a_file_is_one_line(place, cmd):
    work, _ = place
    (work / "afile").write_text("a file, not a folder")
    (work / "s.yaml").write_text("grid: {simulation.seed: [1, 2]}\n")
    (work / "t.yaml").write_text("parameters: {k: {set: blocks.g.params.k, bounds: [1, 3]}}\n"
                                 "objective: {weighted_sum: {y: 1}}\n"
                                 "optimizer: {method: nelder_mead, budget: 3}\n")
    args = [a.format(d=work / "d.yaml", s=work / "s.yaml", t=work / "t.yaml", f=work / "afile")
            for a in cmd]
    p = probe(*args, cwd=work)
    assert p.rc == 1, p.stderr
    assert "a part of the path is a file, not a folder" in p.line and str(work / "afile") \
        in p.line
    assert (work / "afile").read_text() == "a file, not a folder"


def test_the_same_mechanism_in_python(tmp_path):
    """OutputFolder itself: nested owners refuse a link on the way down; two owners of one
    folder in one process are refused too (the lock is per open file)."""
    outer = tmp_path / "outer"
    with OutputFolder(outer, "sweep") as folder:
        (outer / "v").symlink_to(tmp_path)
        with pytest.raises(OutputError, match="is a symbolic link"):
            OutputFolder(outer / "v" / "deeper", "run").acquire()
        with pytest.raises(OutputError, match="is in use by another fmuloop command"):
            OutputFolder(outer, "sweep").acquire()
        assert folder.temp_dir.is_dir() and folder.temp_dir.is_absolute()
    assert not (outer / LOCK).exists() and not folder.temp_dir.exists()


def test_removing_stale_results_never_follows_a_link_out(tmp_path):
    """An earlier run's plot ``figs/x.png`` is stale; ``figs`` was replaced by a link to
    another folder holding an ``x.png``: that file stays."""
    out = tmp_path / "out"
    with OutputFolder(out, "run") as folder:
        (out / "figs").mkdir()
        (out / "figs" / "x.png").write_bytes(b"png")
        folder.wrote(out / "figs" / "x.png")
    (out / "figs" / "x.png").unlink()
    (out / "figs").rmdir()
    victim = sentinel_tree(tmp_path / "victim")
    (victim / "x.png").write_bytes(b"not yours")
    before = tree_digest(victim)
    (out / "figs").symlink_to(victim)
    with OutputFolder(out, "run"):
        pass
    assert tree_digest(victim) == before
