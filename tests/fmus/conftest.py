"""Shared fixtures for the FMU tests: the bundled FMUs, built once per test session."""
from __future__ import annotations

import shutil

import pytest


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory) -> dict:
    """Build every bundled FMU (C models, FMI 2.0 and 3.0, and the PythonFMU robot) once.

    Returns {name: Path}: "two_link_robot", "two_link_robot_fmi3", "bouncing_ball",
    "bouncing_ball_fmi3", "faulty_robot", "faulty_robot_fmi3", "crashing_robot",
    "crashing_robot_fmi3", "two_link_robot_pythonfmu" and "crashing_robot_pythonfmu" (the last
    two only if pythonfmu is installed).  Skips the dependent tests if there is no C compiler.
    """
    from fmuloop.fmus.build import build, build_pythonfmu, builtin_models

    if shutil.which("gcc") is None:
        pytest.skip("no C compiler (gcc) on PATH: cannot build the bundled FMUs")
    out = tmp_path_factory.mktemp("fmus")
    paths = [p for name in builtin_models() for p in build(name, out)]
    try:
        import pythonfmu  # noqa: F401
    except ImportError:
        pass
    else:
        paths += [build_pythonfmu(out), build_pythonfmu(out, "crashing_robot")]
    return {p.stem: p for p in paths}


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
