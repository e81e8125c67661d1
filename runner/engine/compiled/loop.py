"""``CompiledMaster``: the master whose step loop is one generated, numba-compiled function.

Everything around the loop is the interpreted master's (master.py): ``start`` (blocks started,
initial states), the ``initialize`` passes at t0, ``stop``, the names in a ``NonFiniteError``.
The loop runs in chunks of grid steps; after each chunk its step rows (logged values and metric
samples) go to the recorder (``record_rows``), which feeds the metrics, so memory stays flat, a
progress bar moves and Ctrl-C, SIGTERM and SIGHUP (seen between chunks) leave complete files. A kernel that reports a status
is re-run as the block's Python method on the same values: an ``accept`` that needs Python
(a growing history) resumes the loop after it, any other raises the block's own error.
If numba cannot compile the diagram, the run continues interpreted and says why.
"""
from __future__ import annotations

import signal
import threading

import numpy as np

from fmuloop.blocks.kernels import KERNEL_VIEWS
from fmuloop.errors import SolverError
from fmuloop.runner.engine.compiled import codegen
from fmuloop.runner.engine.compiled.loop_data import fold_loop_stats, loop_failure, loops_data
from fmuloop.runner.engine.compiled.numba_internals import entry_point
from fmuloop.runner.engine.compiled.support import value_offset
from fmuloop.runner.engine.master import Master
from fmuloop.runner.engine.solvers.registry import FIXED
from fmuloop.runner.results.atomic import STOP_SIGNALS

#: grid steps per call of the compiled loop (rows handed back at once)
CHUNK = 2000


class CompiledMaster(Master):
    """``Master`` with the step loop compiled. ``recorder`` (set, like ``on_record``, before
    ``run``) gets the step rows in chunks; ``on_record`` serves only a fallback to the
    interpreted loop. The machine code is built or loaded at ``run`` (so
    ``validate``, which only starts the blocks, compiles nothing)."""

    def __init__(self, plan, **kwargs):
        super().__init__(plan, **kwargs)
        self.recorder = None
        self._chunk = None
        self.fallback: str | None = None
        self.info: dict = {"backend": "compiled"}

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
        import numba

        plan = self.plan
        solver = FIXED[self._solver_name]
        S = len(solver.B)
        A = np.zeros((S, S))
        for i, row in enumerate(solver.A):
            A[i, :len(row)] = row
        self._src = codegen.generate(plan)
        rec = self.recorder
        views = list(rec.views) + list(rec.samples) if rec is not None else []
        idx = np.array([value_offset(plan.values, v) + j for v in views
                        for j in range(v.size)], dtype=np.int64)
        nx = plan.X.size
        periods = np.array([max(1, s.period_steps) for s in plan.slots], dtype=np.int64)
        self._buf = np.zeros((CHUNK, 1 + idx.size))
        self._loops = loops_data(plan, self.loops)
        self._static = (plan.values, plan.DX, np.zeros(max(1, self._src.nzeros)), plan.X,
                        np.zeros(nx), np.zeros((S, nx)), idx, self._buf, periods, A,
                        np.array(solver.B, dtype=float), np.array(solver.C, dtype=float),
                        self._loops)
        blocks = self._blocks()
        sig = str(numba.typeof(blocks)) + "|" + "|".join(str(numba.typeof(a))
                                                          for a in self._static)
        key = structure_key(self._src.text, code_digest(self._src.kernels), sig)
        with loop_options():
            loaded = load_or_build(key, self._src.text,
                                   lambda fn: self._call(fn, 1, 0, -1, blocks))
        self._chunk = loaded.chunk
        self.info = {"backend": "compiled", "cache": "built" if loaded.built else "loaded",
                     "prepare_s": round(loaded.seconds, 3), "key": key[:16]}

    def _blocks(self) -> tuple:
        """The per-block data of the loop: the kernels' (p, w) (the views are carved out of
        the buffers by the generated code)."""
        return tuple(tuple(s.blk.kernel_args()) for s in self.plan.slots)

    def _call(self, fn, n, n_end, resume, blocks):
        return fn(n, n_end, resume, self.t0, self.h, self.N, blocks, *self._static)

    def _entry(self, blocks):
        """The machine code's entry point for the types of these arguments, or the dispatcher
        if it has none: a call through numba's dispatcher types every argument again (the
        nested tuples of a large diagram, once per chunk), the entry point only unboxes
        them."""
        fn = self._chunk
        args = (0, 0, -1, self.t0, self.h, self.N, blocks, *self._static)
        return entry_point(fn, args)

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
        self._initialize(t0)
        blocks = self._blocks()
        chunk = self._entry(blocks)
        n, resume = 0, -1
        while True:
            first = n if resume < 0 else n + 1
            n, rows, status, which, t = self._call(chunk, n, min(first + CHUNK - 1, N),
                                                   resume, blocks)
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
            self.n, self.t = n, t0 + n * h
            if status == codegen.NONFINITE:
                self._raise_nonfinite(self.t)
            if status == codegen.LOOPFAIL:
                raise loop_failure(self.plan.loops[which], self._loops[which], t,
                                   self.loops.tolerance)
            if status == codegen.SERVICE:              # the block's Python accept, then on
                s = self.plan.slots[self._src.accepting[which]]
                s.blk.accept(self.t, s.x, s.u)
                blocks, resume = self._blocks(), which + 1
                chunk = self._entry(blocks)
                continue
            self._failed(self._src.sites[which], t)

    def _emit(self, first: int, rows: int) -> None:
        """Hand rows ``first ..`` of the chunk buffer to the recorder."""
        if self.recorder is not None:
            buf = self._buf[:rows]
            self.recorder.record_rows(first, buf[:, 0], buf[:, 1:])

    def _failed(self, site: codegen.Site, t: float) -> None:
        """Re-run the failed call as the block's Python method (it raises its error)."""
        s = self.plan.slots[site.slot]
        getattr(s.blk, site.method)(t, *(getattr(s, v) for v in KERNEL_VIEWS[site.method]))
        raise SolverError(f"block {s.name!r}: its compiled {site.method} kernel reported a "
                          f"failure at t = {t:.6g} s that its Python method does not")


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
