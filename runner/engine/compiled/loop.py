"""``CompiledMaster``: the master whose step loop is one generated, numba-compiled function.

Everything around the loop is the interpreted master's (master.py): ``start`` (blocks started,
initial states), the ``initialize`` passes at t0, ``stop``, the names in a ``NonFiniteError``,
and what the loop hands back to Python through the service callback (service.py): a kernel's
status (the block's ``kernel_status``), the methods of blocks without kernels, and the steps
with events (``_advance_with_events``, ``_handle_event``). The loop runs in chunks of grid
steps (of CHUNK_SECONDS of wall time at most, CHUNK steps at most); the loop writes its step
rows (logged values and metric samples, each row's time last) into the recorder's chunk in
place (``Recorder.free_rows``: in memory shared with a supervising parent, which so finds
even the steps of a chunk cut short), and after each chunk commits them (``commit_rows``); the
recorder feeds the metrics, so memory stays flat, a progress bar moves, a supervising parent gets the rows as from
the interpreted loop, and Ctrl-C, SIGTERM and SIGHUP (seen between chunks) leave complete
files. An exception in Python during a chunk ends it (FAILED) and is raised here, after the
rows up to that step were handed on. If numba cannot compile the diagram, the run continues
interpreted and says why.
"""
from __future__ import annotations

import signal
import threading
import time

import numpy as np

from fmuloop.errors import SolverError
from fmuloop.runner.engine.compiled import codegen
from fmuloop.runner.engine.compiled import program as P
from fmuloop.runner.engine.compiled.loop_data import fold_loop_stats, loop_failure, loops_data
from fmuloop.runner.engine.compiled.numba_internals import entry_point
from fmuloop.runner.engine.compiled.support import value_offset
from fmuloop.runner.engine.master import Master
from fmuloop.runner.engine.solvers.registry import FIXED
from fmuloop.runner.results.atomic import STOP_SIGNALS

#: grid steps per call of the compiled loop at most (rows handed back at once)
CHUNK = 2000
#: wall seconds a call of the loop aims at: chunks start short and double while they take
#: less, halve while they take more, so that rows reach the recorder (and a supervising
#: parent) as often with a slow FMU as from the interpreted loop, and a fast loop runs in
#: chunks of CHUNK steps
CHUNK_SECONDS = 0.02
FIRST_CHUNK = 16


class CompiledMaster(Master):
    """``Master`` with the step loop compiled. ``recorder`` (set, like ``on_record``, before
    ``run``) gets the step rows in chunks; ``on_record`` serves only a fallback to the
    interpreted loop and a last row a block asked for. The machine code is built or loaded at
    ``run`` (so ``validate``, which only starts the blocks, compiles nothing)."""

    def __init__(self, plan, **kwargs):
        super().__init__(plan, **kwargs)
        self.recorder = None
        self._chunk = None
        self._in_place = False
        self.fallback: str | None = None
        self.info: dict = {"backend": "compiled"}
        # the event indicators of all blocks in one buffer (the slots' z are views of it),
        # which the loop compares with the scratch ZN at the end of a step
        nz = sum(s.z.size for s in self._zero_cross)
        self._Z, self._ZN, self._zn = np.zeros(nz), np.zeros(nz), {}
        off = 0
        for s in self._zero_cross:
            k = s.z.size
            self._Z[off:off + k] = s.z
            s.z = self._Z[off:off + k]
            self._zn[id(s)] = self._ZN[off:off + k]
            off += k
        self._TE = np.full(len(self._events), np.inf)

    # ------------------------------------------------------------------ setup
    def run(self) -> None:
        """Build or load the machine code (numba refused: run interpreted, say why), then
        integrate to the stop time."""
        if self._chunk is None and self.fallback is None:
            try:
                self._prepare()
            except Exception as err:  # noqa: BLE001 -- numba refused: run interpreted, say why
                first = (str(err).strip().splitlines() or [type(err).__name__])[0]
                self.fallback = f"numba could not compile the diagram " \
                                f"({type(err).__name__}: {first[:200]})"
                self.info = {"backend": "interpreted", "reason": self.fallback}
        super().run()

    def _prepare(self) -> None:
        from fmuloop.runner.engine.compiled.cache import load_or_build, structure_key
        from fmuloop.runner.engine.compiled.jit import code_digest, loop_options
        from fmuloop.runner.engine.compiled.service import Service
        import numba

        plan = self.plan
        solver = FIXED[self._solver_name]
        S = len(solver.B)
        A = np.zeros((S, S))
        for i, row in enumerate(solver.A):
            A[i, :len(row)] = row
        self._prog = P.build(plan, self._zn)
        self._src = codegen.generate(self._prog, plan)
        rec = self.recorder
        views = list(rec.views) + list(rec.samples) if rec is not None else []
        idx = np.array([value_offset(plan.values, v) + j for v in views
                        for j in range(v.size)], dtype=np.int64)
        nx = plan.X.size
        self._buf = np.zeros((CHUNK, 1 + idx.size))
        # the recorder's chunk when its rows have the loop's layout: the loop writes its rows
        # there in place (``Recorder.free_rows``, in memory shared with a supervising parent)
        self._in_place = rec is not None and rec.free_rows().shape[1] == self._buf.shape[1]
        if self._in_place:
            self._buf = rec.free_rows()          # its type is what the entry point is for
        self._loops = loops_data(plan, self.loops)
        self._service = Service(self, self._prog, self._zn, self._src.statics)
        data = dict(values=plan.values, X=plan.X, x0=np.zeros(nx), K=np.zeros((S, nx)),
                    DX=plan.DX, Z=self._Z, ZN=self._ZN, TE=self._TE, idx=idx, buf=self._buf,
                    A=A, B=np.array(solver.B, dtype=float), C=np.array(solver.C, dtype=float),
                    ext=tuple(self._prog.ext), svc=self._service.address,
                    loops=self._loops,
                    **self._prog.tables)
        self._args = [data[a] for a in codegen.ARGUMENTS]
        self._ibuf = codegen.ARGUMENTS.index("buf")
        sig = "|".join(str(numba.typeof(a)) for a in self._args)
        key = structure_key(self._src.text, code_digest(self._src.kernels), sig)
        with loop_options():
            loaded = load_or_build(key, self._src.text, lambda fn: self._call(fn, 1, 0, -1))
        self._chunk = loaded.chunk
        python = P.python_names(self._prog, plan)
        self.info = {"backend": "compiled", "cache": "built" if loaded.built else "loaded",
                     "prepare_s": round(loaded.seconds, 3), "key": key[:16],
                     "groups": len(self._prog.groups), **({"python": python} if python
                                                          else {})}

    def _call(self, fn, n: int, n_end: int, resume: int):
        return fn(n, n_end, resume, self.t0, self.h, self.N, *self._args)

    def _entry(self):
        """The machine code's entry point for the types of the arguments, or the dispatcher
        if it has none: a call through numba's dispatcher types every argument again, the
        entry point only unboxes them."""
        return entry_point(self._chunk, (0, 0, -1, self.t0, self.h, self.N, *self._args))

    def next_events(self) -> None:
        """The blocks' next event times into the loop's ``TE`` (read in Python: after the
        start and after every event or Python call)."""
        for e, s in enumerate(self._events):
            self._TE[e] = s.blk.next_event_time()

    # ------------------------------------------------------------------ run
    def _run(self) -> None:
        if self._chunk is None:
            return super()._run()
        try:
            with _CtrlC() as ctrl_c:
                self._run_chunks(ctrl_c)
        finally:
            fold_loop_stats(self._loops, self.loops)

    def _run_chunks(self, ctrl_c: "_CtrlC") -> None:
        t0, h, N = self.t0, self.h, self.N
        plan, prog = self.plan, self._prog
        self._initialize(t0)
        if self._events:
            self._eval_outputs(t0)
            self._update_indicators(t0)
        for i in range(len(plan.slots)):           # what initialize may have changed
            P.refresh(prog, plan, i, self._zn)
        self.next_events()
        chunk = self._entry()
        n, resume, size, clock = 0, -1, min(FIRST_CHUNK, CHUNK), time.perf_counter
        while True:
            first = n if resume < 0 else n + 1
            last = min(first + size - 1, N)
            if self._in_place:
                free = self.recorder.free_rows()
                self._args[self._ibuf] = free
                last = min(last, first + len(free) - 1)
            began = clock()
            n, rows, status, which, t = self._call(chunk, n, last, resume)
            took = clock() - began
            if took < CHUNK_SECONDS / 4:
                size = min(CHUNK, 2 * size)
            elif took > CHUNK_SECONDS:
                size = max(1, size // 2)
            resume = -1
            if rows:
                self._emit(first, rows)
                self.n, self.t = first + rows - 1, t0 + (first + rows - 1) * h
            ctrl_c.check()
            if status == codegen.DONE:
                return
            if status == codegen.MORE:
                if self.progress is not None:
                    self.progress(self.t + h)
                continue
            if status == codegen.RESUME:     # a Python accept replaced arrays: the next one
                resume = which + 1
                continue
            self.n, self.t = n, t0 + n * h
            if status == codegen.NONFINITE:
                self._raise_nonfinite(self.t)
            if status == codegen.LOOPFAIL:
                raise loop_failure(plan.loops[which], self._loops[which], t,
                                   self.loops.tolerance)
            err, self._service.error = self._service.error, None
            if err is None:
                raise SolverError(f"the compiled loop stopped at t = {t:.6g} s (status "
                                  f"{status}) without saying why")
            raise err

    def _emit(self, first: int, rows: int) -> None:
        """Hand rows ``first ..`` of the chunk buffer to the recorder (committed where they
        were written in place)."""
        if self._in_place:
            self.recorder.commit_rows(first, rows)
        elif self.recorder is not None:
            buf = self._buf[:rows]
            self.recorder.record_rows(first, buf[:, 0], buf[:, 1:])


class _CtrlC:
    """Ctrl-C (and SIGTERM, SIGHUP where a handler stops the run) during the compiled loop
    takes effect at the end of a chunk, after its rows were handed on (handlers that only note
    the signal; ``check`` then calls the handler that was installed before, which raises
    ``KeyboardInterrupt`` or does what a sweep worker's does). Off the main thread nothing is
    deferred."""

    def __init__(self):
        self.pending = None
        self.old: dict = {}

    def __enter__(self) -> "_CtrlC":
        if threading.current_thread() is threading.main_thread():
            for sig in STOP_SIGNALS:
                old = signal.getsignal(sig)
                if callable(old) or sig == signal.SIGINT:
                    self.old[sig] = signal.signal(sig, self._note)
        return self

    def _note(self, signum, frame) -> None:
        if self.pending is None:
            self.pending = (signum, frame)

    def check(self) -> None:
        if self.pending is None:
            return
        signum, frame = self.pending
        self.pending = None
        old = self.old.get(signum)
        if callable(old):
            old(signum, frame)
        elif old != signal.SIG_IGN:
            raise KeyboardInterrupt

    def __exit__(self, *exc) -> None:
        for sig, old in self.old.items():
            signal.signal(sig, old)
        self.old = {}
        if exc[0] is None:
            self.check()
