"""The architecture page's recipe for adding a block, followed as written: its block file is
written out and imported as a module of its own, and its diagram runs on both backends, each
equal to the closed form y(t) = 1 - exp(-t / tau)."""
from __future__ import annotations

import importlib
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

import fmuloop
from fmuloop.blocks.base import REGISTRY

ROOT = Path(__file__).resolve().parents[2]


def recipe() -> tuple[str, str]:
    """The Python and the YAML block of the page's 'Adding a block' section."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    section = text[text.index("## Adding a block"):]
    section = section[:section.index("\n## ", 1)]
    code = section[section.index("```python\n") + 10:].split("```", 1)[0]
    diagram = section[section.index("```yaml\n") + 8:].split("```", 1)[0]
    return code, diagram


@pytest.fixture
def lag_module(tmp_path, monkeypatch):
    code, _ = recipe()
    (tmp_path / "first_order_lag.py").write_text(code)
    monkeypatch.syspath_prepend(str(tmp_path))
    module = importlib.import_module("first_order_lag")
    yield module
    REGISTRY.pop("first_order_lag", None)
    sys.modules.pop("first_order_lag", None)


@pytest.mark.parametrize("backend", ["interpreted", "compiled"])
def test_the_recipe_block_runs_in_both_backends(lag_module, backend):
    assert REGISTRY["first_order_lag"] is lag_module.FirstOrderLag
    data = yaml.safe_load(recipe()[1])
    res = fmuloop.load(data, {"simulation.backend": backend}).run()
    assert res.backend["backend"] == backend, res.notes
    y = res.signals["lag.y"][:, 0]
    exact = 1.0 - np.exp(-res.t / 0.2)
    assert res.t[-1] == 1.0 and len(res.t) == 1001
    assert np.max(np.abs(y - exact)) < 1e-11            # RK4 at h = tau / 200: O(h^4)
    assert math.isclose(y[-1], 1.0 - math.exp(-5.0), rel_tol=1e-12)
