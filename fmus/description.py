"""What an FMU's model description says: pure functions over fmpy's ``ModelDescription``.

``read_description`` reads and checks the modelDescription.xml of an .fmu file (without
extracting or loading anything); the other functions answer questions about it (kinds offered,
binary platforms, state order, units, states, settable variables). Used by the adapter
(``FMUInstance``), the ``fmu`` block and ``fmuloop fmu info``.
"""
from __future__ import annotations

import io
import os
import zipfile
from pathlib import Path

import numpy as np

from fmuloop.archives import Archive
from fmuloop.errors import FMUError, InputFileError
from fmuloop.input_files import shown
from fmuloop.limits import current
from fmuloop.xml_check import check_xml

__all__ = ["read_description", "description_problems", "validation_warning", "kinds_offered",
           "binary_platforms", "state_order", "variable_unit", "state_names", "settable_before_init", "check_supported"]


def _builtin_hint(path: Path) -> str:
    """If ``path`` is where the bundled build writes a model (``build/fmus/<name>[_fmi3].fmu``),
    the command that builds it."""
    if path.suffix != ".fmu" or path.parent.name != "fmus" or path.parent.parent.name != "build":
        return ""
    try:
        from fmuloop.fmus.build import builtin_models
        models = set(builtin_models())
    except Exception:  # noqa: BLE001 - a broken build module must not hide the real error
        models = {"two_link_robot", "bouncing_ball", "faulty_robot"}
    stem = path.stem
    name = stem if stem.endswith("_pythonfmu") else stem.removesuffix("_fmi3")
    if name not in models and not name.endswith("_pythonfmu"):
        return ""
    root = path.parent.parent.parent.resolve()
    where = "" if Path.cwd().resolve() == root else f" (run it in {root}: it writes build/fmus/)"
    return f"; it is a bundled FMU: build it with `fmuloop fmu build {name}`{where}"


#: how to run an FMU that fails fmpy's checks anyway, for the refusal's message
OVERRIDE = ("set `validate: false` on the fmu block (`fmuloop fmu info --no-validate`, "
            "`fmuloop ssp import --no-validate`) to use it anyway")


def read_description(path: str | os.PathLike, name: str = "fmu", validate: bool = True):
    """Read and check an FMU's modelDescription.xml; returns fmpy's ``ModelDescription``.

    The archive and the XML are read within the limits (``fmuloop.archives``,
    ``fmuloop.xml_check``: a regular file under its cap, members checked, no DTD or entity,
    size, depth and the number of variables capped) before fmpy parses the checked text.
    Raises ``FMUError`` for a missing file (with the build command for a bundled FMU), a file
    that is not a zip/FMU, a corrupt or oversized model description or an FMI version other
    than 2.0/3.0.
    ``validate`` (default): a model description that breaks a rule fmpy checks (its XML schema
    and ``fmpy.validation``: variabilities, start values, units, ...) is refused with the
    problems and the override (``OVERRIDE``); ``validate=False`` reads it as fmpy's
    ``validate=False`` does (``description_problems`` lists what was let through)."""
    p = Path(path)
    docs = _check_archive(p, name)
    try:
        md = _read(docs, validate)
    except _validation_error() as err:
        if validate:
            raise FMUError(name, f"{p.name}: modelDescription.xml breaks {len(err.problems)} "
                                 f"rule(s) that fmpy checks: {_joined(err.problems)}; "
                                 f"{OVERRIDE}") from err
        raise FMUError(name, f"{p.name}: modelDescription.xml breaks {len(err.problems)} rule(s) "
                             f"that fmpy checks even with validate: false, so it cannot be "
                             f"read: {_joined(err.problems)}") from err
    except (IndexError, KeyError, TypeError, AttributeError, ValueError) as err:
        raise FMUError(name, _unreadable(p, err, validate)) from err
    except Exception as err:  # fmpy raises bare Exception / lxml errors
        raise FMUError(name, f"{p.name}: modelDescription.xml is invalid: "
                             f"{' '.join(str(err).split())[:2000]}") from err
    if md.fmiVersion not in ("2.0", "3.0"):
        raise FMUError(name, f"{p.name} is an FMI {md.fmiVersion} FMU; fmuloop supports "
                             "FMI 2.0 and 3.0")
    return md


def _unreadable(p: Path, err: Exception, validate: bool) -> str:
    """The refusal of a model description fmpy fails on with a bare Python error: the
    references that point nowhere (``md_references``), else the rules its validation finds."""
    from .md_references import dangling_references
    with zipfile.ZipFile(p) as zf:
        found = dangling_references(zf.read("modelDescription.xml"))
    if not found and not validate:
        found = description_problems(p)
    said = " ".join(f"{type(err).__name__}: {err}".split())
    return (f"{p.name}: fmpy cannot read its modelDescription.xml ({said})"
            + (f": {_joined(found)}" if found else ""))


def description_problems(path: str | os.PathLike, name: str = "fmu") -> list[str]:
    """What fmpy's validation finds in an FMU's model description (XML schema, then the rules
    of ``fmpy.validation``), one line each; ``[]`` if it passes. For the warning of a
    ``validate: false`` FMU."""
    p = Path(path)
    docs = _check_archive(p, name)
    try:
        _read(docs, True)
    except _validation_error() as err:
        problems = [" ".join(str(e).split()) for e in err.problems]
    except Exception:  # noqa: BLE001 - unreadable: read_description says why
        return []
    else:
        return []
    try:   # a schema failure stops fmpy before its rules: collect those too
        from fmpy.validation import validate_model_description
        more = validate_model_description(_read(docs, False))
    except Exception:  # noqa: BLE001
        more = []
    return problems + [" ".join(str(e).split()) for e in more if e not in problems]


def validation_warning(path, problems: list[str]) -> str:
    """The one-line warning for an FMU run with ``validate: false`` despite ``problems``."""
    return (f"{Path(path).name} breaks {len(problems)} rule(s) that fmpy checks, used anyway "
            f"(validate: false): {_joined(problems)}")


def _joined(problems) -> str:
    return "; ".join(" ".join(str(e).split()).rstrip(".") for e in problems)


def _validation_error():
    from fmpy.model_description import ValidationError
    return ValidationError


#: the documents of an FMU that fmpy's reader reads (FMI 3 keeps its build description apart)
DOCUMENTS = ("modelDescription.xml", "sources/buildDescription.xml")


def _read(docs: dict[str, bytes], validate: bool):
    """fmpy's ``ModelDescription`` of the checked documents ``docs`` (handed to fmpy as an
    in-memory zip holding them alone)."""
    from fmpy import read_model_description
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
        for name, data in docs.items():
            z.writestr(name, data)
    buf.seek(0)
    return read_model_description(buf, validate=validate)


def _check_archive(p: Path, name: str) -> dict[str, bytes]:
    """The checked text of the FMU ``p``'s top-level modelDescription.xml (an FMI 2 or 3
    one) and of its sources/buildDescription.xml if it has one (``fmuloop.archives``,
    ``fmuloop.xml_check``)."""
    docs = {}
    try:
        with Archive(p, "an FMU") as zf:
            if not zf.has("modelDescription.xml"):
                raise FMUError(name, f"{p.name} is not an FMU: the zip has no "
                                     "modelDescription.xml at its top level")
            for doc in DOCUMENTS:
                if zf.has(doc):
                    docs[doc], counts = check_xml(
                        zf.chunks(doc, current().bytes("xml_mb"), "xml_mb"), f"{p.name}: {doc}",
                        count_in="ModelVariables", what="model variables")
                    if doc == DOCUMENTS[0]:
                        root, version = counts.root, counts.root_attrs.get("fmiVersion", "")
    except InputFileError as err:
        if err.problem == "no such file":
            raise FMUError(name, f"file {shown(p)!r} does not exist{_builtin_hint(p)}") \
                from err
        where = err.where if err.file_level else \
            err.where.replace(shown(p), shown(p.name), 1)     # its content: by its name
        raise FMUError(name, f"{where}: {err.problem}") from err
    if root == "fmiModelDescription" and version and not (
            version.startswith("2.") or version.startswith("3.")):
        raise FMUError(name, f"{p.name} is an FMI {version} FMU; fmuloop supports FMI 2.0 "
                             "and 3.0")
    return docs


def check_supported(md, kind: str, path: Path, name: str) -> None:
    """Refuse, naming the feature, what fmuloop does not run: FMI 3 clocks (Clock variables
    and clocked variables), scheduled execution, and FMUs that offer nothing else.

    FMI 3 co-simulation is instantiated with ``eventModeUsed``, ``earlyReturnAllowed`` and
    intermediate updates off, which every co-simulation FMU must accept (FMI 3.0, 4.3.1); an
    FMU that returns early all the same fails at that ``doStep`` with a message saying so."""
    if md.fmiVersion != "3.0":
        return
    where = Path(path).name
    for v in md.modelVariables:
        if v.type == "Clock":
            raise FMUError(name, f"{where}: uses FMI 3 clocks (Clock variable {v.name!r}, line "
                                 f"{v.sourceline}), which fmuloop does not support")
        if v.clocks:
            raise FMUError(name, f"{where}: uses FMI 3 clocks (variable {v.name!r} is clocked, "
                                 f"line {v.sourceline}), which fmuloop does not support")
    if md.scheduledExecution is not None and not kinds_offered(md):
        raise FMUError(name, f"{where}: offers only FMI 3 scheduled execution, which fmuloop "
                             "does not support (it runs model exchange and co-simulation)")


def kinds_offered(md) -> list[str]:
    """The interfaces the FMU offers, model exchange first: a sublist of ``["me", "cs"]``."""
    return [k for k, iface in (("me", md.modelExchange), ("cs", md.coSimulation)) if iface]


def binary_platforms(path: str | os.PathLike, model_identifier: str) -> list[str]:
    """Platform folders under ``binaries/`` that hold ``<modelIdentifier>.{so,dll,dylib}``."""
    out = []
    with Archive(path, "an FMU") as zf:
        for n in zf.names():
            parts = n.split("/")
            if (len(parts) == 3 and parts[0] == "binaries"
                    and parts[2].rsplit(".", 1)[0] == model_identifier
                    and parts[2].rsplit(".", 1)[-1] in ("so", "dll", "dylib")):
                out.append(parts[1])
    return sorted(set(out))


def state_order(md) -> dict[int, int]:
    """Value reference of each continuous state -> offset in the state vector (ModelStructure
    order of the derivatives; FMI 3 array states take prod(shape) slots, mapped by first)."""
    out, off = {}, 0
    for unk in md.derivatives:
        sv = unk.variable.derivative
        n = int(np.prod(sv.shape)) if getattr(sv, "shape", None) else 1
        if not hasattr(sv, "valueReference"):
            return {}
        out[sv.valueReference] = off if n == 1 else -1 - off   # negative: an array state
        off += n
    return out


def variable_unit(v) -> str:
    """The unit of a variable, else of its declared type, else ``""``."""
    if v.unit:
        return v.unit
    if v.declaredType is not None and v.declaredType.unit:
        return v.declaredType.unit
    return ""


def state_names(md) -> set[str]:
    """Names of the continuous states (variables some derivative points to)."""
    return {v.derivative.name for v in md.modelVariables if v.derivative is not None
            and hasattr(v.derivative, "name")}


def settable_before_init(v) -> bool:
    """A start value may be given: not constant, not calculated, not the independent time."""
    if v.variability == "constant" or v.causality in ("independent", "calculatedParameter"):
        return False
    return v.causality == "input" or v.initial in ("exact", "approx")
