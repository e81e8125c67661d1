"""Session-wide fixtures: one cache folder of compiled step loops for the whole test session
(FMULOOP_CACHE_DIR, inherited by the CLI subprocesses), so each diagram structure compiles
once per session and nothing is written to the user's cache, and the runs several
modules check, made once (``shared_run``)."""
from __future__ import annotations

import os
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

