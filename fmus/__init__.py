"""fmuloop FMU adapter (fmpy), bundled FMU sources and their build command."""
