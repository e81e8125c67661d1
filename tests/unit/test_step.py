"""One description of a grid step (runner/engine/step.py): the interpreted master's loop and
the compiled backend's generated loop are both made from it, so an order written there is the
order of both."""
from __future__ import annotations

import re

import pytest

from fmuloop.runner.app.api import compile_diagram, load_text
from fmuloop.runner.engine import master, step
from fmuloop.runner.engine.compiled import codegen

SAMPLED_AND_ACCEPTING = """\
simulation: {stop_time: 0.01, step: 1.0e-3, solver: rk4}
blocks:
  src: {type: constant, params: {value: [1]}}
  dss: {type: discrete_state_space, params: {A: [[0.5]], B: [[1]], sample_period: 0.002}}
  dl:  {type: delay_line, params: {n: 1, tau_ms: "2"}}
connections: [src.y -> dss.u, src.y -> dl.u]
"""


def _order_in_master() -> list[str]:
    src = master.grid_loop_source()

    def at(phase):                       # where the phase's whole snippet stands in the loop
        return src.index("".join(f"        {ln}\n" for ln in
                                 master._PHASE_CODE[phase].splitlines()))
    return sorted(step.GRID_STEP, key=at)


def _accept_before_update_in_codegen() -> bool:
    with compile_diagram(load_text(SAMPLED_AND_ACCEPTING), plots=False) as c:
        text = codegen.generate(c.plan).text
    alias = dict(re.findall(r"import (\w+) as (f\d+)", text))
    lines = text.splitlines()
    at = {name: next(i for i, ln in enumerate(lines) if f"{alias[name]}(t," in ln)
          for name in ("delay_line_accept", "discrete_state_space_update")}
    return at["delay_line_accept"] < at["discrete_state_space_update"]


def test_both_loops_follow_the_description():
    assert _order_in_master() == list(step.GRID_STEP)
    assert _accept_before_update_in_codegen()


def test_a_changed_description_changes_both_loops(monkeypatch):
    swapped = tuple(step.UPDATES if ph == step.ACCEPT else step.ACCEPT if ph == step.UPDATES
                    else ph for ph in step.GRID_STEP)
    monkeypatch.setattr(step, "GRID_STEP", swapped)
    assert _order_in_master() == list(swapped)
    assert not _accept_before_update_in_codegen()


@pytest.mark.parametrize("phase", step.GRID_STEP)
def test_every_phase_has_its_code(phase):
    assert master._PHASE_CODE[phase]
