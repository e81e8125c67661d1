"""The master algorithm: executes a compiled ``Plan`` on a time grid.

Semantics (like Simulink/Scicos):

* the continuous states of all blocks (native and model-exchange FMUs) form one ODE, integrated
  by the chosen solver; inside each solver stage the continuous blocks' outputs are evaluated in
  the per-port feedthrough order (a block may be visited more than once), then their
  derivatives;
* at grid point ``t_n = t0 + n h`` all outputs are evaluated (sampled blocks whose sample hit is
  ``n % m == 0`` included, others held), the signals are recorded, blocks keeping an input
  history ``accept`` the grid point (delay lines), then the hitting sampled blocks (and
  co-simulation FMUs) ``update``;
* wherever outputs are evaluated, an algebraic loop is solved in place of its visits
  (``loop_passes.py``, ``loop_solver.py``), so every pass and stage sees a consistent loop;
* time events, state events (sign changes of event indicators, located by bisection on the
  step) and step events of model-exchange FMUs are handled inside the step (``events.py``);
* after every step one finiteness check of states and signals; a NaN/Inf stops the run with a
  ``NonFiniteError`` naming the block, the state or port and the time; what was recorded is kept;
* an exception raised inside a block method becomes a ``BlockError`` naming the block, the
  method and the time (one ``try`` around the loop; the culprit is found on the traceback
  afterwards, ``failures.py``), what was recorded is kept;
* a block that raises ``TerminationRequested`` (an FMU's terminateSimulation) ends the run
  normally at the time it asked for, with a last row there (``run``, ``Stepping._end_at``).

``begin`` and ``advance`` (``stepping.py``) drive the same plan one grid step at a time from
outside (the exported FMU of ``fmuloop export``); ``run`` is the loop for a whole run.

The per-step path holds only precomputed tuples of bound methods and views.
"""
from __future__ import annotations

import math
import zlib
from contextlib import contextmanager
from typing import Callable

import numpy as np

from fmuloop.blocks.base import Block, has_method, method_calls

from fmuloop.errors import FmuloopError, NonFiniteError, SolverError, TerminationRequested
from fmuloop.runner.engine.failures import block_failure, solver_failure
from fmuloop.runner.engine.graph import Plan
from fmuloop.runner.engine.grid import whole_steps
from fmuloop.runner.engine.loop_passes import LoopSolvers
from fmuloop.runner.engine.progress import Progress  # noqa: F401 (re-exported)
from fmuloop.runner.engine.solvers.registry import make_solver
from fmuloop.runner.engine import step
from fmuloop.runner.engine.events import EventHandling
from fmuloop.runner.engine.stepping import Stepping

_MAX_PATTERN = 20000


def straight_line(calls) -> Callable[[float], None]:
    """Compile a sequence of ``(method, *views)`` calls into one function of ``t`` whose body
    is the calls written out, with every method and view bound as a fast local. The code is
    generated from the plan's own objects (never from user text)."""
    env: dict = {}
    params, body = [], []
    for i, (f, *views) in enumerate(calls):
        env[f"f{i}"] = f
        params.append(f"f{i}=f{i}")
        names = []
        for j, v in enumerate(views):
            env[f"v{i}_{j}"] = v
            params.append(f"v{i}_{j}=v{i}_{j}")
            names.append(f"v{i}_{j}")
        body.append(f"    f{i}(t, {', '.join(names)})")
    src = f"def run(t, {', '.join(params)}):\n" + ("\n".join(body) or "    pass") + "\n"
    if not calls:
        src = "def run(t):\n    pass\n"
    exec(compile(src, "<fmuloop plan>", "exec"), env)
    return env["run"]


def block_rng(seed: int, name: str) -> np.random.Generator:
    """Independent, repeatable random stream per block: seeded by (diagram seed, block name)."""
    return np.random.default_rng([int(seed) & 0xFFFFFFFF, zlib.crc32(name.encode())])


class Interrupted(FmuloopError):
    """The run was interrupted (Ctrl-C); results up to ``t`` were written."""


def stop_blocks(blocks) -> None:
    """``stop()`` every block (FMU instances freed), also when one fails; then raise the first
    error."""
    first = None
    for b in blocks:
        try:
            b.stop()
        except Exception as err:  # keep stopping the others, report the first
            first = first or err
    if first is not None:
        raise first


def _no_record(n: int, t: float) -> None:
    """The default ``on_record``: nothing is recorded."""


class Master(Stepping, EventHandling):
    """Runs ``plan`` from ``t0`` to ``t1`` with step ``h``; calls ``on_record(n, t)`` at every
    grid point after the outputs are valid. The stepping API (``begin``, ``advance``,
    ``evaluate``) and the end of a run a block asks for (``_end_at``) are in ``stepping.py``;
    ``on_record`` may be set until ``run``."""

    #: the recorder and metrics a run writes to: the compiled loop (compiled/loop.py) hands
    #: them rows in chunks; the interpreted one reaches them through ``on_record``
    recorder = metrics = None
    #: whether ``t1`` is where the run ends (False: stepped from outside with no stop time, an
    #: exported FMU whose host gave none); blocks learn it from ``set_run_times``
    stop_time_defined = True

    def __init__(self, plan: Plan, *, t0: float, t1: float, h: float, solver: str, seed: int,
                 on_record: Callable[[int, float], None] | None = None,
                 solver_options: dict | None = None,
                 progress: Callable[[float], None] | None = None,
                 algebraic_loops: dict | None = None):
        self.plan, self.t0, self.t1, self.h = plan, float(t0), float(t1), float(h)
        N = whole_steps(self.t1 - self.t0, self.h)
        if N is None:
            raise SolverError(f"stop_time - start_time = {self.t1 - self.t0:g} s is not a whole "
                              f"number of steps of {self.h:g} s")
        self.N = N
        self.seed = seed
        self.on_record = on_record or _no_record
        self.progress = progress
        self.t = self.t0
        self.n = 0
        visits = tuple(step.output_visits(plan))
        self._visits = visits
        self._events = [s for s in plan.slots if getattr(s.blk, "has_events", True) and (
            s.blk.n_event_indicators > 0
            or type(s.blk).next_event_time is not _base_next_event
            or type(s.blk).step_completed is not _base_step_completed)]
        self._zero_cross = [s for s in self._events if s.z is not None]
        self._L = hit_pattern_length(plan)
        self._solver_name = solver
        self._solver_options = dict(solver_options or {})
        self._solver_options.setdefault("t_final", self.t1)
        self._x_save = np.empty(plan.X.size)
        #: (time, kind) of every event handled: kind is 'state', 'time' or 'step'
        self.events: list[tuple[float, str]] = []
        #: the request that ended the run early, if a block made one
        self.terminated: TerminationRequested | None = None
        #: the solvers of the plan's algebraic loops (settings: tolerance, max_iterations)
        self.loops = LoopSolvers(plan, **(algebraic_loops or {}))

    # ------------------------------------------------------------------ passes
    def _calls(self, slot, method: str, *views) -> tuple[tuple, ...]:
        """The calls of ``method`` of a slot's block (``blocks.base.method_calls``)."""
        return method_calls(slot.blk, method, *views)

    def _build_passes(self) -> None:
        """The calls of every pass (after ``start``: kernels get the blocks' ``(p, w)``)."""
        plan = self.plan
        sampled = step.sampled_slots(plan)
        calls = self._calls
        out = {id(s): calls(s, "output", s.x, s.u, s.y) for s in self._visits}
        outputs = self.loops.output_calls          # the visits kept, each loop one solve
        stage = {id(s) for s in step.stage_visits(plan)}
        self._cont_out = outputs(self._visits, out, lambda s: id(s) in stage, straight_line)
        self._derivs = tuple(c for s in step.derivative_slots(plan)
                             for c in calls(s, "derivative", s.x, s.u, s.dx))
        passes, updates = [], []
        for k in range(self._L):
            hit = {id(s) for s in sampled if k % s.period_steps == 0}
            passes.append(outputs(self._visits, out, lambda s: not s.sampled or id(s) in hit,
                                  straight_line))
            updates.append(tuple(c for s in sampled if id(s) in hit
                                 for c in calls(s, "update", s.x, s.u)))
        self._passes, self._updates = tuple(passes), tuple(updates)
        self._has_sampled = bool(sampled)

        # straight-line callables for the hot path (no loop, no tuple unpacking per call)
        self._eval_derivs = straight_line(self._derivs)
        self._eval_stage = straight_line(self._cont_out + self._derivs)
        self._eval_outputs = straight_line(self._cont_out)
        compiled: dict = {}             # the hit pattern repeats only a few distinct passes

        def once(calls):
            key = tuple(id(e) for c in calls for e in c)
            if key not in compiled:
                compiled[key] = straight_line(calls)
            return compiled[key]
        self._run_pass = tuple(once(p) for p in self._passes)
        accepting = tuple(c for s in step.accepting_slots(plan, _accepts)
                          for c in self._calls(s, "accept", s.x, s.u))
        self._run_accept = straight_line(accepting) if accepting else None
        self._run_updates = tuple(once(u) if u else None for u in self._updates)

    # ------------------------------------------------------------------ setup
    def start(self) -> None:
        """Start every block, load initial states into ``X``, then prepare the passes and the
        solver (the blocks' kernel data is valid from here on)."""
        with self._naming_blocks(self.t0):
            self._start()

    def _start(self) -> None:
        plan = self.plan
        t1 = self.t1 if self.stop_time_defined else None
        for s in plan.slots:
            s.blk.name = s.name
            s.blk.set_run_times(self.t0, t1)
            init = s.blk.start(self.t0, block_rng(self.seed, s.name)) or {}
            names = list(s.blk.states)
            for k, v in init.items():
                if k not in names:
                    raise FmuloopError(f"block {s.name!r}: start() returned unknown state {k!r}")
                view = s.x[names.index(k)]
                a = np.asarray(v, dtype=float)
                if a.shape != view.shape:
                    if a.size != view.size:
                        raise FmuloopError(f"block {s.name!r}: initial {k} has shape {a.shape}, "
                                           f"expected {view.shape}")
                    a = a.reshape(view.shape)
                view[...] = a
        self._build_passes()
        self.solver = make_solver(self._solver_name, plan.X, plan.DX, self._eval_derivs,
                                  self._eval_stage, **self._solver_options)

    def solve_info(self) -> dict:
        """What the run's algebraic loops (and, for iterative coupling, communication steps)
        cost, for run.json; empty for a diagram with neither."""
        return {"algebraic_loops": self.loops.report()} if self.plan.loops else {}

    def stop(self) -> None:
        """Stop every block of the plan (see ``stop_blocks``)."""
        stop_blocks(s.blk for s in self.plan.slots)

    # ------------------------------------------------------------------ run
    def run(self) -> None:
        """Integrate to the stop time. Floating-point warnings are silenced while stepping: a
        NaN or Inf is caught by the per-step check, which names where it appeared. A
        ``TerminationRequested`` ends the run early and normally (``terminated`` is set)."""
        with np.errstate(all="ignore"), self._naming_blocks(None):
            try:
                self._run()
            except TerminationRequested as req:
                self._end_at(req)

    @contextmanager
    def _naming_blocks(self, t: float | None):
        """Re-raise an exception from inside a block method as a ``BlockError`` (block,
        method, time ``t`` or the current one); fmuloop errors and others pass unchanged."""
        try:
            yield
        except FmuloopError:
            raise
        except Exception as err:
            t = self.t if t is None else t
            solver = getattr(getattr(self, "solver", None), "name", self._solver_name)
            failure = block_failure(err, self.plan.slots, t) or \
                solver_failure(err, solver, t)
            if failure is None:
                raise
            raise failure from err

    def _run(self) -> None:
        plan, h, t0, N = self.plan, self.h, self.t0, self.N
        self._initialize(t0)
        if self._events:
            self._eval_outputs(t0)
            self._update_indicators(t0)
        _grid_loop(self, t0, h, N, self._L, self._run_pass, self._run_updates,
                   self._run_accept, self.solver, self.on_record, plan.values,
                   np.zeros(plan.values.size), bool(self._events), self._has_sampled,
                   self.progress, max(1, N // 200))

    def initialize_only(self) -> None:
        """After ``start``: the passes at t0 that ``run`` begins with (the ``initialize`` hooks:
        an FMU sends its inputs at t0 and leaves initialization mode) and nothing after them.
        ``fmuloop validate`` runs this, so what a block refuses while it initializes is refused
        there too."""
        with np.errstate(all="ignore"), self._naming_blocks(self.t0):
            try:
                self._initialize(self.t0)
            except TerminationRequested:
                pass

    def _initialize(self, t0: float) -> None:
        """The passes at t0 that run the blocks' ``initialize`` hooks (states from initial
        inputs): a plain pass makes every signal valid for the start states; a second pass calls
        each hook right before the block's last visit (its feedthrough inputs current, the
        others from the first pass); a third makes all outputs consistent with the initialized
        states. Diagrams without hooks run one pass, as every later grid point does."""
        base = Block.initialize
        visits = self._visits                       # pass 0: every block hits
        hooked = {id(s.blk) for s in visits if type(s.blk).initialize is not base}
        run = self._run_pass[0]
        run(t0)
        if not hooked:
            return
        last = {id(s.blk): i for i, s in enumerate(visits)}
        calls = {id(s): self._calls(s, "output", s.x, s.u, s.y) for s in visits}
        for first, stop, span in self.loops.spans(visits, calls, straight_line):
            for i in range(first, stop):            # hooks right before the last visit
                s = visits[i]
                if id(s.blk) in hooked and last[id(s.blk)] < stop and \
                        (last[id(s.blk)] == i or span is not None):
                    s.blk.initialize(t0, s.x, s.u)
                    hooked.discard(id(s.blk))
                if span is None:
                    for f, *args in calls[id(s)]:
                        f(t0, *args)
            if span is not None:                    # an algebraic loop: solved
                span(t0)
        run(t0)

    # ------------------------------------------------------------------ failures
    def _raise_nonfinite(self, t: float) -> None:
        """Name the first non-finite state (else signal); nothing of step t was recorded."""
        plan = self.plan
        bad = np.flatnonzero(~np.isfinite(plan.X))
        if bad.size:
            blk, st, i = plan.locate_state(int(bad[0]))
            raise NonFiniteError(blk, f"state {st}[{i}]", t)
        bad = np.flatnonzero(~np.isfinite(plan.sig))
        blk, port, i = plan.locate_signal(int(bad[0]))
        raise NonFiniteError(blk, f"output {port}[{i}]", t)


_base_next_event = Block.next_event_time
_base_step_completed = Block.step_completed


def hit_pattern_length(plan: Plan) -> int:
    """L, the least common multiple of the sampled blocks' periods in steps: pass ``n`` of the
    run is pass ``n % L`` of the pattern."""
    L = 1
    for s in plan.slots:
        if s.sampled:
            L = L * s.period_steps // math.gcd(L, s.period_steps)
    if L > _MAX_PATTERN:
        raise SolverError(f"sample periods need a hit pattern of {L} steps; choose periods "
                          "with a smaller common multiple")
    return L


def _accepts(blk) -> bool:
    return has_method(blk, "accept")


#: the code of each phase of ``step.GRID_STEP`` in the interpreted loop (``_grid_loop``)
_PHASE_CODE = {
    step.OUTPUTS: """\
run_pass[n % L](t)""",
    # one reduction checks the new states and the signals: NaN * 0 and Inf * 0 are NaN
    step.CHECK: """\
if not isfinite(dot(values, zeros)):
    self._raise_nonfinite(t)""",
    step.RECORD: """\
on_record(n, t)
if n == N:
    break""",
    step.ACCEPT: """\
if run_accept is not None:
    run_accept(t)""",
    step.UPDATES: """\
if has_sampled:
    ups = run_updates[n % L]
    if ups is not None:
        ups(t)
        solver.made_jump()
        if has_events:
            self._eval_outputs(t)
            self._update_indicators(t)""",
    step.SOLVE: """\
if has_events:
    self._advance_with_events(t, h)
else:
    solver.step(t, h, True)""",
}


def grid_loop_source() -> str:
    """The interpreted master's time loop: the phases of ``step.GRID_STEP`` in order, one
    snippet each (``_PHASE_CODE``), between the grid time and the step count."""
    body = "".join("        " + line + "\n" for phase in step.GRID_STEP
                   for line in _PHASE_CODE[phase].splitlines())
    return ("def grid_loop(self, t0, h, N, L, run_pass, run_updates, run_accept, solver,\n"
            "              on_record, values, zeros, has_events, has_sampled, progress, tick,\n"
            "              isfinite=math.isfinite, dot=np.dot):\n"
            "    n = 0\n"
            "    while True:\n"
            "        t = t0 + n * h\n"
            "        self.t, self.n = t, n\n"
            + body +
            "        n += 1\n"
            "        if progress is not None and n % tick == 0:\n"
            "            progress(t + h)\n")


def _compile_grid_loop():
    env = {"math": math, "np": np}
    exec(compile(grid_loop_source(), "<fmuloop grid step>", "exec"), env)
    return env["grid_loop"]


_grid_loop = _compile_grid_loop()
