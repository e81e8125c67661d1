"""Every registered block documents itself: the numpydoc sections of the block contract
(docs/architecture.md, "The block contract"), every parameter,
and a consistent contract declaration."""
from __future__ import annotations

import inspect
import re

import pytest

from fmuloop.blocks.registry import all_block_types

SECTIONS = ("Equations", "Ports", "States", "Parameters", "Choices")
TYPES = sorted(all_block_types().items())


@pytest.mark.parametrize("name,cls", TYPES, ids=[t[0] for t in TYPES])
def test_block_docstring_has_the_sections_and_every_parameter(name, cls):
    doc = inspect.getdoc(cls) or ""
    assert doc.split("\n")[0].strip(), f"{name}: no summary line"
    for sec in SECTIONS:
        assert re.search(rf"^{sec}\n-+$", doc, re.M), f"{name}: no '{sec}' section"
    for p in cls.parameters():
        if p not in ("base_dir", "name"):
            assert re.search(rf"\b{re.escape(p)}\b", doc), f"{name}: parameter {p!r} undocumented"


@pytest.mark.parametrize("name,cls", TYPES, ids=[t[0] for t in TYPES])
def test_block_parameters_are_keyword_only_and_unknown_ones_refused(name, cls):
    sig = inspect.signature(cls.__init__)
    for p in list(sig.parameters.values())[1:]:
        assert p.kind is inspect.Parameter.KEYWORD_ONLY, f"{name}: {p.name} is not keyword-only"
    if name == "fmu":
        return
    with pytest.raises(TypeError):
        cls(no_such_parameter=1)


def test_registry_names_are_snake_case_and_unique():
    names = [n for n, _ in TYPES]
    assert len(names) == len(set(names))
    assert all(re.fullmatch(r"[a-z][a-z0-9_]*", n) for n in names)
