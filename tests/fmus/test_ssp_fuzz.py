"""Mutated SSP and OSP files (elements removed or doubled, attributes removed or set to odd
values, seeded) imported as a user would: every one either imports (and the diagram then
loads) or is refused with one ``fmuloop: error:`` line and nothing written; none raises."""
from __future__ import annotations

import random
import zipfile

import pytest
from lxml import etree

from fmuloop.runner.app.cli import main

ODD = ["", " ", "x", "NaN", "-INF", "-1", "0", "1e400", "2.5", "../x", "a.b", "/abs", "::",
       "true", "sub", "src", "é\u2028", "resources/lag.fmu", "yout", "k1"]


def mutate(xml: bytes, rng: random.Random) -> bytes:
    root = etree.fromstring(xml)
    nodes = [e for e in root.iter() if isinstance(e.tag, str)]
    for _ in range(rng.randint(1, 3)):
        el = rng.choice(nodes)
        what = rng.randrange(4)
        if what == 0 and el.getparent() is not None:
            el.getparent().remove(el)
            nodes = [e for e in root.iter() if isinstance(e.tag, str)]
        elif what == 1 and el.getparent() is not None:
            el.addnext(etree.fromstring(etree.tostring(el)))
            nodes = [e for e in root.iter() if isinstance(e.tag, str)]
        elif what == 2 and el.attrib:
            del el.attrib[rng.choice(sorted(el.attrib))]
        elif el.attrib:
            el.set(rng.choice(sorted(el.attrib)), rng.choice(ODD))
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8")


def check(source, tmp_path, capsys, i):
    out = tmp_path / f"o{i}"
    rc = main(["ssp", "import", str(source), "-o", str(out / "d.yaml")])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    if rc == 0:
        assert main(["validate", str(out / "d.yaml")]) == 0, capsys.readouterr().err
        capsys.readouterr()
    else:
        assert rc == 1 and err.startswith("fmuloop: error: ") and err.count("\n") == 1, err
        assert not out.exists()


@pytest.mark.parametrize("seed", range(4))
def test_mutated_ssds_import_or_are_refused_in_one_line(ssp_fmus, ssp_kit, tmp_path, capsys,
                                                        seed):
    rng = random.Random(seed)
    text, names, files = ssp_kit.case_nested()
    for i in range(12):
        ssd = mutate(text.encode(), rng)
        ssp = tmp_path / f"m{i}.ssp"
        with zipfile.ZipFile(ssp, "w") as zf:
            zf.writestr("SystemStructure.ssd", ssd)
            for n, key in names.items():
                zf.write(ssp_fmus[key], f"resources/{n}.fmu")
            for n, t in files.items():
                zf.writestr(n, mutate(t.encode(), rng) if rng.random() < 0.5 else t)
        check(ssp, tmp_path, capsys, i)


@pytest.mark.parametrize("seed", range(2))
def test_mutated_osp_structures_import_or_are_refused_in_one_line(ssp_fmus, ssp_kit, tmp_path,
                                                                  capsys, seed):
    rng = random.Random(100 + seed)
    folder = ssp_kit.osp_folder(tmp_path / "osp", ssp_fmus)
    good = {f: (folder / f).read_bytes() for f in ("OspSystemStructure.xml",
                                                   "lag_OspModelDescription.xml")}
    for i in range(12):
        for f, data in good.items():
            (folder / f).write_bytes(mutate(data, rng) if rng.random() < 0.7 else data)
        check(folder, tmp_path, capsys, i)
