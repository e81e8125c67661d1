"""The package list of the wheel, found from the folders that pyproject.toml maps into the
``fmuloop`` namespace (``[tool.setuptools.package-dir]``): setuptools' ``packages.find`` names
packages after their folders and cannot put them under ``fmuloop``, so a new subpackage would
have to be listed by hand. Everything else is in pyproject.toml."""
import sys
from pathlib import Path

from setuptools import find_packages, setup

if sys.version_info >= (3, 11):
    import tomllib
else:
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent
LAYOUT = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-dir"]


def packages() -> list[str]:
    """Every mapped package and the packages (folders with ``__init__.py``) below it."""
    return [name for pkg, folder in LAYOUT.items()
            for name in [pkg, *(f"{pkg}.{sub}" for sub in find_packages(str(ROOT / folder)))]]


setup(packages=packages())
