"""XML documents (modelDescription.xml, an SSP's SSD) checked before anything parses them.

``check_xml`` streams the bytes through expat with handlers only (no tree) and refuses, in one
line naming the document and the line:

* any document type declaration (``<!DOCTYPE``): FMI and SSP documents have none, and without
  one no entity can be declared, so nothing can expand ("billion laughs") or point at a file
  or URL (XXE);
* more than ``xml_mb`` of text, elements nested deeper than ``xml_depth``;
* more than ``limit`` children of the element ``count_in`` (``ModelVariables``: the
  ``variables`` limit), counted as they stream, so an FMU of 800 000 variables is refused
  after reading the first ``limit + 1`` of them, in memory that does not grow;
* malformed XML (expat's message and line).

A document that passes can be handed to any parser (lxml in fmpy) without entity expansion,
network or file access, and with its size and depth bounded.
"""
from __future__ import annotations

from collections.abc import Iterable
from xml.parsers import expat

from fmuloop.errors import InputFileError
from fmuloop.limits import current, limit_hint

__all__ = ["check_xml", "XMLCounts"]


class XMLCounts:
    """What ``check_xml`` found: ``counted`` children of ``count_in``, ``elements``, the
    ``root`` element's name and attributes."""

    def __init__(self):
        self.counted = 0
        self.elements = 0
        self.root: str | None = None
        self.root_attrs: dict[str, str] = {}


class _Stop(Exception):
    """A refusal raised from inside an expat handler (its text and line)."""


def check_xml(chunks: Iterable[bytes], where: str, *, count_in: str | None = None,
              limit: int | None = None, what: str = "children", hint: str = "variables",
              sep: str = ":") -> tuple[bytes, XMLCounts]:
    """The document of ``chunks`` (bytes), checked (module docstring); ``where`` names it in
    messages, ``where{sep}{line}`` (``sep=" line "``: ``file line 3``). Returns its bytes and
    the counts."""
    lim = current()
    max_bytes, max_depth = lim.bytes("xml_mb"), lim.xml_depth
    limit = lim.variables if limit is None and count_in is not None else limit
    p = expat.ParserCreate()
    p.SetParamEntityParsing(expat.XML_PARAM_ENTITY_PARSING_NEVER)
    counts, stack = XMLCounts(), []

    def doctype(name, sysid, pubid, has_internal):
        raise _Stop("has a document type declaration (<!DOCTYPE>); an FMI or SSP document "
                    "has none (entities are not expanded)")

    def entity(*args):
        raise _Stop("declares an entity (<!ENTITY>); entities are not expanded")

    def start(name, attrs):
        counts.elements += 1
        if not stack:
            counts.root, counts.root_attrs = name, dict(attrs)
        if count_in is not None and stack and stack[-1] == count_in:
            counts.counted += 1
            if counts.counted > limit:
                raise _Stop(f"declares more than {limit} {what} ({limit_hint(hint)})")
        stack.append(name)
        if len(stack) > max_depth:
            raise _Stop(f"nests elements more than {max_depth} deep "
                        f"({limit_hint('xml_depth')})")

    def end(name):
        stack.pop()

    p.StartDoctypeDeclHandler = doctype
    p.EntityDeclHandler = entity
    p.StartElementHandler = start
    p.EndElementHandler = end
    data = bytearray()
    try:
        for chunk in chunks:
            data += chunk
            if len(data) > max_bytes:
                raise _Stop(f"is larger than the limit of {max_bytes / 1e6:.4g} MB for an XML "
                            f"document ({limit_hint('xml_mb')})")
            p.Parse(chunk, False)
        p.Parse(b"", True)
    except _Stop as err:
        raise InputFileError(f"{where}{sep}{p.CurrentLineNumber}", str(err)) from None
    except expat.ExpatError as err:
        raise InputFileError(f"{where}{sep}{err.lineno}", f"is not well-formed XML: "
                             f"{expat.ErrorString(err.code)} (column {err.offset})") from None
    return bytes(data), counts
