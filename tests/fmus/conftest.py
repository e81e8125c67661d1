"""Shared fixtures for the FMU tests: the test FMUs, built once per test session (the bundled
FMUs, ``built_fmus``, are in tests/conftest.py: tests/compiled uses them too)."""
from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def test_fmus(tmp_path_factory) -> dict:
    """The typed test FMUs of ``typed_fmus.py`` (counter, feedthrough of every type, resource
    reader, FMI 3 arrays), built once per session from C: {stem: Path}."""
    return typed_fmus_module().build_all(tmp_path_factory.mktemp("test_fmus"))


@pytest.fixture(scope="session")
def exporter_fmus(tmp_path_factory) -> dict:
    """The FMUs of ``exporter_fmus.py`` (behaviours of other tools' exports), built once per
    session from C: {stem: path}."""
    mod = _load("fmuloop_tests_exporter_fmus", "exporter_fmus.py")
    return mod.build_exporter_fmus(tmp_path_factory.mktemp("exporter_fmus"),
                                   typed_fmus_module())


@pytest.fixture(scope="session")
def ssp_fmus(tmp_path_factory) -> dict:
    """The FMUs of the SSP/OSP import tests (``ssp_systems.py``: lag, lag_degc, lag_k,
    lag_mm, add2, odd_names, crash_init; FMI 2.0, ME + CS), built once per session from C:
    {name: Path}."""
    return ssp_systems().build_ssp_fmus(tmp_path_factory.mktemp("ssp_fmus"),
                                        typed_fmus_module().build_test_fmu)


@pytest.fixture(scope="session")
def ssp_kit():
    """``ssp_systems.py`` as a module: the SSD/OSP text builders of the import tests."""
    return ssp_systems()


@pytest.fixture(scope="session")
def fmu_kits():
    """``typed_fmus.py`` and ``exporter_fmus.py`` as modules (``.typed``, ``.exporter``), for
    tests that build an FMU of their own."""
    from types import SimpleNamespace
    return SimpleNamespace(typed=typed_fmus_module(),
                           exporter=_load("fmuloop_tests_exporter_fmus", "exporter_fmus.py"))


def _load(name: str, filename: str):
    import importlib.util
    import sys
    from pathlib import Path

    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name(filename))
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    return sys.modules[name]


def typed_fmus_module():
    """tests/fmus/typed_fmus.py as a module (the tests run with --import-mode=importlib)."""
    return _load("fmuloop_tests_typed_fmus", "typed_fmus.py")


def ssp_systems():
    """tests/fmus/ssp_systems.py as a module."""
    return _load("fmuloop_tests_ssp_systems", "ssp_systems.py")
