"""``fmuloop sweep`` and ``fmuloop tune``: the command-line faces of sweep.py and tune.py, the
commands that run a diagram many times on a pool (local processes or a Dask cluster).

    fmuloop sweep DIAGRAM SWEEP [--out DIR] [--workers N] [--scheduler ADDRESS] [--plots] [--fresh]
                  [--backend B] [--timeout S] [--retries N]
    fmuloop tune DIAGRAM TUNE [--out DIR] [--workers N] [--scheduler ADDRESS] [--fresh]
                 [--backend B] [--timeout S] [--retries N]

Also the options these share with ``run``: ``--timeout``, ``--backend`` (``overrides_of``).
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from fmuloop.errors import FmuloopError, one_line
from fmuloop.output_folder import EXISTING, OutputFolder


def positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return n


def positive_float(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        x = 0.0
    if not (x > 0 and x < float("inf")):
        raise argparse.ArgumentTypeError(f"expected a positive number of seconds, got {text!r}")
    return x


def add_backend_option(parser: argparse.ArgumentParser) -> None:
    """``--backend compiled|interpreted``: the same as ``--set simulation.backend=...``
    (read back with ``overrides_of``), so it reaches every run a command starts."""
    parser.add_argument("--backend", choices=("interpreted", "compiled"),
                        help="interpreted (Python) or compiled (numba machine code, cached by "
                             "diagram structure); default: the diagram's simulation.backend")


def overrides_of(a) -> list[str]:
    """The ``--set`` overrides of a parsed command, with ``--backend`` as the last one."""
    extra = [f"simulation.backend={a.backend}"] if getattr(a, "backend", None) else []
    return list(a.overrides) + extra


def backend_line(d) -> str:
    """The backend runs of ``d`` get, and why not compiled (``backends.backend_line``)."""
    from fmuloop.runner.app.backends import backend_line as line
    from fmuloop.runner.app.compile import build
    from fmuloop.runner.engine.master import stop_blocks

    blocks, plan = build(d)
    try:
        return line(plan, d.spec.simulation)
    finally:
        stop_blocks(blocks.values())


def timeout_arg(c: argparse.ArgumentParser, what: str) -> None:
    """``--timeout S`` on ``c`` (run, sweep, tune)."""
    c.add_argument("--timeout", type=positive_float, metavar="S",
                   help=f"wall-clock limit of {what} in seconds (overrides "
                        "simulation.wall_timeout): a run exceeding it is stopped, what it "
                        "computed is published, status timeout")


def _retries_arg(c: argparse.ArgumentParser, what: str) -> None:
    c.add_argument("--retries", type=int, default=1, choices=range(0, 10), metavar="N",
                   help=f"times a{'n' if what[0] in 'aeiou' else ''} {what} whose worker "
                        "process died is run again (0-9, default 1)")


def _pool_args(c: argparse.ArgumentParser, what: str, scheduler_help: str) -> None:
    """The options of a command whose runs (``what``: variant, evaluation) go to a pool."""
    c.add_argument("--workers", "-j", type=positive_int, metavar="N",
                   help="local worker processes (default: the number of CPUs)")
    c.add_argument("--scheduler", metavar="ADDRESS", help=scheduler_help)
    timeout_arg(c, f"each {what}'s run")
    _retries_arg(c, what)
    add_backend_option(c)


def add_parsers(diagram_cmd) -> None:
    """Register ``sweep`` and ``tune`` on the CLI's parser (``diagram_cmd`` adds DIAGRAM and
    --set)."""
    w = diagram_cmd("sweep", "run a grid or list of parameter variants in parallel; one "
                    "summary table")
    w.add_argument("sweep", help="sweep YAML file (grid: / variants: / metrics:)")
    w.add_argument("--out", "-o", help="output folder (default: results/<diagram name>-sweep)")
    _pool_args(w, "variant", "run on the Dask cluster of this scheduler (e.g. "
               "tcp://10.0.0.5:8786) instead of local processes; needs pip install "
               "'fmuloop[dask]' and an output folder the workers share")
    w.add_argument("--plots", action="store_true", help="also write each variant's plots")
    w.add_argument("--fresh", action="store_true", help="run every variant again (by default "
                   "a rerun into the same --out skips variants that finished there)")
    existing_arg(w, "sweep")
    tn = diagram_cmd("tune", "choose parameters by optimisation over runs of the diagram")
    tn.add_argument("tune", help="tune YAML file (parameters: / objective: / optimizer:)")
    tn.add_argument("--out", "-o", help="output folder (default: results/<diagram name>-tune); "
                    "rerunning into the same folder resumes from its history.csv")
    _pool_args(tn, "evaluation", "run the evaluations on the Dask cluster of this scheduler "
               "instead of local processes")
    tn.add_argument("--fresh", action="store_true", help="discard an earlier history in --out")
    existing_arg(tn, "tune")


def failure_text(status: str, message: str | None) -> str:
    """``status: message`` of a failed variant or evaluation on one line (the message alone
    when it starts with its status, as a crash's and a timeout's do)."""
    text = one_line(message or "")
    return text if text.startswith(status + ":") else f"{status}: {text}"


#: the files a sweep writes besides its variants' folders
SWEEP_RESULTS = ("summary.csv", "summary.json", "table.csv", "report.html")
#: the files a tune writes (kept when it starts: its history resumes)
TUNE_RESULTS = ("history.csv", "best.yaml", "convergence.png", "tune.json")


def existing_arg(c: argparse.ArgumentParser, what: str) -> None:
    """``--existing replace|refuse`` on ``c`` (run, sweep, tune)."""
    c.add_argument("--existing", choices=EXISTING, default="replace",
                   help=f"what to do with the results of an earlier {what} in the output "
                        "folder: replace them (default: they are removed before anything is "
                        "written, so the folder never mixes two of them) or refuse to start")


def _notes(folder) -> None:
    """The notes of an output folder or file (a lock taken over) as ``fmuloop: note:`` lines."""
    for note in folder.notes:
        print(f"fmuloop: note: {one_line(note)}", file=sys.stderr)


def sweep(a) -> int:
    """``fmuloop sweep``."""
    from fmuloop.runner.app.sweep import check_variants, load_sweep

    if a.scheduler is not None and a.workers is not None:
        raise FmuloopError("--workers is for local processes; with --scheduler the Dask "
                           "cluster's workers run the variants")
    sweep = load_sweep(a.sweep)
    overrides = overrides_of(a)
    d, metric_names = check_variants(sweep, a.diagram, overrides, plots=a.plots)
    out = Path(a.out) if a.out else Path("results") / f"{d.name}-sweep"
    names = {v.name for v in sweep.variants}
    with OutputFolder(out, "sweep", existing=a.existing, results=SWEEP_RESULTS,
                      keep=lambda n: n in names) as folder:
        _notes(folder)
        for v in sweep.variants:             # a link or a file where a variant's folder goes
            folder.check_subfolder(v.name)
        return _sweep_into(a, sweep, d, overrides, metric_names, out, folder)


def _sweep_into(a, sweep, d, overrides, metric_names, out, folder) -> int:
    from fmuloop.runner.app.sweep import format_summary, format_table, run_sweep, write_summary

    n, count = len(sweep.variants), [0]
    where = f"the Dask cluster at {a.scheduler}" if a.scheduler else \
        f"{min(n, a.workers or os.cpu_count() or 1)} local process(es)"
    print(f"fmuloop: sweep: {n} variant(s) of {d.file} on {where}; backend "
          f"{backend_line(d)}", file=sys.stderr)

    def report(v, r):
        count[0] += 1
        state = f"{r['status']} ({r['wall']:.1f} s)" if r["status"] == "ok" else \
            failure_text(r["status"], r["message"])
        if r.get("resumed"):
            state = f"{r['status']} (finished before in {out / v.name}; not run again)"
        print(f"fmuloop: sweep: [{count[0]}/{n}] {v.name} {state}", file=sys.stderr)

    def retry(v, times):
        if times:
            print(f"fmuloop: sweep: {v.name}: the worker process running it died (killed "
                  f"from outside or out of memory); running it again (retry {times} of "
                  f"{a.retries})", file=sys.stderr)
        else:
            print(f"fmuloop: sweep: {v.name}: a worker process died while it ran (killed "
                  "from outside or out of memory); running it again alone, to tell which "
                  "variant it was", file=sys.stderr)

    rows, interrupted = run_sweep(sweep, a.diagram, overrides, out, workers=a.workers,
                                  scheduler=a.scheduler, plots=a.plots, on_result=report,
                                  resume=not a.fresh, timeout=a.timeout, retries=a.retries,
                                  on_retry=retry)
    files = write_summary(out, rows, sweep.keys, metric_names, sweep.table)
    folder.wrote(*files)
    print(format_table(rows, sweep.table) if sweep.table is not None
          else format_summary(rows, sweep.keys, metric_names))
    failed = [r["variant"] for r in rows if r["status"] != "ok"]
    print(f"summary written to {files[0]} and {files[1].name}; runs in {out}/<variant>/")
    if interrupted:
        print(f"fmuloop: sweep interrupted; {n - len(failed)} of {n} variant(s) finished",
              file=sys.stderr)
        return 130
    if failed:
        print(f"fmuloop: error: {len(failed)} of {n} variant(s) failed: {', '.join(failed)}",
              file=sys.stderr)
        return 1
    return 0


def tune(a) -> int:
    """``fmuloop tune``."""
    from fmuloop.runner.app.tune_file import check_tune, load_tune

    if a.scheduler is not None and a.workers is not None:
        raise FmuloopError("--workers is for local processes; with --scheduler the Dask "
                           "cluster's workers run the evaluations")
    tune = load_tune(a.tune)
    overrides = overrides_of(a)
    base, runs = check_tune(tune, a.diagram, overrides)
    out = Path(a.out) if a.out else Path("results") / f"{base.name}-tune"
    with OutputFolder(out, "tune", existing=a.existing, results=TUNE_RESULTS,
                      keep=lambda n: True) as folder:
        _notes(folder)
        code, files = _tune_into(a, tune, base, runs, overrides, out)
        folder.wrote(*files)
        return code


def _tune_into(a, tune, base, runs, overrides, out) -> tuple[int, list]:
    from fmuloop.runner.app.tune import fingerprint, run_tune
    from fmuloop.runner.app.tune_output import finish

    scen = "" if tune.scenarios is None else f", {len(runs)} scenario(s) per evaluation"
    print(f"fmuloop: tune: {len(tune.params)} parameter(s), budget {tune.budget}{scen}, stages "
          f"{', '.join(s.method for s in tune.stages)}; backend {backend_line(base)}",
          file=sys.stderr)

    def report(rec, ev):
        best = ev.best
        b = "" if best is None else f" (best {min(best.objective, rec.objective):.4g})"
        what = f"objective {rec.objective:.4g}" if rec.status == "ok" else \
            failure_text(rec.status, rec.message.splitlines()[0][:120] if rec.message else "")
        vals = ", ".join(f"{k}={v:.4g}" for k, v in rec.values.items())
        print(f"fmuloop: tune: [{rec.number}/{tune.budget}] {ev.method} {vals}: {what}{b}",
              file=sys.stderr)

    ev, restored, interrupted = run_tune(tune, a.diagram, overrides, base.data, out, runs=runs,
                                         workers=a.workers, scheduler=a.scheduler,
                                         fresh=a.fresh, report=report, timeout=a.timeout,
                                         retries=a.retries)
    if restored:
        print(f"fmuloop: tune: {restored} evaluation(s) taken from {out / 'history.csv'}",
              file=sys.stderr)
    files, text = finish(tune, a.diagram, base, overrides, out, ev.visited, ev.best,
                         fingerprint(tune, base.data, runs), interrupted)
    files = [out / "history.csv", *files]
    print(text)
    print("written: " + ", ".join(str(f) for f in files))
    if interrupted:
        print("fmuloop: tune interrupted; rerun the same command to resume", file=sys.stderr)
        return 130, files
    if ev.best is None or ev.best.status != "ok":
        print("fmuloop: error: no evaluation succeeded", file=sys.stderr)
        return 1, files
    broken = [r for r in ev.visited if r.status in ("crashed", "timeout")]
    if broken:                 # penalised like a divergence, but a sign of a broken FMU
        print(f"fmuloop: error: {len(broken)} of {len(ev.visited)} evaluation(s) crashed or "
              f"timed out: {', '.join(f'#{r.number}' for r in broken)} (penalised; the "
              "results above are written)", file=sys.stderr)
        return 1, files
    return 0, files
