"""Session-wide fixtures: one cache folder of compiled step loops for the whole test session
(FMULOOP_CACHE_DIR, inherited by the CLI subprocesses), so each diagram structure compiles
once per session and nothing is written to the user's cache; the runs several modules check
(``shared_run``); the bundled FMUs, built once (``built_fmus``)."""
from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest


@pytest.fixture(scope="session", autouse=True)
def compiled_cache(tmp_path_factory):
    """The session's cache folder of compiled code."""
    path = tmp_path_factory.mktemp("fmuloop-cache")
    old = os.environ.get("FMULOOP_CACHE_DIR")
    os.environ["FMULOOP_CACHE_DIR"] = str(path)
    yield path
    if old is None:
        os.environ.pop("FMULOOP_CACHE_DIR", None)
    else:
        os.environ["FMULOOP_CACHE_DIR"] = old


@pytest.fixture(scope="session")
def shared_run():
    """``shared_run(path, overrides)``: the in-memory run (``run_diagram(d, plots=False)``, the
    diagram's own backend) of the diagram file with those overrides, made once per session.

    Runs are the same run when the file and the validated spec are (``--set x=v`` where the
    file says ``v`` changes nothing), so the long runs that several modules check (the
    Chapter 4 study's 10 s: Table 4-1 and the compiled equivalence; Figure 3-2's 8 s; the
    Chapter 6 study's first 2 s) are simulated once. The arrays are read-only: no test can
    change what another one checks."""
    from fmuloop.runner.app.api import load_diagram, run_diagram

    memo = {}

    def run(path, overrides=()):
        d = load_diagram(path, list(overrides))
        key = (str(Path(d.file).resolve()), str(d.base_dir), d.spec.model_dump_json())
        if key not in memo:
            res = run_diagram(d, plots=False)
            res.t.setflags(write=False)
            for v in res.signals.values():
                v.setflags(write=False)
            memo[key] = res
        return memo[key]
    return run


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
