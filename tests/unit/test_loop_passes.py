"""runner/engine/loop_passes.py: a loop-free plan keeps exactly the calls it had (its hot path
is the plain visit order), a plan with a loop gets one solver call for the loop's span."""
from __future__ import annotations

from pathlib import Path

from fmuloop.runner.app.api import compile_diagram, load_diagram
from fmuloop.runner.engine.loop_solver import LoopSolver

ROOT = Path(__file__).resolve().parents[2]


def test_loop_free_passes_are_the_plain_visit_order():
    d = load_diagram(ROOT / "diagrams" / "ch3_identifier_rise.yaml", ["simulation.stop_time=0"])
    with compile_diagram(d) as c:
        c.start()
        m = c.master
        plain = tuple(call for s in m._visits for call in m._calls(s, "output", s.x, s.u, s.y))
        assert len(m._passes) == 1 and [f for f, *_ in m._passes[0]] == [f for f, *_ in plain]
        assert not any(isinstance(f, LoopSolver) for p in m._passes for f, *_ in p)
        assert not m.plan.loops and m.solve_info() == {}


def test_a_loop_is_one_solver_call_where_its_span_is():
    d = load_diagram({"simulation": {"stop_time": 0, "step": 0.1},
                      "blocks": {"u": {"type": "sine"}, "s": {"type": "sum", "params":
                                                               {"signs": "+-"}},
                                 "k": {"type": "gain", "params": {"k": 2}},
                                 "after": {"type": "gain", "params": {"k": 3}}},
                      "connections": ["u.y -> s.in1", "s.y -> k.u", "k.y -> s.in2",
                                      "s.y -> after.u"]})
    with compile_diagram(d) as c:
        c.start()
        (calls,) = c.master._passes
        kinds = [type(f).__name__ if isinstance(f, LoopSolver) else "kernel"
                 for f, *_ in calls]
        assert kinds == ["kernel", "LoopSolver", "kernel"]       # u, the loop, after
        (lp,) = c.plan.loops
        assert [s.name for s in c.plan.visits[lp.start:lp.stop]] == ["k", "s"]
