"""FMU export (application layer: it uses the whole engine): ``fmuloop export``."""
from .exporter import ExportError, export_fmu

__all__ = ["ExportError", "export_fmu"]
