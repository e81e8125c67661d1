"""Where sweep variants (and tune evaluations) run: one worker function (``run_variant``) and
two pools that drive it, ``LocalPool`` (``ProcessPoolExecutor`` over ``fork``) and ``DaskPool``
(a Dask cluster), each kept open for any number of batches (``open_pool``). Workers get only
picklable inputs and return plain dicts; Ctrl-C reaches running workers and cancels pending
ones. ``completed_run`` recognises a variant that already finished in its folder (resumable
sweeps).

A variant whose FMU crashes or hangs does not take its worker down: its run is supervised
(supervise.py) and ends as a ``crashed`` / ``timeout`` outcome. A worker that dies anyway
(killed from outside, out of memory) is reported for the tasks it was running, which run again
at most ``retries`` times: ``LocalPool`` rebuilds its broken executor and counts in the parent;
on Dask the scheduler reschedules the task and ``run_variant`` counts its attempts in a marker
file of the variant's folder (``.attempts.json``, the folder the workers share; a tune's
evaluation, which has no folder, in the scheduler's metadata; worker_deaths.py), refusing to
run once more. A local pool that breaks takes every task in flight with it: those
run again one at a time first, and a death counts against a task only when it was running alone.
"""
from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import traceback
import uuid
import warnings
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from fmuloop.errors import FmuloopError, FmuloopWarning, RunCrashed, RunTimeout
from fmuloop.limits import Limits, current, use
from fmuloop.runner.app.worker_deaths import clear_attempts, count_attempt, died_text

DASK_HINT = ("--scheduler needs Dask's distributed package; install it with: "
             "pip install 'fmuloop[dask]'  (or: pip install 'distributed>=2023.1')")


# --------------------------------------------------------------------------- workers
_RUNNING = False           # a worker is inside run_variant
_STOP = False              # a worker was asked to stop (Ctrl-C)
_PARENT: int | None = None  # a local worker's parent (the sweep or tune)


def _on_sigint(signum, frame):
    """A local worker's SIGINT handler: interrupt the run in progress once (the session then
    publishes its partial results), and refuse runs started later."""
    global _STOP
    first = not _STOP
    _STOP = True
    if _RUNNING and first:
        raise KeyboardInterrupt


def _worker_init(stop_event, parent: int) -> None:
    """Initializer of the local pool: SIGINT and SIGHUP (a closed terminal reaches the whole
    process group) via ``_on_sigint``; SIGTERM ends the worker (the pool's own way of ending
    workers; a stop signal to the sweep reaches them from the parent, as Ctrl-C), and so does
    the death of the parent (killed: SIGKILL leaves it no time to stop them); a thread
    turns the parent's stop event into a SIGINT (the parent may get Ctrl-C alone, e.g. from
    ``kill -INT``)."""
    from fmuloop.runner.app.supervised_child import die_with_parent

    global _PARENT
    _PARENT = parent
    die_with_parent(parent, signal.SIGTERM)
    signal.signal(signal.SIGINT, _on_sigint)
    if hasattr(signal, "SIGHUP") and signal.getsignal(signal.SIGHUP) is not signal.SIG_IGN:
        signal.signal(signal.SIGHUP, _on_sigint)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)

    def watch():
        stop_event.wait()
        os.kill(os.getpid(), signal.SIGINT)
    threading.Thread(target=watch, daemon=True).start()


def _outcome(status: str, message: str | None = None, metrics: dict | None = None,
             wall: float = 0.0) -> dict:
    """What a worker returns for one variant."""
    return {"status": status, "message": message, "metrics": metrics, "wall": wall}


def run_variant(diagram: str, overrides: list[str], out_dir: str | None, plots: bool,
                timeout: float | None = None, attempts: tuple[str, int] | None = None,
                limits: Limits | None = None) -> dict:
    """Run one variant (in a worker); return ``{status, message, metrics, wall}``.
    ``status`` is ``ok`` (also a run a block ended early: ``message`` says so), ``failed`` (a
    ``FmuloopError``, e.g. divergence), ``crashed`` (its process died: a signal, an ``exit()``
    in an FMU, out of memory), ``timeout`` (past ``timeout`` s or ``simulation.wall_timeout``),
    ``interrupted``, ``cancelled`` (asked to stop before it started) or ``error`` (a bug:
    ``message`` holds the traceback). ``attempts = (sweep id, retries)`` counts the starts of
    this variant in its folder and refuses a start past ``retries + 1`` (its workers died, see
    the module docstring). ``limits`` are the caps of the command that started it (a Dask
    worker does not inherit them; a local one does)."""
    if limits is not None:
        with use(limits):
            return run_variant(diagram, overrides, out_dir, plots, timeout, attempts)
    try:
        return _run_counted(diagram, overrides, out_dir, plots, timeout, attempts)
    finally:
        _leave_if_orphaned()


def _leave_if_orphaned() -> None:
    """A local worker whose parent was killed while it ran a variant (its SIGTERM stopped the
    run, which published its files): nothing takes the outcome and the pool's queue would
    keep the worker waiting forever, so it exits."""
    if _PARENT is not None and os.getppid() != _PARENT:
        os._exit(1)


def _run_counted(diagram, overrides, out_dir, plots, timeout, attempts) -> dict:
    """``run_variant`` within its limits: the start counted, the run and its outcome."""
    if _STOP:
        return _outcome("cancelled", "not started (Ctrl-C)")
    retried = 0
    if attempts is not None:
        n = count_attempt(out_dir, attempts[0])
        if n > attempts[1] + 1:
            clear_attempts(out_dir)
            return _orphan(out_dir, died_text(n - 1, attempts[1]))
        retried = n - 1                     # starts after a worker died (said in the row)
    try:
        out = _run_one(diagram, overrides, out_dir, plots, timeout)
    finally:
        if attempts is not None:
            clear_attempts(out_dir)
    if retried:
        out["retried"] = retried
    return out


def _run_one(diagram, overrides, out_dir, plots, timeout) -> dict:
    """``run_variant``'s run and its outcome."""
    global _RUNNING
    from fmuloop.runner.app.api import load_diagram, run_diagram
    from fmuloop.runner.engine.master import Interrupted

    _RUNNING = True
    try:
        with warnings.catch_warnings():     # check_variants already showed them, once
            warnings.simplefilter("ignore", FmuloopWarning)
            res = run_diagram(load_diagram(diagram, overrides), out_dir=out_dir, plots=plots,
                              timeout=timeout)
        term = res.terminated      # a block (an FMU) ended the run early: still a result
        note = None if term is None else terminated_note(term)
        return _outcome("ok", note, res.metrics, res.wall_time)
    except (Interrupted, KeyboardInterrupt) as err:
        return _outcome("interrupted", str(err) or "interrupted")
    except RunCrashed as err:
        return _outcome("crashed", str(err))
    except RunTimeout as err:
        return _outcome("timeout", str(err))
    except FmuloopError as err:
        return _outcome("failed", str(err))
    except Exception:  # noqa: BLE001 -- a bug: its row carries the traceback, the rest go on
        return _outcome("error", traceback.format_exc())
    finally:
        _RUNNING = False


def terminated_note(term: dict) -> str:
    """The message of an ok variant that a block ended early (``RunResult.terminated``)."""
    return f"terminated at t = {term['t']:g} s by {term['block']!r}"


def _orphan(out_dir: str | None, message: str) -> dict:
    """The ``crashed`` outcome of a task whose worker died; what it left in ``out_dir`` (if
    any) is published."""
    if out_dir is not None:
        from fmuloop.runner.app.crash_report import publish_orphan
        publish_orphan(out_dir, message)
    return _outcome("crashed", message)


def _mp_context():
    # fork: the workers inherit the loaded package and cwd; spawn would re-run the
    # ``python -m fmuloop.runner`` main module in each worker.
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("fork" if "fork" in methods else None)


def _result_of(fut) -> dict:
    try:
        return fut.result()
    except BaseException as err:  # noqa: BLE001 -- the worker died (killed, out of memory)
        return _outcome("crashed", f"crashed: the worker process running this variant died "
                                   f"({type(err).__name__}: {err})")


def _worker_died(fut) -> bool:
    return not fut.cancelled() and isinstance(fut.exception(), BrokenProcessPool)


class LocalPool:
    """Local worker processes (``ProcessPoolExecutor`` over ``fork``) kept for several batches
    of tasks (a tune runs one batch per optimiser call). ``run`` keeps at most ``workers``
    tasks in flight, so nothing is queued that Ctrl-C could not cancel. A worker that dies
    breaks the executor: it is rebuilt, the tasks in flight run again alone, and a task that
    dies alone more than ``retries`` times is a ``crashed`` outcome (module docstring)."""

    def __init__(self, workers: int, retries: int = 1):
        self.ctx = _mp_context()
        self.workers, self.retries = workers, retries
        self.stop = self.ctx.Event()
        self.ex = self._executor()
        self.hard = False
        #: ``on_retry(index, deaths)`` when a task runs again after a worker died (deaths 0:
        #: it ran beside the worker that died)
        self.on_retry: Callable[[int, int], None] | None = None

    def _retrying(self, i: int, deaths: int) -> None:
        if self.on_retry is not None:
            self.on_retry(i, deaths)

    def _executor(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(max_workers=self.workers, mp_context=self.ctx,
                                   initializer=_worker_init, initargs=(self.stop, os.getpid()))

    def __enter__(self) -> "LocalPool":
        return self

    def __exit__(self, *exc) -> None:
        self.ex.shutdown(wait=not self.hard, cancel_futures=True)

    def run(self, tasks: list[tuple[int, tuple]], done: Callable) -> bool:
        """Run ``tasks`` (index, run_variant arguments); ``done(index, outcome)`` as each
        finishes. Return True if interrupted (the running tasks stop and report)."""
        todo, running = list(tasks), {}
        suspects: list[tuple[int, tuple]] = []    # in flight when the pool broke: run alone
        deaths: dict[int, int] = {}
        try:
            while todo or running or suspects:
                if suspects and not running:
                    self._submit(running, suspects)
                while not suspects and todo and len(running) < self.workers:
                    if not self._submit(running, todo):
                        break
                if not running:          # broke before anything ran: a new executor
                    self.ex.shutdown(wait=True, cancel_futures=True)
                    self.ex = self._executor()
                    continue
                finished, _ = wait(running, return_when=FIRST_COMPLETED)
                if any(_worker_died(f) for f in finished):
                    self._broken(running, suspects, deaths, done)
                    continue
                for f in finished:
                    done(running.pop(f)[0], _result_of(f))
        except KeyboardInterrupt:
            self.stop.set()
            try:                     # the running variants stop and publish what they have
                while running:
                    finished, _ = wait(running, return_when=FIRST_COMPLETED)
                    for f in finished:
                        done(running.pop(f)[0], _result_of(f))
            except KeyboardInterrupt:    # a second Ctrl-C: stop waiting
                self.hard = True
                for i, _ in running.values():
                    done(i, _outcome("interrupted", "interrupted (not waited for)"))
            return True
        return False

    def _submit(self, running: dict, queue: list) -> bool:
        """Start the first task of ``queue``; False (the task left first in ``queue``, never
        started) if the executor broke since the last wait: a worker died, and its future
        says so at the next wait (``_broken``)."""
        i, args = queue[0]
        try:
            running[self.ex.submit(run_variant, *args)] = (i, args)
        except BrokenProcessPool:
            return False
        queue.pop(0)
        return True

    def _broken(self, running: dict, suspects: list, deaths: dict, done: Callable) -> None:
        """A worker died and broke the executor, and every task in flight with it: count a
        death against a task that ran alone (its outcome once past ``retries``), queue the
        others to run alone, and rebuild the executor."""
        alone = len(running) == 1
        for i, args in running.values():
            if not alone:
                suspects.append((i, args))
                self._retrying(i, 0)
                continue
            deaths[i] = deaths.get(i, 0) + 1
            if deaths[i] > self.retries:
                done(i, _orphan(args[2], died_text(deaths[i], self.retries)))
            else:
                suspects.insert(0, (i, args))
                self._retrying(i, deaths[i])
        running.clear()
        # the old workers are gone before their tasks run again (they held the tasks' folders)
        self.ex.shutdown(wait=True, cancel_futures=True)
        self.ex = self._executor()


class DaskPool:
    """The variants' runs on a Dask cluster, one client kept for several batches. The
    scheduler reschedules a task whose worker died; ``run_variant`` counts the starts of a
    task (worker_deaths.py) and refuses one past ``retries + 1`` (and the scheduler gives up
    on its own after ``distributed.scheduler.allowed-failures`` deaths, default 3)."""

    def __init__(self, address: str, retries: int = 1):
        try:
            from distributed import Client
        except ImportError as err:
            raise FmuloopError(DASK_HINT) from err
        try:
            self.client = Client(address, timeout="20s")
        except (OSError, TimeoutError, ValueError) as err:
            raise FmuloopError(f"cannot connect to the Dask scheduler at {address!r}: {err}; "
                               "expected the address a scheduler prints, e.g. "
                               "tcp://10.0.0.5:8786") from err
        self.attempts = (uuid.uuid4().hex, retries)
        self.on_retry = None                 # a rescheduled task says so in its outcome

    def __enter__(self) -> "DaskPool":
        return self

    def __exit__(self, *exc) -> None:
        self.client.close()

    def run(self, tasks: list[tuple[int, tuple]], done: Callable) -> bool:
        from distributed import as_completed

        futs = {}
        try:
            for i, args in tasks:
                futs[self.client.submit(run_variant, *args, attempts=self.attempts,
                                        limits=current(), pure=False)] = i
            for f in as_completed(list(futs)):
                done(futs.pop(f), _result_of(f))
            return False
        except KeyboardInterrupt:
            self.client.cancel(list(futs))
            for i in futs.values():
                done(i, _outcome("cancelled", "cancelled (Ctrl-C)"))
            return True
        finally:
            for _, args in tasks:             # markers of tasks whose last worker died
                clear_attempts(args[2])


def open_pool(workers: int | None, scheduler: str | None, n_tasks: int | None = None,
              retries: int = 1):
    """A ``DaskPool`` for ``scheduler``, else a ``LocalPool`` of ``workers`` processes
    (default: the CPUs, at most ``n_tasks``); a task whose worker died runs again at most
    ``retries`` times."""
    if scheduler is not None:
        return DaskPool(scheduler, retries)
    n = workers or os.cpu_count() or 1
    if n_tasks is not None:
        n = min(n, n_tasks)
    return LocalPool(max(1, n), retries)


# --------------------------------------------------------------------------- resuming
def completed_run(run_dir: str | os.PathLike, data: dict | Callable[[], dict]) -> dict | None:
    """The outcome of a run already in ``run_dir`` (a sweep rerun into the same --out): its
    ``run.json`` says ``ok`` or ``terminated`` (a block ended it early: a finished run, ok in
    the summary, as when it ran) and its ``diagram.resolved.yaml`` is the diagram ``data`` the
    variant would run now; otherwise None (the variant runs again: one that failed, crashed,
    timed out or was interrupted has not finished). ``data`` may be a callable that loads it,
    called only when ``run.json`` says finished (a fresh --out loads no diagram here)."""
    import json
    from pathlib import Path

    import yaml

    d = Path(run_dir)
    try:
        info = json.loads((d / "run.json").read_text(encoding="utf-8"))
        finished = info.get("status") in ("ok", "terminated")
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if not finished:
        return None
    if callable(data):
        data = data()                    # its errors are the caller's, as when given data
    try:
        if yaml.safe_load((d / "diagram.resolved.yaml").read_text(encoding="utf-8")) != data:
            return None
        metrics = json.loads((d / "metrics.json").read_text(encoding="utf-8"))
        term = info.get("terminated")
        note = None if not term else terminated_note(term)
    except (OSError, ValueError, KeyError, TypeError, yaml.YAMLError):
        return None
    r = _outcome("ok", note, metrics, float(info.get("wall_time_s", 0.0)))
    r["resumed"] = True
    return r
