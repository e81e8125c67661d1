"""Why fmpy cannot read a model description: the references in it that point nowhere.

While it reads a modelDescription.xml, fmpy resolves the ``ModelStructure`` entries, the
``derivative`` attributes and (FMI 3) the ``Dimension`` value references; one that points at no
variable, or a variable without a value reference, makes it fail with a bare Python error
(``IndexError: list index out of range``, ``KeyError: 3``, ``int() argument must be ... not
'NoneType'``), with or without its validation. ``dangling_references`` finds those references in
the XML itself, so the refusal can say which element on which line refers to what: FMI 2.0
refers by the 1-based position of a ``ScalarVariable`` in ``ModelVariables`` (section 2.2.8),
FMI 3.0 by value reference, which must be unique (section 2.4.7).
"""
from __future__ import annotations

#: the attributes that hold references, per FMI version (FMI 2: indices, FMI 3: value refs)
_REFS = {"2.0": ("index", "dependencies", "derivative"),
         "3.0": ("valueReference", "dependencies", "derivative")}


def dangling_references(xml: bytes, limit: int = 5) -> list[str]:
    """At most ``limit`` sentences, one per reference that points at no variable (or variable
    without a value reference, or FMI 3 value reference used twice); ``[]`` if none is found
    or the XML is not readable (the caller then reports fmpy's own error)."""
    from lxml import etree
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False,
                             huge_tree=False, remove_comments=True)
    try:
        root = etree.fromstring(xml, parser)
    except (etree.LxmlError, ValueError):
        return []
    version = "3.0" if str(root.get("fmiVersion", "")).startswith("3") else "2.0"
    mv = root.find("ModelVariables")
    variables = [] if mv is None else [v for v in mv if isinstance(v.tag, str)]
    out = []
    for v in variables:
        if v.get("valueReference") is None:
            out.append(f"{_what(v)} has no valueReference")
    if version == "2.0":
        known = set(range(1, len(variables) + 1))
        what_known = f"there are {len(variables)} ScalarVariables"
    else:
        seen: dict[str, object] = {}
        for v in variables:
            vr = v.get("valueReference")
            if vr is not None and vr in seen:
                out.append(f"{_what(v)} has value reference {vr}, as {_what(seen[vr])} has")
            seen.setdefault(vr, v)
        known = set(seen) - {None}
        what_known = "no variable has that value reference"
    for el in root.iter():
        if not isinstance(el.tag, str) or el.tag == "fmiModelDescription":
            continue
        in_structure = el.getparent() is not None and _inside(el, "ModelStructure")
        for attr in _REFS[version]:
            if attr in ("index", "valueReference") and not in_structure:
                continue
            for ref in (el.get(attr) or "").split():
                key = _key(ref, version)
                if key not in known:
                    out.append(f"{_what(el)} {attr}=\"{el.get(attr)}\" refers to {ref}, but "
                               f"{what_known}")
        if version == "3.0" and el.tag == "Dimension" and el.get("valueReference") is not None:
            if el.get("valueReference") not in known:
                out.append(f"{_what(el)} valueReference=\"{el.get('valueReference')}\" refers "
                           f"to no variable")
    return out[:limit]


def _key(ref: str, version: str):
    if version == "3.0":
        return ref
    try:
        return int(ref)
    except ValueError:
        return None


def _inside(el, tag: str) -> bool:
    p = el.getparent()
    while p is not None:
        if p.tag == tag:
            return True
        p = p.getparent()
    return False


def _what(el) -> str:
    name = el.get("name")
    if name is None and el.getparent() is not None and el.tag in ("Real", "Integer", "Boolean",
                                                                    "String", "Enumeration"):
        name = el.getparent().get("name")    # FMI 2: the type element of a ScalarVariable
    label = f"<{el.tag}{f' {name!r}' if name else ''}>"
    return f"{label} (line {el.sourceline})"
