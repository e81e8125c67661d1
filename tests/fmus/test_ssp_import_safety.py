"""Imports that check before they write (issue 25, item 3): every component source resolved
inside the archive before anything is written, collisions refused (file names, block names
after sanitising, the diagram's own name), no overwriting without ``--overwrite`` and never
through a symbolic link, members copied under a size cap, sources that are not regular files
refused at once, and names that YAML or the header comment could read as structure written
quoted. Each refusal: exit 1, one line, and the output folder and a sentinel tree beside it
exactly as they were."""
from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import zipfile

import numpy as np
import pytest
import yaml

from fmuloop.runner.app.cli import main


def tree(folder) -> dict:
    """{relative path: sha256 (or the link target)} of everything under ``folder``."""
    out = {}
    for root, dirs, files in os.walk(folder):
        for n in dirs + files:
            p = os.path.join(root, n)
            rel = os.path.relpath(p, folder)
            if os.path.islink(p):
                out[rel] = "-> " + os.readlink(p)
            elif os.path.isfile(p):
                out[rel] = hashlib.sha256(open(p, "rb").read()).hexdigest()
            else:
                out[rel] = "dir"
    return out


@pytest.fixture
def victim(tmp_path):
    """A folder with files the import must never touch, and an output folder with a file."""
    v = tmp_path / "victim"
    v.mkdir()
    (v / ".bashrc").write_text("echo mine\n")
    (v / "notes.txt").write_text("keep\n")
    out = tmp_path / "out"
    out.mkdir()
    (out / ".bashrc").write_text("echo out\n")
    (out / "keep.txt").write_text("keep\n")
    return v, out


def refused(tmp_path, capsys, args, victim) -> str:
    v, out = victim
    before = tree(tmp_path)
    assert main(["ssp", "import", *map(str, args)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("fmuloop: error: ") and err.count("\n") == 1, err
    assert tree(tmp_path) == before
    return err[16:-1]


def lag_system(k, *sources, names=("a", "b")) -> str:
    comps = "".join(f'<ssd:Component name="{n}" source="{s}">'
                    '<ssd:Connectors><ssd:Connector name="x" kind="output"><ssc:Real/>'
                    "</ssd:Connector></ssd:Connectors></ssd:Component>"
                    for n, s in zip(names, sources))
    return k.ssd(k.system("root", comps, annotations=k.oms_step(0.1)))


def archive(path, ssd, members: dict) -> str:
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("SystemStructure.ssd", ssd)
        for name, data in members.items():
            zf.writestr(name, data)
    return path


@pytest.mark.parametrize("sources,members,expected", [
    (["resources/.bashrc"], {"resources/.bashrc": b"rm -rf ~\n"},
     "component 'a': its source 'resources/.bashrc' is not an .fmu file"),
    (["../lag.fmu"], {}, "component 'a' source: '../lag.fmu' leaves the archive (..)"),
    (["/etc/passwd.fmu"], {}, "component 'a' source: '/etc/passwd.fmu' is an absolute path"),
    (["file:///tmp/x.fmu"], {}, "component 'a' source: 'file:///tmp/x.fmu' is a URI with a "
     "scheme (only relative references are imported)"),
    (["resources/missing.fmu"], {}, "component 'a' source: 'resources/missing.fmu' is not a "
     "file in the archive"),
    (["x/lag.fmu", "y/lag.fmu"], {"x/lag.fmu": "LAG", "y/lag.fmu": "LAG"},
     "two FMUs of one file name: 'y/lag.fmu' (s.ssp: SystemStructure.ssd line 2) and "
     "'x/lag.fmu' (s.ssp: SystemStructure.ssd line 2) would both be lag.fmu"),
    (["resources/junk.fmu"], {"resources/junk.fmu": b"not a zip"},
     "component 'a' (source 'resources/junk.fmu'): FMU 'a': junk.fmu: is not an FMU file "
     "(not a zip archive)"),
])
def test_sources_are_resolved_inside_the_archive_before_anything_is_written(
        ssp_fmus, ssp_kit, tmp_path, capsys, victim, sources, members, expected):
    data = {n: (ssp_fmus["lag"].read_bytes() if m == "LAG" else m) for n, m in members.items()}
    ssp = archive(tmp_path / "s.ssp", lag_system(ssp_kit, *sources), data)
    msg = refused(tmp_path, capsys, [ssp, "-o", victim[1] / "d.yaml"], victim)
    assert msg.endswith(expected), msg


def test_names_that_collide_are_refused(ssp_fmus, ssp_kit, tmp_path, capsys, victim):
    lag = {"resources/lag.fmu": ssp_fmus["lag"].read_bytes()}
    ssp = archive(tmp_path / "s.ssp", lag_system(ssp_kit, "resources/lag.fmu", "resources/"
                                                 "lag.fmu", names=("robot a", "robot_a")), lag)
    assert refused(tmp_path, capsys, [ssp, "-o", victim[1] / "d.yaml"], victim) == (
        "block names collide after sanitising: component 'robot_a' (s.ssp: SystemStructure.ssd "
        "line 2) and 'robot a' (s.ssp: SystemStructure.ssd line 2) both become 'robot_a'")
    ssp = archive(tmp_path / "t.ssp", lag_system(ssp_kit, "resources/lag.fmu"), lag)
    assert refused(tmp_path, capsys, [ssp, "-o", victim[1] / "lag.fmu"], victim) == (   # an
        f"-o {victim[1] / 'lag.fmu'}: the diagram to write is a file ending in .yaml or .yml "
        "(its FMUs go next to it)")                                     # FMU's name, never
    with zipfile.ZipFile(tmp_path / "dup.ssp", "w") as zf:
        zf.writestr("SystemStructure.ssd", lag_system(ssp_kit, "resources/lag.fmu"))
        zf.writestr("resources/lag.fmu", lag["resources/lag.fmu"])
        with pytest.warns(UserWarning, match="Duplicate name"):
            zf.writestr("resources/lag.fmu", lag["resources/lag.fmu"])
    assert refused(tmp_path, capsys, [tmp_path / "dup.ssp", "-o", victim[1] / "d.yaml"],
                   victim).endswith("dup.ssp: the archive holds 'resources/lag.fmu' twice")


def test_no_overwriting_without_the_flag_and_never_through_a_link(ssp_fmus, ssp_kit, tmp_path,
                                                                  capsys, victim):
    v, out = victim
    lag = {"resources/lag.fmu": ssp_fmus["lag"].read_bytes()}
    ssp = archive(tmp_path / "s.ssp", lag_system(ssp_kit, "resources/lag.fmu"), lag)
    (out / "d.yaml").write_text("mine\n")
    assert refused(tmp_path, capsys, [ssp, "-o", out / "d.yaml"], victim) == (
        f"{out / 'd.yaml'} exists; the import does not overwrite files (--overwrite replaces "
        "them, or choose another -o)")
    assert main(["ssp", "import", str(ssp), "-o", str(out / "d.yaml"), "--overwrite"]) == 0
    capsys.readouterr()
    assert yaml.safe_load((out / "d.yaml").read_text())["blocks"]["a"]["path"] == "lag.fmu"
    assert sorted(p.name for p in out.iterdir()) == [".bashrc", "d.yaml", "keep.txt", "lag.fmu"]
    (out / "lag.fmu").unlink()
    (out / "lag.fmu").symlink_to(v / "notes.txt")
    for flag in ([], ["--overwrite"]):
        assert refused(tmp_path, capsys, [ssp, "-o", out / "d.yaml", *flag], victim) == (
            f"{out / 'lag.fmu'} is a symbolic link; the import writes no file through one "
            "(remove it, or choose another -o)")
    assert (v / "notes.txt").read_text() == "keep\n"


def test_a_member_over_the_cap_is_refused_and_a_failed_import_leaves_no_folder(
        ssp_fmus, ssp_kit, tmp_path, capsys, victim):
    lag = {"resources/lag.fmu": ssp_fmus["lag"].read_bytes()}
    ssp = archive(tmp_path / "s.ssp", lag_system(ssp_kit, "resources/lag.fmu"), lag)
    size = len(lag["resources/lag.fmu"])
    msg = refused(tmp_path, capsys, [ssp, "-o", tmp_path / "new" / "deep" / "d.yaml",
                                     "--max-mb", "0.001"], victim)
    assert msg == (f"s.ssp: resources/lag.fmu: the FMU has {size} bytes or more, more than "
                   "the cap of 1048 bytes (ssp import --max-mb raises it)")


@pytest.mark.parametrize("make,expected", [
    (lambda p: p, "no such file"),
    (lambda p: (os.mkfifo(p), p)[1], "is a named pipe (FIFO), expected an SSP or OSP file (a "
     "regular file)"),
    (lambda p: "/dev/zero", "is a character device, expected an SSP or OSP file (a regular "
     "file)"),
])
def test_sources_that_are_not_regular_files_are_refused_at_once(tmp_path, make, expected):
    """In a subprocess, so a hang or an unbounded read would show as a timeout."""
    src = make(tmp_path / "x.ssp")
    proc = subprocess.run([sys.executable, "-m", "fmuloop.runner", "ssp", "import", str(src),
                           "-o", str(tmp_path / "o" / "d.yaml")], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 1 and proc.stderr == f"fmuloop: error: {src}: {expected}\n"
    assert not (tmp_path / "o").exists()


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="reads VmHWM (Linux)")
def test_a_huge_member_stays_bounded_in_memory_and_time(tmp_path):
    """A 200 MB FMU member (deflated to 200 KB) against a 10 MB cap, in a subprocess."""
    ssp = tmp_path / "bomb.ssp"
    with zipfile.ZipFile(ssp, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", '<ssd:SystemStructureDescription xmlns:ssd="http://'
                    'ssp-standard.org/SSP1/SystemStructureDescription" version="1.0" '
                    'name="b"><ssd:System name="r"><ssd:Elements><ssd:Component name="a" '
                    'source="big.fmu"/></ssd:Elements></ssd:System>'
                    "</ssd:SystemStructureDescription>")
        with zf.open("big.fmu", "w") as f:
            for _ in range(200):
                f.write(bytes(1 << 20))
    # VmHWM, the peak resident size of this process's own memory (ru_maxrss would include the
    # memory of the process that forked it, pytest's)
    code = ("import sys; from fmuloop.runner.app.cli import main; "
            f"rc = main(['ssp', 'import', {str(ssp)!r}, '-o', {str(tmp_path / 'o' / 'd.yaml')!r},"
            " '--max-mb', '10']); "
            "print(next(l.split()[1] for l in open('/proc/self/status') if "
            "l.startswith('VmHWM'))); sys.exit(rc)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 1, proc.stderr
    assert proc.stderr == ("fmuloop: error: bomb.ssp: big.fmu: the FMU has 209715200 bytes or "
                           "more, more than the cap of 10485760 bytes (ssp import --max-mb "
                           "raises it)\n")
    assert int(proc.stdout) < 400_000          # kB: the interpreter and fmuloop, no member
    assert not (tmp_path / "o").exists()


def test_names_yaml_or_the_header_could_read_as_structure_are_quoted(ssp_fmus, ssp_kit,
                                                                      tmp_path, capsys):
    """Variables ``p_Crane.e[1]``, ``a: b``, ``it's "q"``, ``x y #c``, a component ``robot: 1``
    and a system name holding a line break and a YAML key: the diagram reads back as meant,
    every header line is a comment, and the run computes what odd_names.c says."""
    k = ssp_kit
    odd = k.ODD
    ports = k.connectors(("u[1]", "input"), *[(n, "output") for n in odd])
    ssd = k.ssd(k.system(
        "root",
        k.component("robot: 1", "odd_names", ports + k.inline(("gain.k", 3.0), ("u[1]", 2.0)))
        + k.component("b #2", "odd_names", ports),
        k.connection(f"robot: 1.{odd[0]}", "b #2.u[1]"), annotations=k.oms_step(0.5)),
        name="evil\nblocks: {x: 1}")
    ssp = k.zip_ssp(tmp_path / "n.ssp", ssd, {"odd_names": ssp_fmus["odd_names"]})
    diagram = tmp_path / "n.yaml"
    assert main(["ssp", "import", str(ssp), "-o", str(diagram)]) == 0
    capsys.readouterr()
    text = diagram.read_text()
    head = text[:text.index("description:")].splitlines()
    assert head and all(line.startswith("# ") for line in head)
    assert "'evil\\nblocks: {x: 1}'" in head[0]
    d = yaml.safe_load(text)
    assert set(d["blocks"]) == {"robot__1", "b__2"}
    assert d["blocks"]["robot__1"]["outputs"] == {"p_Crane_e_1_": "p_Crane.e[1]",
                                                  "a__b": "a: b", "it_s__q_": 'it\'s "q"',
                                                  "x_y__c": "x y #c"}
    assert d["blocks"]["robot__1"]["start"] == {"gain.k": 3.0, "u[1]": 2.0}
    assert d["connections"] == ["robot__1.p_Crane_e_1_ -> b__2.u_1_"]
    out = tmp_path / "run"
    assert main(["run", str(diagram), "--out", str(out), "--no-plots", "--set",
                 "simulation.format=npz"]) == 0
    with np.load(out / "signals.npz") as z:
        assert z["robot__1.p_Crane_e_1_"][-1, 0] == 6.0 and z["robot__1.a__b"][-1, 0] == 3.0
        assert z["robot__1.it_s__q_"][-1, 0] == -2.0 and z["b__2.p_Crane_e_1_"][-1, 0] == 6.0


def test_an_output_folder_that_is_a_file_is_one_line(ssp_fmus, ssp_kit, tmp_path, capsys,
                                                     victim):
    lag = {"resources/lag.fmu": ssp_fmus["lag"].read_bytes()}
    ssp = archive(tmp_path / "s.ssp", lag_system(ssp_kit, "resources/lag.fmu"), lag)
    afile = victim[1] / "keep.txt"
    assert refused(tmp_path, capsys, [ssp, "-o", afile / "sub" / "d.yaml"], victim) == (
        f"{afile / 'sub' / 'd.yaml'}: cannot write the diagram: {afile} is not a folder")


def test_an_fmu_that_crashes_while_checked_leaves_nothing(ssp_fmus, ssp_kit, tmp_path, capsys,
                                                          victim):
    """The compile check runs in a forked child: an FMU whose native code crashes when it is
    instantiated takes only that child with it."""
    k = ssp_kit
    ssd = k.ssd(k.system("root", k.component("c", "crash_init", k.connectors(("y", "output"))),
                         annotations=k.oms_step(0.1)))
    ssp = k.zip_ssp(tmp_path / "c.ssp", ssd, {"crash_init": ssp_fmus["crash_init"]})
    d = victim[1] / "new" / "d.yaml"
    assert refused(tmp_path, capsys, [ssp, "-o", d], victim) == (
        f"{d}: checking the diagram, an FMU's native code ended the process (signal 11) while "
        "its blocks were built and started (fmuloop run would refuse the diagram this import "
        "writes; nothing was written)")


@pytest.mark.parametrize("target", ["out/", "out/d.txt", "out"])
def test_the_diagram_is_a_yaml_file(ssp_fmus, ssp_kit, tmp_path, capsys, victim, target):
    lag = {"resources/lag.fmu": ssp_fmus["lag"].read_bytes()}
    ssp = archive(tmp_path / "s.ssp", lag_system(ssp_kit, "resources/lag.fmu"), lag)
    target = f"{tmp_path}/{target}"
    assert refused(tmp_path, capsys, [ssp, "-o", target], victim) == (
        f"-o {target}: the diagram to write is a file ending in .yaml or .yml (its FMUs go "
        "next to it)")


@pytest.mark.parametrize("value", ["inf", "nan", "0", "-1", "1e12"])
def test_a_bad_cap_is_one_line(tmp_path, capsys, value):
    assert main(["ssp", "import", str(tmp_path / "x.ssp"), "-o", str(tmp_path / "d.yaml"),
                 "--max-mb", value]) == 1
    assert capsys.readouterr().err == (f"fmuloop: error: --max-mb must be a positive number of "
                                       f"MB below 1e9, got {float(value)}\n")
