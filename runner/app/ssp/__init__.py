"""SSP import (application layer: it uses the whole engine): ``fmuloop ssp import``."""
from .importer import SSPError, import_ssp

__all__ = ["SSPError", "import_ssp"]
