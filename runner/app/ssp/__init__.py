"""SSP and OSP import (application layer: it uses the whole engine): ``fmuloop ssp import``.

The modules, in the order an import uses them: ``importer`` (the command), ``container``
(archive or folder, references, size caps), ``xmlsafe`` (XML within limits, one-line errors),
``ssd`` (the system structure description), ``paramsets`` (.ssv, .ssm), ``bindings``
(parameter precedence), ``units`` (affine maps, unit conversion), ``flatten`` (nested systems
to FMU-to-FMU feeds), ``osp`` (OspSystemStructure.xml), ``from_ssd``, ``experiment`` (times
and steps), ``flat`` (the shared result), ``writer`` (the diagram), ``publish`` (staging,
checking, publishing).
"""
from .importer import ImportResult, import_system
from .xmlsafe import SSPError

__all__ = ["ImportResult", "SSPError", "import_system"]
