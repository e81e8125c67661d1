"""FMU archives and model descriptions read within limits (issue 25, item 4), with archives
built in the test: zip bombs (a member expanding a thousand times, too many members, too much
in all, a method without a bound), members that would land outside the extraction folder, and
hostile XML (billion laughs, XXE, deep nesting, 800 000 variables, a malformed or oversized
document). Each is refused by the real command line with one line, fast and in bounded memory
(a fresh process under an address-space limit), and nothing outside the output folder
changes. What running does not need (sources/, documentation/) is not even extracted."""
from __future__ import annotations

import zipfile
from pathlib import Path

import pytest

from ..cli.bounded import (PEAK_MB, SECONDS, probe, refused, sentinel_tree,
                           tree_digest)
from .diagrams import robot_fmu_diagram

MB = 1_000_000

MD_HEAD = ('<?xml version="1.0" encoding="UTF-8"?>\n'
           '<fmiModelDescription fmiVersion="2.0" modelName="m" guid="{1}">\n'
           '  <CoSimulation modelIdentifier="m"/>\n')
MD_TAIL = '  <ModelStructure/>\n</fmiModelDescription>\n'


def md(variables: str = "") -> str:
    return MD_HEAD + "  <ModelVariables>\n" + variables + "  </ModelVariables>\n" + MD_TAIL


def zip_with(path: Path, members: dict, method=zipfile.ZIP_DEFLATED) -> Path:
    """An archive of ``members`` (name -> bytes, text, or a callable writing into the member
    stream)."""
    with zipfile.ZipFile(path, "w", method) as z:
        for name, data in members.items():
            if callable(data):
                with z.open(name, "w") as f:
                    data(f)
            else:
                z.writestr(name, data)
    return path


def zeros(n: int):
    """A writer of ``n`` zero bytes, a MB at a time."""
    def write(f):
        for k in range(0, n, MB):
            f.write(bytes(min(MB, n - k)))
    return write


def with_extra(src: Path, dst: Path, extra: dict, method=zipfile.ZIP_DEFLATED) -> Path:
    """The FMU ``src`` with more members."""
    with zipfile.ZipFile(src) as zi, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zo:
        for item in zi.infolist():
            zo.writestr(item, zi.read(item.filename))
        for name, data in extra.items():
            info = data if isinstance(data, zipfile.ZipInfo) else None
            if info is not None:
                zo.writestr(info, b"target")
            elif callable(data):
                member = zipfile.ZipInfo(name)
                member.compress_type = zipfile.ZIP_DEFLATED
                with zo.open(member, "w") as f:
                    data(f)
            else:
                zo.writestr(zipfile.ZipInfo(name), data, compress_type=method)
    return dst


@pytest.fixture
def place(tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    sentinel = sentinel_tree(tmp_path / "sentinel")
    before = tree_digest(sentinel)
    yield work
    assert tree_digest(sentinel) == before




# ------------------------------------------------------------------ the model description
LAUGHS = ('<?xml version="1.0"?>\n<!DOCTYPE lolz [<!ENTITY lol "lol">'
          + "".join(f'<!ENTITY lol{k} "{f"&lol{k - 1};" * 10 if k > 1 else "&lol;" * 10}">'
                    for k in range(1, 10))
          + ']>\n<fmiModelDescription fmiVersion="2.0" modelName="&lol9;" guid="{1}"/>\n')
XXE = ('<?xml version="1.0"?>\n<!DOCTYPE x [<!ENTITY e SYSTEM "file:///etc/passwd">]>\n'
       '<fmiModelDescription fmiVersion="2.0" modelName="&e;" guid="{1}"/>\n')


@pytest.mark.parametrize("xml, needles", [
    (LAUGHS, ["modelDescription.xml:2: has a document type declaration (<!DOCTYPE>)"]),
    (XXE, ["modelDescription.xml:2: has a document type declaration"]),
    (MD_HEAD + "<a>" * 5000 + "</a>" * 5000 + MD_TAIL,
     ["nests elements more than 100 deep (--limit xml_depth=N raises it)"]),
    (MD_HEAD + "<ModelVariables><ScalarVariable name='x'>" + MD_TAIL,
     ["modelDescription.xml:", "is not well-formed XML: mismatched tag"]),
], ids=["billion-laughs", "xxe", "deep", "malformed"])
def test_hostile_model_descriptions(place, xml, needles):
    fmu = zip_with(place / "x.fmu", {"modelDescription.xml": xml})
    refused(probe("fmu", "info", fmu, cwd=place), "FMU 'x': x.fmu: modelDescription.xml",
            *needles)


def test_800000_variables_are_refused_while_they_stream(place):
    """The issue's 4.5 MB FMU with 800 000 variables took 1.9 GB and 25 s: counted as they
    stream, refused at the 200 001st."""
    def write(f):
        f.write(MD_HEAD.encode() + b"  <ModelVariables>\n")
        for k in range(0, 800_000, 1000):
            f.write("".join(f'<ScalarVariable name="v{i}" valueReference="{i}"><Real/>'
                            f'</ScalarVariable>\n' for i in range(k, k + 1000)).encode())
        f.write(b"  </ModelVariables>\n" + MD_TAIL.encode())
    fmu = zip_with(place / "big.fmu", {"modelDescription.xml": write})
    assert fmu.stat().st_size < 6 * MB
    refused(probe("fmu", "info", fmu, cwd=place),
            "declares more than 200000 model variables (--limit variables=N raises it)")


def test_an_oversized_model_description_is_refused_unread(place):
    fmu = zip_with(place / "x.fmu", {"modelDescription.xml": lambda f: (
        f.write(MD_HEAD.encode() + b"<!--"), zeros(80 * MB)(f),
        f.write(b"-->" + MD_TAIL.encode()))})
    refused(probe("fmu", "info", fmu, cwd=place),
            "member 'modelDescription.xml' expands to 80 MB, more than the limit of 64 MB "
            "(--limit xml_mb=N raises it)")


def test_archive_structure_limits(place):
    many = zip_with(place / "many.fmu", {"modelDescription.xml": md(),
                                         **{f"resources/{i}": b"x" for i in range(150)}})
    refused(probe("fmu", "info", many, "--limit", "members=100", cwd=place),
            "many.fmu: the archive has 151 members, more than the limit of 100 "
            "(--limit members=N raises it)")
    text = place / "text.fmu"
    text.write_text("hello")
    refused(probe("fmu", "info", text, cwd=place), "text.fmu: is not an FMU file (not a zip "
                                                   "archive)")
    twice = zip_with(place / "twice.fmu", {"modelDescription.xml": md()})
    with zipfile.ZipFile(twice, "a") as z, pytest.warns(UserWarning, match="Duplicate"):
        z.writestr("modelDescription.xml", md())
    refused(probe("fmu", "info", twice, cwd=place), "holds 'modelDescription.xml' twice")
    bz = zip_with(place / "bz.fmu", {"modelDescription.xml": md()}, method=zipfile.ZIP_BZIP2)
    refused(probe("fmu", "info", bz, cwd=place), "uses compression method 12; expected "
                                                 "stored or deflated")


# ------------------------------------------------------------------ extraction for a run
def robot(built_fmus, place, fmu: Path, kind: str = "me") -> Path:
    d = place / "d.yaml"
    d.write_text(robot_fmu_diagram(fmu, kind, stop=0.01,
                                   metrics="  x_final: {kind: final, signal: plant.x}"))
    return d


def test_a_zip_bomb_resource_is_refused_but_unneeded_members_are_not_read(built_fmus, place):
    src = built_fmus["two_link_robot"]
    bomb = with_extra(src, place / "bomb.fmu", {"resources/zeros.bin": zeros(60 * MB)})
    assert bomb.stat().st_size < 2 * MB
    refused(probe("validate", robot(built_fmus, place, bomb), cwd=place),
            "cannot extract", "member 'resources/zeros.bin' expands 1", "more than the limit "
            "of 200 times (a zip bomb?) (--limit ratio=N raises it)")
    # the same in sources/ and documentation/: not needed to run it, never extracted
    quiet = with_extra(src, place / "quiet.fmu", {"sources/zeros.bin": zeros(60 * MB),
                                                 "documentation/z.bin": zeros(60 * MB)})
    p = probe("validate", robot(built_fmus, place, quiet), cwd=place)
    assert p.rc == 0 and p.seconds < SECONDS and p.peak_mb < PEAK_MB, p.stderr


def test_member_and_total_sizes(built_fmus, place):
    src = built_fmus["two_link_robot"]
    two = with_extra(src, place / "two.fmu", {"resources/a.bin": zeros(30 * MB),
                                             "resources/b.bin": zeros(30 * MB)})
    d = robot(built_fmus, place, two)
    refused(probe("validate", d, "--limit", "ratio=1e6", "--limit", "member_mb=20", cwd=place),
            "two.fmu: cannot extract: member 'resources/a.bin' expands to 30 MB, more than the "
            "limit of 20 MB (--limit member_mb=N raises it)")
    refused(probe("validate", d, "--limit", "ratio=1e6", "--limit", "total_mb=50", cwd=place),
            "member 'resources/b.bin' would take what is read from the archive past the limit "
            "of 50 MB (--limit total_mb=N raises it)")
    p = probe("validate", d, "--limit", "ratio=1e6", cwd=place)
    assert p.rc == 0, p.stderr


@pytest.mark.parametrize("name, problem", [
    ("resources/../../escaped.txt", "has an empty, '.' or '..' component"),
    ("resources/a/../../../../escaped.txt", "has an empty, '.' or '..' component"),
    ("resources/a\x01b", "holds a control character"),
])
def test_members_never_land_outside_the_extraction_folder(built_fmus, place, name, problem):
    bad = with_extra(built_fmus["two_link_robot"], place / "bad.fmu", {name: b"evil"})
    refused(probe("validate", robot(built_fmus, place, bad), cwd=place),
            "cannot extract: member", problem)
    assert not (place.parent / "escaped.txt").exists()


def test_members_a_run_does_not_need_are_never_extracted(built_fmus, place):
    """An absolute or backslashed member outside binaries/ and resources/ is not extracted at
    all (nor written anywhere)."""
    odd = with_extra(built_fmus["two_link_robot"], place / "odd.fmu",
                     {"documentation\\..\\..\\escaped.txt": b"evil"})
    with zipfile.ZipFile(odd, "a") as z:
        info = zipfile.ZipInfo("x")
        info.filename = str(place.parent / "absolute.txt")    # zipfile strips a leading /
        z.writestr(info, b"evil")
    p = probe("validate", robot(built_fmus, place, odd), cwd=place)
    assert p.rc == 0 and p.seconds < SECONDS, p.stderr
    assert not (place.parent / "absolute.txt").exists()
    assert not (place.parent / "escaped.txt").exists()


def test_a_link_entry_is_refused(built_fmus, place):
    info = zipfile.ZipInfo("resources/link")
    info.external_attr = (0o120777 << 16)
    bad = with_extra(built_fmus["two_link_robot"], place / "link.fmu", {"resources/link": info})
    refused(probe("validate", robot(built_fmus, place, bad), cwd=place),
            "member 'resources/link' is a symbolic link entry")


def test_an_ssp_document_is_held_to_the_xml_limit(place):
    """ssp import reads its documents under the shared ``xml_mb`` limit (one cap, raised by
    ``--limit``), whole or streamed, from an archive or a folder."""
    ssd = ('<?xml version="1.0" encoding="UTF-8"?>\n<!--' + "x" * 20_000 + '-->\n'
           '<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/'
           'SystemStructureDescription" version="1.0" name="s"/>\n')
    ssp = zip_with(place / "big.ssp", {"SystemStructure.ssd": ssd})
    refused(probe("ssp", "import", ssp, "-o", place / "imp" / "d.yaml", "--limit",
                  "xml_mb=0.01", cwd=place),
            "big.ssp: SystemStructure.ssd: the system structure description has 20",
            "more than the cap of 10000 bytes (--limit xml_mb=N raises it)")
    folder = place / "unpacked"
    folder.mkdir()
    (folder / "SystemStructure.ssd").write_text(ssd)
    refused(probe("ssp", "import", folder, "-o", place / "imp2" / "d.yaml", "--limit",
                  "xml_mb=0.01", cwd=place),
            "more than the cap of 10000 bytes (--limit xml_mb=N raises it)")
    p = probe("ssp", "import", ssp, "-o", place / "imp3" / "d.yaml", cwd=place)
    assert "cap of" not in p.stderr and "Traceback" not in p.stderr, p.stderr
