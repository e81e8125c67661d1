"""One grid step of the master algorithm, written down once.

At grid point t_n = t0 + n h the phases of ``GRID_STEP`` run in this order:

1. ``outputs``: every block's ``output`` in visit order (``output_visits``: the per-port
   feedthrough schedule; a block may be visited more than once), a sampled block only at its
   hits (``n % period == 0``), held in between;
2. ``check``: one finiteness check of the signals and states together;
3. ``record``: the row of t_n (the last grid point, n = N, ends the run here);
4. ``accept``: the blocks keeping an input history accept t_n (``accepting_slots``);
5. ``updates``: the sampled blocks hit at n update (``sampled_slots``);
6. ``solve``: one solver step to t_{n+1}. Inside each of its stages (``STAGE``) the continuous
   blocks' outputs in visit order (``stage_visits``; stage 0 reuses those of t_n), then the
   derivatives of the continuous blocks with states (``derivative_slots``).

The interpreted master runs a loop generated from ``GRID_STEP`` (``master.py``, with one code
snippet per phase), and the compiled backend's generator emits its loop phase by phase in the
same order (``compiled/codegen.py``); both take their blocks from the selectors below.
"""
from __future__ import annotations

OUTPUTS, CHECK, RECORD, ACCEPT, UPDATES, SOLVE = ("outputs", "check", "record", "accept",
                                                  "updates", "solve")
#: the phases of one grid step, in order
GRID_STEP = (OUTPUTS, CHECK, RECORD, ACCEPT, UPDATES, SOLVE)
#: the evaluations inside one solver stage, in order
STAGE = ("outputs", "derivatives")


def output_visits(plan) -> list:
    """The output visits at a grid point, in evaluation order (sampled blocks included)."""
    return list(plan.visits or plan.slots)


def stage_visits(plan) -> list:
    """The output visits inside a solver stage: the continuous blocks', in visit order."""
    return [s for s in output_visits(plan) if not s.sampled]


def derivative_slots(plan) -> list:
    """The blocks whose derivatives a stage evaluates: continuous, with states."""
    return [s for s in plan.slots if s.x and not s.sampled]


def accepting_slots(plan, accepts) -> list:
    """The blocks that accept each grid point (``accepts(block)``: it has an ``accept``)."""
    return [s for s in plan.slots if accepts(s.blk)]


def sampled_slots(plan) -> list:
    """The sampled blocks, in plan order (the order of their updates at a shared hit)."""
    return [s for s in plan.slots if s.sampled]
