"""XML of SSP and OSP files read within limits, every problem one line naming the element.

``parse_xml`` parses a document with lxml's safe settings, after ``fmuloop.xml_check``
checked it: at most the ``xml_mb`` limit (``fmuloop.limits``, ``--limit xml_mb=N``), no DTD (a document type declaration, the door to
entity expansion ("billion laughs") and external entities (XXE), is refused before parsing),
nesting within ``xml_depth``; then no entity resolution, no network, libxml2's own limits. Its errors, and every later complaint
about an element (``Doc.error``), are an ``SSPError`` saying the file, the line and the element,
then what is wrong.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from fmuloop.errors import FmuloopError, InputFileError
from fmuloop.xml_check import check_xml

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
SSM = "http://ssp-standard.org/SSP1/SystemStructureParameterMapping"
SSB = "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary"
NS = {"ssd": SSD, "ssc": SSC, "ssv": SSV, "ssm": SSM, "ssb": SSB}



class SSPError(FmuloopError, ValueError):
    """An SSP or OSP file fmuloop cannot import (invalid, unsafe, or using what it does not
    support); the message names the file, the line and the element."""


def local(el) -> str:
    """The tag of ``el`` without its namespace (``Component`` for ``ssd:Component``)."""
    tag = el.tag
    return tag.rsplit("}", 1)[-1] if isinstance(tag, str) else ""


def describe(el) -> str:
    """``<Component name='robot'>`` for messages (the name attribute where there is one)."""
    name = el.get("name")
    return f"<{local(el)}" + (f" name={name!r}" if name is not None else "") + ">"


@dataclass
class Doc:
    """A parsed XML document and the file name its messages give."""

    root: object
    file: str

    def error(self, el, msg: str) -> SSPError:
        """``file line N <Element name='x'>: msg``."""
        if el is None:
            return SSPError(f"{self.file}: {msg}")
        return SSPError(f"{self.file} line {el.sourceline} {describe(el)}: {msg}")

    def at(self, el) -> str:
        """``file line N`` of ``el`` (for notes and lists of problems)."""
        return f"{self.file} line {el.sourceline}"

    def attr(self, el, name: str, default: str | None = None, required: bool = False):
        value = el.get(name)
        if value is None:
            if required:
                raise self.error(el, f"has no {name!r} attribute, which it needs")
            return default
        return value

    def number(self, el, name: str, default: float | None = None, required: bool = False,
               finite: bool = True) -> float | None:
        """The attribute ``name`` of ``el`` as a float (xs:double: ``1e-3``, ``INF``,
        ``NaN``); a missing one is ``default``; not finite is an error where ``finite``."""
        text = self.attr(el, name, None, required)
        if text is None:
            return default
        try:
            value = float(text.strip())
        except ValueError:
            raise self.error(el, f"{name}={text!r} is not a number") from None
        if finite and not math.isfinite(value):
            raise self.error(el, f"{name}={text!r} is not a finite number")
        return value

    def children(self, el, ns: str, name: str) -> list:
        """The child elements ``{ns}name`` of ``el``."""
        return [c for c in el if isinstance(c.tag, str) and c.tag == f"{{{ns}}}{name}"]

    def child(self, el, ns: str, name: str):
        """The one child ``{ns}name`` of ``el`` or None; two of them are an error."""
        found = self.children(el, ns, name)
        if len(found) > 1:
            raise self.error(found[1], f"appears twice in {describe(el)}; one is expected")
        return found[0] if found else None


def parse_xml(data: bytes, file: str) -> Doc:
    """Parse ``data`` (the bytes of ``file``) safely; see the module docstring."""
    from lxml import etree

    try:          # no DTD or entity, within the size and depth limits (fmuloop.xml_check)
        check_xml([data], file, sep=" line ")
    except InputFileError as err:
        raise SSPError(str(err)) from None
    parser = etree.XMLParser(resolve_entities=False, no_network=True, huge_tree=False,
                             load_dtd=False, dtd_validation=False, remove_comments=True,
                             remove_pis=True, collect_ids=False)
    try:
        root = etree.fromstring(data, parser)
    except etree.XMLSyntaxError as err:
        msg = " ".join(str(err.msg or err).split())
        raise SSPError(f"{file} line {err.lineno}: not well-formed XML: {msg}") from None
    except (ValueError, etree.LxmlError) as err:
        raise SSPError(f"{file}: not readable XML: {' '.join(str(err).split())}") from None
    if root is None:
        raise SSPError(f"{file}: is empty, expected an XML document")
    return Doc(root, file)
