"""One run of a diagram: compile, record, integrate, publish results.

``RunSession`` takes the ``Compiled`` diagram (compile.py: blocks, plan, master, log columns,
metric specs, plots) and adds the ``Recorder`` and the ``Metrics``. Whatever happens, blocks are
stopped (FMU instances freed) and every published file is complete: signals up to the last good
step, the metrics over what was run, the resolved diagram and the versions that made it.

A diagram with a block that runs native code from elsewhere (its class says
``foreign_code = True``, as the ``fmu`` block's does), or a run with a wall-clock limit
(``simulation.wall_timeout``, ``timeout=``), is *supervised* (supervise.py): the compiled
diagram is run by a forked child that a parent watches, so a crash or a hang inside an FMU still
publishes what was flushed, with status ``crashed`` / ``timeout``.
``supervise=True/False`` forces it either way.

A run of zero steps (``stop_time == start_time``, e.g. ``--set simulation.stop_time=0``) builds,
checks and starts everything and simulates nothing: it writes the resolved diagram, a
``signals.csv`` with its header only, null metrics and ``run.json``, and no plots. It refuses
exactly what ``fmuloop validate`` refuses.
"""
from __future__ import annotations

import contextlib
import functools
import json
import platform
import time
from importlib import metadata
from pathlib import Path

from fmuloop.errors import DiagramError, FmuloopError, OutputError
from fmuloop.runner.app.compile import Compiled, checked_plots, compile_diagram
from fmuloop.runner.app.result import RunResult
from fmuloop.runner.app.supervise import Supervisor, foreign_blocks
from fmuloop.runner.engine.master import Interrupted
from fmuloop.runner.engine.progress import Progress
from fmuloop.runner.frontend.diagram import Diagram
from fmuloop.runner.frontend.loader import dump_text
from fmuloop.runner.results.metrics import Metrics
from fmuloop.runner.app.stop_signals import how_interrupted, stop_signals
from fmuloop.runner.results.atomic import sigint_deferred
from fmuloop.runner.results.recorder import (Recorder, publish_partial, write_json_atomic,
                                             write_text_atomic)
from fmuloop.runner.results.run_folder import run_folder, wrote


def versions() -> dict[str, str]:
    """Python, platform and package versions for ``run.json`` (a fresh dict each call)."""
    return dict(_versions())


@functools.cache
def _versions() -> dict[str, str]:
    # read once per process: reading the package metadata is slow, every run of a sweep worker
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for pkg in ("fmuloop", "numpy", "scipy", "fmpy", "pydantic", "sympy", "matplotlib"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            pass
    return out


def _termination(master) -> dict | None:
    """What ended the run early at a block's request: {t, block, message} (None if nothing)."""
    req = master.terminated
    return None if req is None else {"t": req.t, "block": req.block, "message": req.message}


def end_of(rec: Recorder, master) -> tuple[float, int]:
    """(time, step index) of the last step whose row was published: where the files end."""
    if rec.last_t is None:
        return master.t0, 0
    return rec.last_t, rec.last_step


def interrupted(err: BaseException, t_end: float) -> Interrupted:
    """The ``Interrupted`` error of a run stopped by Ctrl-C or a stop signal at ``t_end``."""
    failure = Interrupted(f"interrupted{how_interrupted(err)} at t = {t_end:.6g} s; results up "
                          "to there were written")
    failure.__cause__ = err
    return failure


def _output_error(out, err: OSError) -> OutputError:
    return OutputError(f"cannot write results to {out}: {err.strerror or err}")


def run_diagram(d: Diagram, out_dir: str | Path | None = None, progress: bool = False,
                plots: bool = True, profile: bool = False, *, timeout: float | None = None,
                supervise: bool | None = None, existing: str = "replace") -> RunResult:
    """Compile and run ``d``; write results to ``out_dir`` (if given) and return them.
    ``plots`` checks the diagram's ``plots:`` and draws them into ``out_dir`` (without it,
    a problem with them is ``RunResult.figures()``'s, not the run's); ``plots=False`` leaves
    them unchecked. ``profile``: time every block and solver stage (interpreted), see
    ``RunResult.profile``. ``timeout`` (s of wall time) overrides ``simulation.wall_timeout``;
    ``supervise`` None supervises diagrams with FMU blocks and runs with a timeout (module
    docstring). The run owns ``out_dir`` while it runs (``run_folder``; ``existing``: what
    to do with the results of an earlier run there, ``replace`` or ``refuse``)."""
    return RunSession(d, out_dir, progress=progress, plots=plots, profile=profile,
                      timeout=timeout, supervise=supervise, existing=existing).run()


def _backend_info(master) -> dict:
    return dict(getattr(master, "info", None) or {"backend": "interpreted"})


class RunSession:
    def __init__(self, d: Diagram, out_dir=None, progress: bool = False, plots: bool = True,
                 profile: bool = False, *, timeout: float | None = None,
                 supervise: bool | None = None, existing: str = "replace"):
        self.d = d
        self.out = Path(out_dir) if out_dir is not None else None
        self.progress = progress
        self.plots = plots
        self.profile = profile
        self.notes: list[str] = []
        self.timeout = d.spec.simulation.wall_timeout if timeout is None else float(timeout)
        self.supervise = supervise
        self.existing = existing

    # -------------------------------------------------------------- run
    def run(self) -> RunResult:
        with stop_signals(), compile_diagram(self.d, plots=self.plots and self.out is not None,
                                             profile=self.profile) as c:
            self.notes += c.notes
            folder = run_folder(self.out, self.existing) if self.out is not None else None
            with folder or contextlib.nullcontext():
                if folder is not None:
                    self.notes += folder.notes
                try:
                    self._prepare_outputs()
                    supervise = self.supervise
                    if supervise is None:
                        supervise = bool(foreign_blocks(c)) or self.timeout is not None
                    if supervise:
                        return Supervisor(self, c).run()
                    return self.run_compiled(c)
                except KeyboardInterrupt as err:     # before the recorder, or right after
                    raise self._stopped_outside_the_loop(c, err) from err

    def _stopped_outside_the_loop(self, c: Compiled, err: BaseException) -> Interrupted:
        """Ctrl-C or a stop signal outside the time loop: before the first step nothing was
        published, so the files of a run of no step are (header-only signals, null metrics,
        run.json ``interrupted``); after the run published, its files stay as they are."""
        t = self.d.spec.simulation.start_time
        if self.out is None:
            return interrupted(err, t)
        with sigint_deferred():
            try:
                info = json.loads((self.out / "run.json").read_text("utf-8"))
                return interrupted(err, float(info["t_end"]))
            except (OSError, ValueError, KeyError, TypeError):
                pass
            failure = interrupted(err, t)
            if not (self.out / "diagram.resolved.yaml").exists():
                self._write_resolved()
            paths, _, _ = publish_partial(self.out, c.columns)
            wrote(*paths.values(),
                  write_json_atomic(self.out / "metrics.json",
                                    Metrics(c.metric_specs).results()),
                  self.write_run_info("interrupted", t, 0, 0.0, message=str(failure),
                                      metrics_partial=True, metrics_up_to_t=None))
        return failure

    def run_compiled(self, c: Compiled, heartbeat=None, rows=None) -> RunResult:
        """Record, integrate and publish the compiled diagram ``c`` in this process.
        ``heartbeat`` (supervise.py) hears of every flush of the signals and of the published
        files; ``rows`` is the recorder's chunk (``StepRows``, shared with the supervisor)."""
        metrics = Metrics(c.metric_specs)
        rec = None
        try:
            with sigint_deferred():      # a recorder whose files exist is closed in finally
                rec = self._recorder(c, metrics, heartbeat, rows)
            master = c.master
            master.on_record = rec.record        # every step's row: the log and the metrics
            master.recorder = rec                # the compiled loop's sink
            failure, wall = self._integrate(c)
            if getattr(master, "fallback", None):
                self.notes.append(f"backend compiled: {master.fallback}; ran interpreted")
            self.notes += getattr(master, "notes", list)()
            with sigint_deferred():
                failure, files = self._publish(rec, metrics, master, failure, wall)
                wrote(*files)
            if heartbeat is not None:
                heartbeat.published(files)
            if failure is not None:
                if isinstance(failure, FmuloopError) and self.out is not None:
                    failure.args = (str(failure) + f" [partial results in {self.out}]",)
                raise failure
            t_end, steps = end_of(rec, master)
            result = RunResult(rec.arrays, metrics.results(), self.out, files, wall,
                               steps, t_end, master.events, self.notes,
                               terminated=_termination(master),
                               backend=_backend_info(master),
                               profile=getattr(master, "profile", None),
                               solve=master.solve_info(),
                               columns=list(c.columns), plots=self._figure_plots(c))
            try:
                if result.profile is not None and self.out is not None:
                    from fmuloop.runner.results.profile_report import draw_profile
                    files.append(draw_profile(result.profile, self.out / "profile.png"))
                files += self._plots(c, result)
            except KeyboardInterrupt as err:   # signals, metrics and run.json are complete
                self._interrupted_drawing(err, t_end)
            finally:
                wrote(*files)
            return result
        finally:
            if rec is not None and not rec.closed:
                rec.close(ok=False)

    def _interrupted_drawing(self, err: BaseException, t_end: float) -> None:
        """Ctrl-C or a stop signal while the plots were drawn: run.json says ``interrupted``
        (the plots drawn so far are complete files); raise ``Interrupted``."""
        failure = Interrupted(f"interrupted{how_interrupted(err)} while drawing the plots; "
                              f"signals and metrics up to t = {t_end:.6g} s were written")
        with sigint_deferred():
            path = self.out / "run.json"
            try:
                info = json.loads(path.read_text(encoding="utf-8"))
                info.update(status="interrupted", message=str(failure))
                write_json_atomic(path, info)
            except (OSError, ValueError):
                pass
        raise failure from err

    def _figure_plots(self, c: Compiled) -> list[dict] | DiagramError | None:
        """The checked ``plots:`` for ``RunResult.figures()``: those of the compile step when
        they were drawn into the output folder; in memory, checked now, a problem kept."""
        if not self.plots:
            return None
        if self.out is not None:
            return c.plots
        try:
            return checked_plots(self.d, c.columns, self.notes)
        except DiagramError as err:
            return err

    def _plots(self, c: Compiled, result: RunResult) -> list[Path]:
        if not (self.plots and self.out is not None and c.plots):
            return []
        if c.master.N == 0:
            self.notes.append("a run of zero steps (stop_time = start_time) draws no plots")
            return []
        from fmuloop.runner.results.plots import make_plots, signal_lookup
        return make_plots(c.plots, result.t, signal_lookup(c.columns, result.signals),
                          self.out)

    def _prepare_outputs(self) -> None:
        """Write the resolved diagram into the output folder (made and owned by then)."""
        try:
            if self.out is not None:
                self._write_resolved()
        except OutputError:
            raise
        except OSError as err:
            raise _output_error(self.out, err) from err

    def _recorder(self, c: Compiled, metrics: Metrics, heartbeat, rows) -> Recorder:
        """The recorder of the log columns and the metric samples (it feeds ``metrics``);
        ``heartbeat`` hears of its flushes."""
        sim = self.d.spec.simulation

        def on_flush(rec):
            heartbeat.flushed(rec, metrics)
        try:
            rec = Recorder(self.out, c.columns, c.views, log_interval=sim.log_interval,
                           fmt=sim.format, on_flush=None if heartbeat is None else on_flush,
                           samples=metrics.sample_views(), on_samples=metrics.record_rows,
                           rows=rows)
        except OutputError:
            raise
        except OSError as err:
            raise _output_error(self.out, err) from err
        return rec

    def _integrate(self, c: Compiled) -> tuple[BaseException | None, float]:
        """Start the blocks, run the master (not at all for zero steps), stop the blocks;
        return the failure (if any) and the wall time. Blocks are always stopped."""
        sim, master = self.d.spec.simulation, c.master
        prog = Progress(sim.start_time, sim.stop_time, enabled=self.progress)
        master.progress = prog if self.progress else None
        failure: BaseException | None = None
        wall = time.perf_counter()
        try:
            c.start()
            if master.N > 0:
                master.run()
        except KeyboardInterrupt as err:
            failure = err                   # Interrupted once the last step is known
        except OSError as err:
            failure = err if isinstance(err, FmuloopError) else OutputError(
                f"writing results to {self.out} failed at t = {master.t:.6g} s: {err}")
            failure.__cause__ = err
        except BaseException as err:
            failure = err
        finally:
            wall = time.perf_counter() - wall
            prog.close()
            try:
                c.stop()
            except BaseException as err:
                failure = failure or err
        return failure, wall

    def _publish(self, rec, metrics, master, failure, wall
                 ) -> tuple[BaseException | None, list[Path]]:
        """Close the signal file and write metrics.json and run.json (also after a failure:
        everything up to the last step whose row reached the file; the metrics, run.json's
        end time and the signals agree on it). Return the failure (an interrupt becomes
        ``Interrupted``, naming that step) and the files."""
        files = []
        try:
            try:
                rec.close(ok=failure is None)
            except OSError:
                if failure is None:
                    raise
            finally:
                wrote(*rec.paths.values())
            t_end, steps = end_of(rec, master)
            if isinstance(failure, KeyboardInterrupt):
                failure = interrupted(failure, t_end)
            if self.out is None:
                return failure, files
            files.append(write_json_atomic(self.out / "metrics.json", metrics.results()))
            term = _termination(master)
            status, more = ("terminated", {"terminated": term}) if term else ("ok", {})
            if failure is not None:         # the metrics cover the run up to its last step
                status = "interrupted" if isinstance(failure, Interrupted) else \
                    f"failed: {failure}"
                more = {"message": str(failure), "metrics_partial": True,
                        "metrics_up_to_t": t_end}
            files.append(self.write_run_info(status, t_end, steps, wall, master.events,
                                             backend=_backend_info(master),
                                             **master.solve_info(), **more))
        except OSError as err:
            if failure is not None:         # report the first problem, the run's own
                return failure, files
            if isinstance(err, OutputError):
                raise
            raise _output_error(self.out, err) from err
        return failure, files

    def write_run_info(self, status: str, t_end: float, steps: int, wall: float,
                       events=(), **extra) -> Path:
        """Write ``run.json``: status, end time, steps, wall time, events, versions, the
        diagram file, then ``extra`` (a supervised run's crash details)."""
        info = {"status": status, "t_end": t_end, "steps": steps, "wall_time_s": wall,
                "events": [{"t": te, "kind": k} for te, k in events],
                "versions": versions(), "diagram": self.d.file, **extra}
        path = write_json_atomic(self.out / "run.json", info)
        wrote(path)
        return path

    def _write_resolved(self) -> None:
        d = self.d
        text = (f"# resolved diagram of {d.file or '<dict>'} (after --set overrides)\n"
                + dump_text(d.data))
        wrote(write_text_atomic(self.out / "diagram.resolved.yaml", text))
