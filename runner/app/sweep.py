"""Parameter sweeps: a grid and/or a list of variants of one diagram, run in parallel.

A sweep file (YAML) names diagram values by their path from the diagram's root, exactly like
``--set``::

    grid:                                    # cartesian product, first key outermost
      blocks.noise.params.snr_db: [60, 50, 40, 30]
      simulation.seed: [1, 2, 3]
    variants:                                # optional list; each variant x the grid
      - {blocks.dnn.params.adapt: true}
      - {blocks.dnn.params.adapt: false}
    metrics: [rms_steady.dnn, rms_steady.xian]   # optional: summary columns (default: all)

A variant may also carry the reserved keys ``label`` (its row name) and ``diagram`` (a diagram
file, relative to the sweep file, run for this variant instead of the command's DIAGRAM: a
baseline that ``extends:`` it), and ``table:`` prints the summary in a paper's layout::

    table:
      title: "Table 5-1: steady-state RMS error (deg) and torque (N m)"
      columns: {"error link 1 (deg)": "ss_rms_error[0]", "torque link 1 (N m)": ss_rms_torque[0]}
      reference: {PID: [0.4538, 6.5805]}        # published numbers per row label
      reference_label: paper
      digits: 4

``load_sweep`` checks the file's structure, ``check_variants`` loads and builds every variant
in this process before anything is launched (errors name the sweep file and line), and
``run_sweep`` runs them on local processes (``ProcessPoolExecutor``) or on a Dask cluster. A
worker gets only picklable inputs (diagram path, ``--set`` strings, output folder) and returns a
plain dict, so a failing variant is a row of the summary, not an abort.
"""
from __future__ import annotations

import difflib
import os
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

from fmuloop.errors import DiagramError, FmuloopError
from fmuloop.output_folder import owner_of
from fmuloop.runner.frontend.loader import override_text, yaml_text
from fmuloop.runner.app.sweep_file import (SWEEP_KEYS, TABLE_KEYS, VARIANT_KEYS, Sweep,
                                           TableSpec, Variant, describe_variant, load_sweep)
from fmuloop.runner.app.sweep_summary import (format_summary, format_table, summary_columns,
                                              write_summary)
from fmuloop.runner.app.sweep_workers import (DASK_HINT, _outcome, completed_run, open_pool,
                                              run_variant)

__all__ = ["DASK_HINT", "SWEEP_KEYS", "Sweep", "TABLE_KEYS", "TableSpec", "VARIANT_KEYS",
           "Variant", "check_variant", "check_variants", "format_summary", "format_table",
           "load_sweep", "run_sweep", "run_variant", "summary_columns", "warm_compiled",
           "write_summary"]


def _load_and_build(diagram: str, overrides: list[str], plots: bool = False):
    """Load and check one variant as ``fmuloop validate`` does (compile, start, stop); return
    it and the number of values of each of its metrics (``{name: width}``)."""
    from fmuloop.runner.app.compile import check_diagram
    from fmuloop.runner.frontend.diagram import load_diagram
    from fmuloop.runner.results.metrics import result_width

    d = load_diagram(diagram, overrides)
    c = check_diagram(d, plots)
    return d, {m.name: result_width(m.kind, m.signal.size) for m in c.metric_specs}


def _blame(key: str, value: Any, err: FmuloopError) -> str:
    """``key = value: <the error>``, without the ``--set key:`` prefix of an override error."""
    text = str(err)
    for prefix in (f"--set {key}: ", "--set "):
        if text.startswith(prefix):
            text = text[len(prefix):]
            break
    return f"{key} = {yaml_text(value)}: {text}"


def check_variants(sweep: Sweep, diagram: str, overrides: list[str],
                   plots: bool = False) -> tuple[Any, list[str]]:
    """Load and check the diagram with ``overrides`` and then every variant (their plots too
    when ``plots``: the sweep draws them); return the base diagram and the metric names of the
    summary. A variant that cannot be loaded or checked raises ``DiagramError`` at the sweep
    file's line of the value to blame (or of the variant when only the combination fails)."""
    base, _ = _load_and_build(diagram, overrides, plots)
    known = list(base.spec.metrics)
    for i, name in enumerate(sweep.metrics or []):
        if name not in known:
            close = difflib.get_close_matches(name, known, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise sweep.lines.error(("metrics", i), f"metrics: {name!r} is not a metric of "
                                    f"{diagram}{hint}; its metrics: {', '.join(known) or 'none'}")
    single: dict[tuple[str, str], FmuloopError | None] = {}
    for v in sweep.variants:
        d, widths = check_variant(v, sweep.file, diagram, overrides, plots, single)
        missing = [m for m in (sweep.metrics or known) if m not in d.spec.metrics]
        if missing:
            raise DiagramError(f"variant {v.name} ({describe_variant(v) or v.diagram or diagram}) "
                               f"has no metric {', '.join(missing)}", sweep.file, v.line)
        if sweep.table is not None:
            _check_table_columns(sweep, v, d, widths)
    return base, list(sweep.metrics or known)


def check_variant(v: Variant, file: str, diagram: str, overrides: list[str],
                  plots: bool = False, single: dict | None = None) -> tuple[Any, dict]:
    """Load and check one variant (``diagram`` unless it has its own, ``overrides`` first);
    return it and its metric widths. An error is a ``DiagramError`` at the line of ``file``
    (the sweep file, or the tune file of inline scenarios) of the value to blame, or of the
    variant when only the combination fails. ``single`` caches each value's check alone."""
    single = {} if single is None else single
    vd = v.diagram or diagram
    try:
        return _load_and_build(vd, overrides + v.overrides(), plots)
    except FmuloopError as err:
        for key, value in v.values.items():
            text = override_text(key, value)
            if (vd, text) not in single:
                try:
                    _load_and_build(vd, overrides + [text], plots)
                    single[(vd, text)] = None
                except FmuloopError as err1:
                    single[(vd, text)] = err1
            if single[(vd, text)] is not None:
                raise DiagramError(_blame(key, value, single[(vd, text)]), file,
                                   v.lines[key]) from single[(vd, text)]
        raise DiagramError(f"variant {v.name} ({describe_variant(v) or vd}): {err}", file,
                           v.line) from err


def _check_table_columns(sweep: Sweep, v: Variant, d: Any, widths: dict[str, int]) -> None:
    """Every ``table.columns`` entry names a metric of the variant and a component it has."""
    for head, m, i in sweep.table.columns:
        line = sweep.table.lines[head]
        if m not in widths:
            close = difflib.get_close_matches(m, list(widths), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise DiagramError(f"table.columns: {head!r}: {m!r} is not a metric of "
                               f"{d.file}{hint}", sweep.file, line)
        if i is not None and i >= widths[m]:
            raise DiagramError(f"table.columns: {head!r}: {m}[{i}] is out of range: metric "
                               f"{m!r} of {d.file} has {widths[m]} value(s)", sweep.file, line)


def warm_compiled(diagram: str, overrides: list[str]) -> None:
    """With the compiled backend, build or load the step loop of the first variant in this
    process (one grid step, nothing written), and the compiled CSV writer
    (``results/fast_rows.py``), before the local workers fork: they inherit both instead of
    each loading them from the cache (or waiting while one compiles them). A variant
    that fails here fails again, with its error, in the worker that runs it."""
    from fmuloop.runner.app.api import load_diagram, run_diagram
    from fmuloop.runner.results.signal_files import warm_up_fast_rows

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")          # check_variants already reported them
            sim = load_diagram(diagram, overrides).spec.simulation
            if sim.backend == "compiled" and sim.stop_time > sim.start_time:
                one = f"simulation.stop_time={sim.start_time + sim.step!r}"
                run_diagram(load_diagram(diagram, [*overrides, one]), out_dir=None,
                            plots=False)
                if "numba" in sys.modules:            # it did compile: the CSV writer too
                    warm_up_fast_rows()
    except Exception:  # noqa: BLE001 -- reported by the worker that runs the variant
        pass


def run_sweep(sweep: Sweep, diagram: str, overrides: list[str], out: Path, *,
              workers: int | None = None, scheduler: str | None = None, plots: bool = False,
              on_result: Callable[[Variant, dict], None] | None = None, resume: bool = True,
              timeout: float | None = None, retries: int = 1,
              on_retry: Callable[[Variant, int], None] | None = None
              ) -> tuple[list[dict], bool]:
    """Run every variant (``overrides`` first, then its sweep values) into ``out/<name>/``.
    Return one row per variant (``variant, values, metrics, status, message``) and whether
    the sweep was interrupted; rows of variants that never ran have status ``cancelled``.
    With ``resume``, a variant whose folder already holds a finished run of the same
    resolved diagram is not run again (its stored metrics are used; ``resumed`` is set): a
    variant that crashed or timed out has not finished and runs again. ``timeout`` limits each
    variant's wall time; a variant whose worker died runs again at most ``retries`` times
    (sweep_workers.py), ``on_retry(variant, times)`` saying so. Every variant folder is
    recorded in the manifest of the output folder (``fmuloop.output_folder``) as it ends."""
    from fmuloop.runner.app.api import load_diagram

    remote = scheduler is not None
    opath = out.resolve() if remote else out

    def where(v: Variant) -> str:
        path = v.diagram or diagram
        return os.path.abspath(path) if remote else path
    results: dict[int, dict] = {}

    folder = owner_of(out)

    def done(i: int, r: dict) -> None:
        results[i] = r
        run_dir = out / sweep.variants[i].name
        if folder is not None and run_dir.is_dir() and not run_dir.is_symlink():
            folder.wrote(run_dir)
        if on_retry is not None and r.get("retried"):       # on Dask: counted by the task
            on_retry(sweep.variants[i], r["retried"])
        if on_result is not None:
            on_result(sweep.variants[i], r)

    tasks = []
    for v in sweep.variants:
        args = (where(v), overrides + v.overrides(), str(opath / v.name), plots, timeout)
        prior = completed_run(args[2], lambda a=args: load_diagram(a[0], a[1]).data) \
            if resume else None
        if prior is not None:
            done(v.index, prior)
        else:
            tasks.append((v.index, args))
    interrupted = False
    if tasks:
        if scheduler is None:
            warm_compiled(*tasks[0][1][:2])
        with open_pool(workers, scheduler, len(tasks), retries) as pool:
            if on_retry is not None:
                pool.on_retry = lambda i, times: on_retry(sweep.variants[i], times)
            interrupted = pool.run(tasks, done)
    rows = []
    for v in sweep.variants:
        r = results.get(v.index) or _outcome("cancelled", "not started (Ctrl-C)")
        rows.append({"variant": v.name, "label": v.row_name() if v.label is not None else None,
                     "label_key": v.label,
                     "values": dict(v.values),
                     "metrics": r["metrics"], "status": r["status"], "message": r["message"]})
    return rows, interrupted


# --------------------------------------------------------------------------- summary
