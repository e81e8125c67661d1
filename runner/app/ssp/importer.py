"""``fmuloop ssp import SOURCE -o DIAGRAM.yaml``: an SSP system, or an OSP system structure, as
an ordinary diagram of ``fmu`` blocks (and the math blocks its connections need).

SOURCE is an .ssp archive, an .ssd file, a folder holding ``SystemStructure.ssd`` or
``OspSystemStructure.xml``, or an OSP system structure file with its FMUs where its sources
say. The import checks before it writes: it reads the whole system description and resolves
every component's source (inside the archive), refuses names that collide (two FMUs of one
file name, two components whose block names meet after sanitising; the diagram ends in
.yaml, an FMU in .fmu) and taken output names, then stages the FMUs (streamed, under a size cap) and the
diagram in a fresh folder, runs the compile step on it, and only then publishes them
(``publish.py``). The diagram is written by a YAML emitter (``writer.py``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from fmuloop.errors import FMUError
from fmuloop.fmus.description import description_problems, read_description

from . import from_ssd, osp
from .container import MAX_COPY_MB, Archive, Container, Folder, open_regular
from .flat import FMUComponent
from .publish import Staging
from .ssd import read_ssd
from .writer import diagram_text
from .xmlsafe import SSPError, parse_xml

_SSD = "SystemStructure.ssd"
_OSP = "OspSystemStructure.xml"


@dataclass
class ImportResult:
    diagram: Path
    fmus: list[Path] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def open_source(source: Path) -> tuple[Container, str, str]:
    """(container, "ssd" | "osp", the description's name in it) for SOURCE."""
    if source.is_dir():
        for name, kind in ((_SSD, "ssd"), (_OSP, "osp")):
            if (source / name).exists():
                return Folder(source), kind, name
        raise SSPError(f"{source}: the folder holds neither {_SSD} nor {_OSP}")
    with open_regular(source, "SSP or OSP file") as f:   # checked once opened: no race
        magic = f.read(4)
    if magic.startswith(b"PK"):
        arc = Archive(source)
        if _SSD not in arc.members:
            ssds = [n for n in arc.members if n.endswith(".ssd")]
            arc.close()
            raise SSPError(f"{source}: no {_SSD} at the top of the archive"
                           + (f" (it holds {', '.join(ssds[:5])})" if ssds else ""))
        return arc, "ssd", _SSD
    folder = Folder(source.parent)
    root = parse_xml(folder.read(source.name, "system description"), source.name).root
    if osp.is_osp(root):
        return folder, "osp", source.name
    return folder, "ssd", source.name


def _check_names(comps: list[FMUComponent]) -> None:
    """Refuse colliding block names and FMU file names before anything is written (an FMU
    cannot take the diagram's name: one ends in .fmu, the other in .yaml)."""
    blocks: dict[str, FMUComponent] = {}
    files: dict[str, FMUComponent] = {}
    for c in comps:
        if c.name in blocks:
            raise SSPError(f"block names collide after sanitising: component {c.label!r} "
                           f"({c.where}) and {blocks[c.name].label!r} ({blocks[c.name].where})"
                           f" both become {c.name!r}")
        blocks[c.name] = c
        if not c.file.lower().endswith(".fmu"):
            raise SSPError(f"{c.where}: component {c.label!r}: its source {c.source!r} is not "
                           "an .fmu file")
        other = files.get(c.file)
        if other is not None and other.source != c.source:
            raise SSPError(f"two FMUs of one file name: {c.source!r} ({c.where}) and "
                           f"{other.source!r} ({other.where}) would both be {c.file}")
        files[c.file] = c


def _stage(container: Container, c: FMUComponent, path: Path, cap: int,
            validate: bool) -> tuple[object, list[str]]:
    """Copy ``c``'s FMU to ``path``; its model description and, with ``validate=False``, the
    rules it breaks (``[]`` if none)."""
    container.copy(c.source, path, cap, "FMU")
    try:
        md = read_description(path, c.name, validate=validate)
        return md, [] if validate else description_problems(path, c.name)
    except FMUError as err:
        raise SSPError(f"{c.where}: component {c.label!r} (source {c.source!r}): {err}") \
            from None


def import_system(source: str | Path, diagram: str | Path, step: float | None = None,
                  stop_time: float | None = None, overwrite: bool = False,
                  max_mb: float = MAX_COPY_MB, validate: bool = True) -> ImportResult:
    """Import SOURCE into the diagram file ``diagram`` (its FMUs beside it); see the module
    docstring. ``validate=False`` imports FMUs whose modelDescription breaks a rule fmpy
    checks, their blocks with ``validate: false`` (a note lists the problems). Raises
    ``SSPError`` (or the compile step's error) and then writes nothing."""
    source, display = Path(source), str(diagram)
    if display.endswith(("/", "\\")) or Path(diagram).suffix.lower() not in (".yaml", ".yml"):
        raise SSPError(f"-o {display}: the diagram to write is a file ending in .yaml or .yml "
                       "(its FMUs go next to it)")
    diagram = Path(diagram)
    cap = int(max_mb * 1024 * 1024)
    container, kind, member = open_source(source)
    with container:
        if kind == "ssd":
            desc = read_ssd(container, member)
            comps = from_ssd.plan(desc)
        else:
            desc, comps = osp.plan(container, member)
        _check_names(comps)
        files = list(dict.fromkeys(c.file for c in comps))
        with Staging(diagram, overwrite) as st:
            st.check_targets(files + [diagram.name])
            staged: dict[str, tuple] = {}
            for c in comps:
                if c.file not in staged:
                    staged[c.file] = _stage(container, c, st.path(c.file), cap, validate)
                c.md, problems = staged[c.file]
                c.validate = not problems
            complete = from_ssd.complete if kind == "ssd" else osp.complete
            flat = complete(desc, container, comps, step, stop_time)
            flat.notes += [f"{f}: modelDescription.xml breaks {len(p)} rule(s) that fmpy "
                           "checks; its blocks get validate: false (--no-validate): "
                           + "; ".join(p) for f, (_, p) in staged.items() if p]
            st.path(diagram.name).write_text(diagram_text(flat), encoding="utf-8")
            st.check(display)
            st.publish(files + [diagram.name])
    return ImportResult(diagram, [diagram.parent / f for f in files], flat.notes)
