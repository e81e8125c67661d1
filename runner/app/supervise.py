"""Supervised runs: the time loop in a forked child process that the parent watches.

The parent has compiled the diagram (every refusal happens before anything is forked) and
prepared the output folder; then it maps the recorder's chunk of step rows into memory it
shares with the child (``step_rows.StepRows.shared``) and forks. The child records into that
chunk, starts the blocks (FMU instances exist only in the child), runs whatever master the
compiled diagram holds, stops the blocks and publishes exactly as an unsupervised run does
(``RunSession.run_compiled``). Each completed step's row is in the shared chunk as soon as it is
made, and each flush of the chunk leaves its mark beside it (the steps and rows that reached
the file, and the state of the metrics over exactly those steps: ``StepRows.mark``, raw
floats, no pickle and no pipe write per flush). Through a pipe the child reports
``published`` when its files are written, then ``done`` (the result) or ``failed`` (the
exception, which keeps its type). The parent

* forwards Ctrl-C, SIGTERM and SIGHUP (the child stops and publishes, status
  ``interrupted``; a second one kills it),
* stops a run that exceeds its wall-clock limit: SIGTERM (the child stops at its next Python
  bytecode and publishes), then SIGKILL after ``TERM_GRACE_S`` (an FMU call that never
  returns),
* and when the child dies without reporting (a signal such as SIGSEGV, ``exit()`` inside an
  FMU, the out-of-memory killer, SIGKILL on a hang) publishes every step it completed: the
  flushed signals cut to complete rows followed by the rows still in the shared chunk, the
  metrics of its last flush mark continued over those rows, ``run.json`` with the status
  (``crashed`` / ``timeout``), the signal or exit code, the time of the last completed step
  (where the signals and the metrics end), the FMU blocks and the Python stack at the fault
  (faulthandler, through a second pipe). The compiled backend writes its rows into the
  shared chunk in place (``compiled/loop.py``), so a child killed inside one of its loop's
  chunks keeps that chunk's completed steps too. Nothing temporary is left: the child's temporary files (extracted
  FMUs) live in one folder the parent removes, inside the temporary folder of the output
  folder the run owns (``fmuloop.output_folder``: its manifest lists it, so whoever finds a run
  whose supervisor died too removes it: ``crash_report.publish_orphan``, the next run). The
  pipe's protocol is in run_pipe.py, what a dead child's run publishes in crash_report.py.

Why fork the loop and not run the FMUs out of process: one fork per run costs tens of ms of
start-up and nothing per step (the loop is the same code in the same kind of process, writing
its rows where it always does, into memory that happens to be shared; it talks to the parent
only at its end), whereas an FMU server would cost an IPC round trip per FMU call
(several per step) and would not cover other native code (a compiled backend, a library).
"""
from __future__ import annotations

import gc
import json
import os
import pickle
import select
import shutil
import signal
import sys
import tempfile
import time
from pathlib import Path

from fmuloop.errors import FmuloopError, RunCrashed, RunTimeout
from fmuloop.output_folder import owner_of
from fmuloop.runner.app.crash_report import (amend_status, crash_details, describe_exit,
                                             fault_frame, publish_flushed, publish_orphan)
from fmuloop.runner.app.result import RunResult
from fmuloop.runner.app.run_pipe import frames, read_rest
from fmuloop.runner.app.stop_signals import how_interrupted
from fmuloop.runner.app.supervised_child import Terminated, child_main
from fmuloop.runner.engine.master import Interrupted
from fmuloop.runner.results.metrics import Metrics
from fmuloop.runner.results.recorder import CHUNK_STEPS, read_back
from fmuloop.runner.results.step_rows import StepRows

__all__ = ["Supervisor", "TERM_GRACE_S", "Terminated", "foreign_blocks", "publish_orphan"]

#: seconds between SIGTERM and SIGKILL for a run past its wall-clock limit
TERM_GRACE_S = 2.0


_UNREAPED: list[int] = []   # children that reported done and are still exiting


def _reap() -> None:
    """Collect the exit status of finished children that had reported ``done``: the parent
    does not wait for a child's exit (tearing down its memory) once it has its
    result."""
    for pid in list(_UNREAPED):
        try:
            done, _ = os.waitpid(pid, os.WNOHANG)
        except ChildProcessError:
            done = pid
        if done:
            _UNREAPED.remove(pid)


def foreign_blocks(c) -> list[str]:
    """``name (file)`` of every block of the compiled diagram ``c`` that runs foreign native
    code (its class says so: ``foreign_code = True``, e.g. an ``fmu`` block; ``file`` is the
    name of its ``path``, if it has one): a diagram with one is supervised, and a crash names
    them."""
    return [f"{n} ({Path(b.path).name})" if getattr(b, "path", None) else n
            for n, b in c.blocks.items() if getattr(b, "foreign_code", False)]


# ------------------------------------------------------------------ the parent
def uri_verbatim(folder: Path) -> bool:
    """Whether the file: URI of ``folder`` is its path unchanged (no %-escape, RFC 3986). FMI 2
    gives the FMUs extracted below it their resources as that URI (fmuResourceLocation, FMI 2
    section 2.1.7); exporters that do not decode escapes (PythonFMU's) fail to start or crash
    under a folder named "results (v2)", so the child's folder is the system's then."""
    return folder.as_uri() == "file://" + folder.as_posix()


class Supervisor:
    """Runs a compiled diagram in a child process (see the module docstring)."""

    def __init__(self, session, c):
        self.s, self.c = session, c
        sim = c.diagram.spec.simulation
        self.t0_sim, self.h = sim.start_time, sim.step
        self.timeout = session.timeout
        self.fmus = foreign_blocks(c)
        self.rows: StepRows | None = None    # the shared chunk and flush mark (run)
        self.done: dict | None = None
        self.failed: tuple | None = None
        self.published = False
        self.timed_out = False
        self.interrupts = 0
        self.stop: BaseException | None = None   # the first interrupt (Ctrl-C, StopSignal)
        self.killed = False              # the parent sent SIGKILL
        self.start = time.monotonic()    # set again right after the fork

    # -------------------------------------------------------------- run
    def run(self):
        if not hasattr(os, "fork"):
            self.s.notes.append("this platform cannot fork: the run is not supervised (no "
                                "crash protection, no wall_timeout)")
            return self.s.run_compiled(self.c)
        _reap()
        owner = None if self.s.out is None else owner_of(self.s.out)
        where = owner.temp_dir if owner is not None else None   # the system's without one
        if where is not None and not uri_verbatim(where.resolve()):
            where = None                 # the system's too (see uri_verbatim)
        tmp = tempfile.mkdtemp(prefix="child-", dir=where)
        self.rows = StepRows.shared(CHUNK_STEPS, step_width(self.c),
                                    Metrics(self.c.metric_specs).state_size())
        r, w = os.pipe()
        fr, fw = os.pipe()
        sys.stdout.flush()
        sys.stderr.flush()
        parent = os.getpid()
        gc.freeze()                      # the child's collector leaves inherited pages shared
        try:
            pid = os.fork()
        except OSError as err:
            gc.unfreeze()
            for fd in (r, w, fr, fw):
                os.close(fd)
            shutil.rmtree(tmp, ignore_errors=True)
            self.rows.close()
            raise FmuloopError(f"cannot start the process of a supervised run: {err}") from err
        if pid == 0:                     # the child: never returns
            os.close(r)
            os.close(fr)
            child_main(self.s, self.c, self.rows, w, fw, tmp, parent)
        gc.unfreeze()
        os.close(w)
        os.close(fw)
        self.start = time.monotonic()
        try:
            status = self._watch(pid, r)
            fault = read_rest(fr) if status is not None else ""
        finally:
            os.close(r)
            os.close(fr)
            shutil.rmtree(tmp, ignore_errors=True)
        try:
            if status is None:           # done: its exit is collected later
                _UNREAPED.append(pid)
                return self._result()
            return self._outcome(os.waitstatus_to_exitcode(status), fault)
        finally:
            self.rows.close()

    def _watch(self, pid: int, r: int) -> int | None:
        """Read the child's messages until it exits; enforce the deadline, forward Ctrl-C.
        Return its wait status, or None as soon as it reported ``done``."""
        buf, eof = bytearray(), False
        deadline = None if self.timeout is None else self.start + self.timeout
        phase = 0                        # 0 running, 1 SIGTERM sent, 2 SIGKILL sent
        while True:
            try:
                now = time.monotonic()
                if deadline is not None and now >= deadline:
                    if phase == 0:
                        self.timed_out, phase = True, 1
                        _kill(pid, signal.SIGTERM)
                        deadline = now + TERM_GRACE_S
                    else:
                        self.killed, phase, deadline = True, 2, None
                        _kill(pid, signal.SIGKILL)
                    continue
                wait = 0.5 if deadline is None else min(0.5, deadline - now)
                if not eof and select.select([r], [], [], wait)[0]:
                    data = os.read(r, 1 << 20)
                    eof = not data
                    buf += data
                    for msg in frames(buf):
                        if self._take(msg) and phase == 1:
                            deadline = time.monotonic() + TERM_GRACE_S   # time for the plots
                    if self.done is not None:
                        return None
                    if not eof:
                        continue
                # end of the pipe: the child is exiting (wait for it); else poll (a process
                # it started may hold the pipe open after it died)
                done, status = os.waitpid(pid, 0 if eof else os.WNOHANG)
                if done:
                    return status
            except KeyboardInterrupt as err:    # Ctrl-C, SIGTERM, SIGHUP: forwarded as Ctrl-C
                self.interrupts += 1
                self.stop = self.stop or err
                if self.interrupts > 1:
                    self.killed = True
                _kill(pid, signal.SIGKILL if self.interrupts > 1 else signal.SIGINT)

    def _take(self, msg) -> bool:
        """Update what is known from one message; True for ``published``."""
        kind = msg[0]
        if kind == "published":
            self.published = True
            return True
        elif kind == "done":
            self.done = msg[1]
        elif kind == "failed":
            self.failed = msg[1]
        return False

    @property
    def flushed(self) -> dict | None:
        """The child's last flush mark (``StepRows.flushed``): what reached the file."""
        return None if self.rows is None else self.rows.flushed()

    @property
    def t(self) -> float:
        """The time of the child's last flushed step (the start time before one)."""
        mark = self.flushed
        return self.t0_sim if mark is None else mark["t"]

    # -------------------------------------------------------------- outcomes
    def _outcome(self, code: int, fault: str):
        if self.done is not None:
            return self._result()
        if self.failed is not None:
            return self._reraise()
        # the child died without reporting: publish every step it completed
        out = self.s.out
        info = publish_flushed(out, self.c, self.rows, self.flushed) \
            if out is not None and not self.published else {}
        t = info.get("t_end", self.t)
        steps = info.get("steps", 1 if self.flushed else 0)
        where, frame = self._where(t, steps), fault_frame(fault)
        when = f"after t = {t:.6g} s (its last completed step)" if steps else \
            "before its first step"
        if self.timed_out:
            how = (f" (killed: still inside a call {TERM_GRACE_S:g} s after SIGTERM)"
                   if self.killed else "")
            msg = (f"timeout: the run exceeded its wall-clock limit of {self.timeout:g} s "
                   f"(simulation.wall_timeout / --timeout) and was stopped{how} {when}; "
                   f"{where}")
            self._write_status("timeout", msg, code, fault, info)
            raise RunTimeout(msg)
        if self.interrupts:
            msg = (f"interrupted{how_interrupted(self.stop)} {when} (a second interrupt "
                   f"killed the run); results up to there were written")
            self._write_status("interrupted", msg, code, fault, info)
            raise Interrupted(msg)
        how = describe_exit(code, self.killed) + (f" in {frame}" if frame else "")
        msg = f"crashed: the process running the time loop {how} {when}; {where}"
        self._write_status("crashed", msg, code, fault, info)
        raise RunCrashed(msg)

    def _where(self, t: float, steps: int = 1) -> str:
        fmus = f"FMU blocks: {', '.join(self.fmus) or 'none'}"
        if self.s.out is None:
            return f"{fmus}; no output folder, nothing was kept"
        if not steps:
            return f"{fmus}; the (empty) results are in {self.s.out}"
        return f"{fmus}; results up to t = {t:.6g} s in {self.s.out}"

    def _result(self) -> RunResult:
        d = self.done
        self.s.notes[:] = d["notes"]
        if d["data"] is not None:
            data = d["data"]

            def load():
                return data
        else:
            paths = {"csv": self.s.out / "signals.csv"}
            if "npz" in str(self.c.diagram.spec.simulation.format):
                paths["npz"] = self.s.out / "signals.npz"
            columns = self.c.columns

            def load():
                return read_back(paths, columns)
        return RunResult(load, d["metrics"], self.s.out, [Path(f) for f in d["files"]],
                         d["wall"], d["steps"], d["t_end"], d["events"], self.s.notes,
                         terminated=d["terminated"], backend=d["backend"],
                         profile=d["profile"], columns=list(self.c.columns),
                         plots=d["plots"], solve=d["solve"])

    def _reraise(self):
        blob, name, text, tb = self.failed
        err = pickle.loads(blob) if blob is not None else None
        if self.timed_out or self.interrupts:
            info = self._publish_unpublished()
            t = info["t_end"] if info else self._t_published()
        if self.timed_out:
            msg = (f"timeout: the run exceeded its wall-clock limit of {self.timeout:g} s "
                   f"(simulation.wall_timeout / --timeout) and was stopped at t = {t:.6g} "
                   f"s; {self._where(t)}")
            self._settle("timeout", msg, info)
            raise RunTimeout(msg)
        if self.interrupts:
            msg = (f"interrupted{how_interrupted(self.stop)} at t = {t:.6g} s; results up to "
                   "there were written")
            self._settle("interrupted", msg, info)
            raise Interrupted(msg + (f" [partial results in {self.s.out}]"
                                     if self.s.out is not None else "")) from err
        if err is None:
            raise RuntimeError(f"{name}: {text}") from _ChildTraceback(tb)
        if not isinstance(err, FmuloopError):
            err.__cause__ = _ChildTraceback(tb)
        raise err

    def _publish_unpublished(self) -> dict:
        """A child stopped before it published (interrupted while it started): publish what
        it completed, as for a child that died; {} when it had published, or without an
        output folder."""
        if self.published or self.s.out is None:
            return {}
        return publish_flushed(self.s.out, self.c, self.rows, self.flushed)

    def _settle(self, status: str, msg: str, info: dict) -> None:
        """``run.json`` of a stopped child: new after ``_publish_unpublished``, else amended."""
        if not info:
            self._amend(status, msg)
            return
        self.s.write_run_info(status, info["t_end"], info["steps"],
                              time.monotonic() - self.start, (), message=msg,
                              fmu_blocks=self.fmus, **{k: info[k] for k in (
                                  "rows", "metrics_partial", "metrics_up_to_t")})

    def _t_published(self) -> float:
        """The end time of the run.json the child published (else of its last flush)."""
        try:
            return float(json.loads((self.s.out / "run.json").read_text("utf-8"))["t_end"])
        except (OSError, ValueError, KeyError, TypeError):
            return self.t

    def _write_status(self, status: str, msg: str, code: int, fault: str, info: dict) -> None:
        """``run.json`` of a child that died: amended if it had published, else new."""
        if self.s.out is None:
            return
        extra = crash_details(msg, code, fault, self.fmus)
        if self.published:               # the child had written its files: amend them
            self._amend(status, msg, **extra)
            return
        extra.update({k: info[k] for k in ("rows", "metrics_partial", "metrics_up_to_t")})
        self.s.write_run_info(status, info["t_end"], info["steps"],
                              time.monotonic() - self.start, (), **extra)

    def _amend(self, status: str, msg: str, **extra) -> None:
        if self.s.out is not None:
            amend_status(self.s.out, status, msg, self.fmus, self.t, **extra)


def step_width(c) -> int:
    """Values in a step row of the compiled diagram ``c``: the time, the logged columns and
    the metric samples (the layout of the session's recorder)."""
    return 1 + len(c.columns) + sum(v.size for v in Metrics(c.metric_specs).sample_views())


class _ChildTraceback(Exception):
    """The traceback of an exception raised in the child, shown as its cause."""

    def __str__(self) -> str:
        return "\n" + self.args[0]


def _kill(pid: int, sig: int) -> None:
    try:
        os.kill(pid, sig)
    except ProcessLookupError:
        pass


