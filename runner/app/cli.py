"""The ``fmuloop`` command line.

    fmuloop run DIAGRAM [--out DIR] [--set KEY=VALUE ...] [--no-plots] [--backend B] [--profile]
                [--timeout S]
    fmuloop validate DIAGRAM [--set KEY=VALUE ...] [--backend B]
    fmuloop sweep DIAGRAM SWEEP [--out DIR] [--workers N] [--scheduler ADDRESS] [--plots] [--fresh]
                  [--backend B] [--timeout S] [--retries N]
    fmuloop tune DIAGRAM TUNE [--out DIR] [--workers N] [--scheduler ADDRESS] [--fresh]
                 [--backend B] [--timeout S] [--retries N]
    fmuloop graph DIAGRAM -o FILE.svg|FILE.png [--layout auto|graphviz|builtin]
    fmuloop schema [--kind diagram|sweep|tune] [-o FILE.json]
    fmuloop blocks
    fmuloop fmu info FILE.fmu [--no-validate]
    fmuloop fmu build NAME|DIR [-o OUT] [--fmi 2|3|all]
    fmuloop linearize DIAGRAM --inputs REF... --outputs REF... [--at T] [--dt DT] [-o FILE]
    fmuloop ssp import SYSTEM.ssp|.ssd|OspSystemStructure.xml|FOLDER -o DIAGRAM.yaml [--step S]
                [--stop-time T] [--overwrite] [--max-mb N] [--no-validate]
    fmuloop export DIAGRAM --outputs BLOCK.PORT ... [--inputs BLOCK.PORT ...]
                   [--params BLOCK.PARAM ...] -o NAME.fmu
    fmuloop report RESULTS_DIR
    fmuloop compare A B [--rtol R] [--atol A] [--window T0 T1] [--signals PATTERN ...]
                    [--top N] [--out DIR]

Exit codes: 0 ok, 1 a user error (one message, no traceback), 2 a usage error (one line),
130 interrupted; ``compare`` exits 1 when the runs differ and 2 when they cannot be compared
(results_cli.py). Warnings (input that is accepted but outside the text's analysis) are one
``fmuloop: warning: ...`` line each.
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import gc
import json
import os
import sys
import warnings
from pathlib import Path

from fmuloop.errors import FmuloopError, FmuloopWarning, one_line
from fmuloop.limits import Limits, current, parse_limit, use
from fmuloop.output_folder import OutputFolder
from fmuloop.output_lock import OutputFile
from fmuloop.runner.app import batch_cli
from fmuloop.runner.app.batch_cli import _notes, add_backend_option, overrides_of
from fmuloop.runner.app.stop_signals import stop_signals


class _Parser(argparse.ArgumentParser):
    """Usage errors on one line too: ``fmuloop: error: <what>; see fmuloop <cmd> --help``
    (exit code 2)."""

    def error(self, message: str):
        self.exit(2, f"fmuloop: error: {one_line(message)}; see {self.prog} --help\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="fmuloop", description="Block-diagram co-simulation of "
                                "DNN observers and controllers, with FMU plants.")
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=_Parser)

    def diagram_cmd(name, help_):
        c = sub.add_parser(name, help=help_)
        c.add_argument("diagram", help="diagram YAML file")
        c.add_argument("--set", dest="overrides", action="append", default=[],
                       metavar="KEY=VALUE", help="override a value, addressing the YAML tree "
                       "from its root (repeatable), e.g. blocks.plant.params.p1=3.5")
        return c

    r = diagram_cmd("run", "run a diagram and write signals, metrics and plots")
    r.add_argument("--out", "-o", help="output folder (default: results/<diagram name>)")
    r.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    r.add_argument("--no-progress", action="store_true", help="never show a progress bar")
    r.add_argument("--report", action="store_true", help="write report.html into the output "
                   "folder at the end (also after a failed or crashed run)")
    r.add_argument("--profile", action="store_true", help="time every block and solver stage "
                   "(interpreted backend): a table, and profile.png in the output folder")
    add_backend_option(r)
    batch_cli.timeout_arg(r, "the run")
    batch_cli.existing_arg(r, "run")
    add_backend_option(diagram_cmd("validate", "check a diagram without running it"))
    # sweep and tune (their own module: runner/app/batch_cli.py)
    batch_cli.add_parsers(diagram_cmd)
    g = diagram_cmd("graph", "draw the block diagram as an SVG or PNG picture")
    g.add_argument("-o", "--output", required=True, help="file to write: FILE.svg or FILE.png")
    g.add_argument("--layout", choices=["auto", "graphviz", "builtin"], default="auto",
                   help="who places the blocks: Graphviz's dot (pygraphviz installed: "
                   "pip install 'fmuloop[graphviz]'), the built-in layering, or auto (dot "
                   "where installed)")
    s = sub.add_parser("schema", help="print the JSON Schema of diagram (sweep, tune) files, "
                                      "for editors")
    s.add_argument("--kind", choices=["diagram", "sweep", "tune"], default="diagram",
                   help="which files: diagrams (default), sweep files or tune files")
    s.add_argument("-o", "--output", help="write to this file instead of stdout")
    sub.add_parser("blocks", help="list the block types")
    f = sub.add_parser("fmu", help="FMU tools")
    fsub = f.add_subparsers(dest="fmu_cmd", required=True, parser_class=_Parser)
    fi = fsub.add_parser("info", help="describe an FMU: version, kinds, ports, parameters")
    fi.add_argument("file")
    fi.add_argument("--no-validate", dest="validate", action="store_false",
                    help="describe an FMU whose modelDescription.xml breaks a rule fmpy checks "
                         "(lists the problems; the block gets `validate: false`)")
    fb = fsub.add_parser("build", help="build a bundled FMU from C source")
    fb.add_argument("name", help="model name (e.g. two_link_robot), 'pythonfmu', or a source "
                                 "folder")
    fb.add_argument("-o", "--out", help="output folder (default: build/fmus), or the .fmu file "
                                        "to write when one FMI version is built")
    fb.add_argument("--fmi", default="all", choices=["2", "3", "all"], help="FMI version")
    # linearize (its own module: runner/app/linearize_cli.py)
    from fmuloop.runner.app import linearize_cli
    linearize_cli.add_parser(diagram_cmd)

    sp = sub.add_parser("ssp", help="SSP tools")
    ssub = sp.add_subparsers(dest="ssp_cmd", required=True, parser_class=_Parser)
    si = ssub.add_parser("import", help="write an SSP system (or an OSP system structure) as a "
                                        "diagram of fmu blocks (its FMUs copied next to it)")
    si.add_argument("ssp", metavar="SOURCE", help="an .ssp archive, an .ssd file, an "
                    "OspSystemStructure.xml (FMUs where its sources say), or a folder holding "
                    "SystemStructure.ssd or OspSystemStructure.xml")
    si.add_argument("-o", "--output", required=True, help="diagram file to write (.yaml or "
                    ".yml; the FMUs go next to it)")
    si.add_argument("--step", type=float, help="communication step in s (default: the file's "
                    "step annotation or BaseStepSize, else the components' default step)")
    si.add_argument("--stop-time", type=float, help="stop time in s (default: the file's "
                                                    "DefaultExperiment or EndTime, else start + 1)")
    si.add_argument("--overwrite", action="store_true", help="replace the diagram and FMU files "
                    "if they exist (never through a symbolic link)")
    si.add_argument("--max-mb", type=float, default=None, metavar="N",
                    help="largest FMU copied out of the source, in MB (default 2048)")
    si.add_argument("--no-validate", dest="validate", action="store_false",
                    help="import FMUs whose modelDescription.xml breaks a rule fmpy checks "
                         "(a note lists the problems; their blocks get `validate: false`)")
    e = diagram_cmd("export", "export a diagram (or the part computing --outputs) as an FMI 2.0 "
                              "co-simulation FMU built with PythonFMU")
    e.add_argument("--outputs", nargs="+", required=True, metavar="BLOCK.PORT",
                   help="output ports that become the FMU's outputs")
    e.add_argument("--inputs", nargs="*", default=[], metavar="BLOCK.PORT",
                   help="input ports that become the FMU's inputs (cut from their wires)")
    e.add_argument("--params", nargs="*", default=[], metavar="BLOCK.PARAM",
                   help="block parameters that become FMU parameters")
    e.add_argument("-o", "--output", required=True, help="the .fmu file to write")
    from fmuloop.runner.app import results_cli
    results_cli.add_parsers(sub)
    _add_limits(sub)
    return p


def _add_limits(sub) -> None:
    """``--limit NAME=VALUE`` on every command (fmuloop.limits: file, archive, XML, sweep and
    memory caps)."""
    for c in sub.choices.values():
        inner = [a for a in c._actions if isinstance(a, argparse._SubParsersAction)]
        if inner:
            _add_limits(inner[0])
            continue
        c.add_argument("--limit", dest="limits", action="append", default=[],
                       metavar="NAME=VALUE", help="raise (or lower) a cap on what is read or "
                       "allocated, e.g. --limit variables=1e6 (names: " + ", ".join(
                           f.name for f in dataclasses.fields(Limits)) + "; see README)")


def _export(a) -> int:
    from fmuloop.runner.app.export import export_fmu

    with OutputFile(a.output) as owned:
        _notes(owned)
        path = export_fmu(a.diagram, a.outputs, a.inputs, a.params, a.output, a.overrides)
    print(f"wrote {path} (FMI 2.0 co-simulation, PythonFMU; needs a Python with fmuloop "
          "installed to run)")
    return 0


def _run(a) -> int:
    from fmuloop.runner.app.api import load
    from fmuloop.runner.results.metric_tables import format_metrics_table, format_tables

    d = load(a.diagram, overrides_of(a))       # the Python API's Diagram and RunResult
    out = Path(a.out) if a.out else Path("results") / d.name
    from fmuloop.runner.app.results_cli import run_info_stamp
    before = run_info_stamp(out)
    try:
        res = d.run(out, progress=not a.no_progress, plots=not a.no_plots, profile=a.profile,
                    timeout=a.timeout, existing=a.existing)
    except (FmuloopError, KeyboardInterrupt):
        if a.report:
            from fmuloop.runner.app.results_cli import report_after_run
            report_after_run(out, before, failed=True)
        raise
    b = res.backend
    how = "" if b.get("backend") != "compiled" else \
        f"; compiled, machine code {'built' if b['cache'] == 'built' else 'loaded'} in " \
        f"{b['prepare_s']:.2f} s"
    if res.steps:
        print(f"{d.file}: {res.steps} steps to t = {res.t_end:g} s in {res.wall_time:.2f} s "
              f"({1e6 * res.wall_time / res.steps:.1f} us/step{how})")
    else:
        print(f"{d.file}: 0 steps (stop_time = start_time): checked and started, nothing "
              "simulated")
    if res.terminated:
        term = res.terminated
        print(f"fmuloop: terminated at t = {term['t']:g} s at the request of block "
              f"{term['block']!r}" + (f": {term['message']}" if term["message"] else ""))
    for note in res.notes:
        print(f"fmuloop: note: {one_line(note)}", file=sys.stderr)
    if res.metrics:
        print(format_metrics_table(res.metrics))
    if d.spec.tables:
        print(format_tables([t.model_dump() for t in d.spec.tables], res.metrics))
    if res.profile is not None:
        from fmuloop.runner.results.profile_report import format_profile
        print(format_profile(res.profile))
    print(f"results written to {out}/")
    if a.report:
        from fmuloop.runner.app.results_cli import report_after_run
        report_after_run(out)
    return 0


def _validate(a) -> int:
    from fmuloop.runner.app.backends import backend_line
    from fmuloop.runner.app.compile import check_diagram, describe
    from fmuloop.runner.frontend.diagram import load_diagram

    d = load_diagram(a.diagram, overrides_of(a))
    c = check_diagram(d)
    s = describe(c)
    print(f"{d.file}: ok ({s['blocks']} blocks, {s['connections']} connections, "
          f"{s['states']} continuous states, {s['signals']} signal elements)")
    print(f"evaluation order: {s['order']}")
    for line in s["loops"]:
        print(line)
    print(f"backend: {backend_line(c.plan, d.spec.simulation)}")
    for note in c.notes:
        print(f"fmuloop: note: {one_line(note)}", file=sys.stderr)
    return 0


def _graph(a) -> int:
    from fmuloop.errors import OutputError
    from fmuloop.runner.app.compile import compile_diagram
    from fmuloop.runner.app.diagram_picture import compiled_structure
    from fmuloop.runner.frontend.diagram import load_diagram
    from fmuloop.runner.results.drawing import draw_diagram
    from fmuloop.runner.results.placement import graphviz_available

    if Path(a.output).suffix.lower() not in (".svg", ".png"):
        raise OutputError(f"cannot write {a.output}: expected a file name ending in .svg or "
                          ".png")
    if a.layout == "graphviz" and not graphviz_available():
        raise OutputError("--layout graphviz needs pygraphviz: pip install "
                          "'fmuloop[graphviz]' (or use --layout builtin)")
    d = load_diagram(a.diagram, a.overrides)
    with compile_diagram(d) as c:
        desc, wires = compiled_structure(d, c)
    draw_diagram(desc, wires, Path(a.output), engine=a.layout)
    print(f"wrote {a.output}")
    return 0


def _schema(a) -> int:
    from fmuloop.runner.app.file_schemas import schema

    text = json.dumps(schema(a.kind), indent=2)
    if a.output:
        from fmuloop.runner.results.recorder import write_text_atomic
        write_text_atomic(a.output, text + "\n")
        print(f"wrote {a.output}")
    else:
        print(text)
    return 0


def _blocks(a) -> int:
    import inspect

    from fmuloop.blocks.registry import all_block_types

    for name, cls in sorted(all_block_types().items()):
        doc = (inspect.getdoc(cls) or "").split("\n")[0]
        print(f"{name:24s} {doc}")
    return 0


def _fmu(a) -> int:
    if a.fmu_cmd == "info":
        from fmuloop.fmus.info import describe
        print(describe(a.file, validate=a.validate))
        return 0
    from fmuloop.fmus.build import DEFAULT_OUT, build, build_pythonfmu
    out = Path(a.out) if a.out is not None else DEFAULT_OUT
    one_file = out.suffix.lower() == ".fmu" and not out.is_dir()
    with OutputFile(out) if one_file else OutputFolder(out, "fmu build") as owned:
        _notes(owned)
        if a.name == "pythonfmu" or a.name.endswith("_pythonfmu"):   # crashing_robot_pythonfmu
            model = "two_link_robot" if a.name == "pythonfmu" else \
                a.name.removesuffix("_pythonfmu")
            paths = [build_pythonfmu(a.out, model)]
        else:
            paths = build(a.name, a.out, fmi_version=a.fmi)
        if not one_file:
            owned.wrote(*paths)
    for p in paths:
        print(f"built {p}")
    return 0


def _linearize(a) -> int:
    from fmuloop.runner.app.linearize_cli import run
    return run(a)


def _ssp(a) -> int:
    from fmuloop.runner.app.ssp import import_system
    from fmuloop.runner.app.ssp.container import MAX_COPY_MB

    max_mb = MAX_COPY_MB if a.max_mb is None else a.max_mb
    if not (0 < max_mb < 1e9):
        raise FmuloopError(f"--max-mb must be a positive number of MB below 1e9, got {a.max_mb}")
    target = Path(a.output)          # a diagram name the importer takes: no second import
    lock = OutputFile(target, make_folder=False) if target.suffix in (".yaml", ".yml") \
        and not target.is_dir() else contextlib.nullcontext()
    with lock as owned:
        if owned is not None:
            _notes(owned)
        r = import_system(a.ssp, a.output, step=a.step, stop_time=a.stop_time,
                          overwrite=a.overwrite, max_mb=max_mb, validate=a.validate)
    for note in r.notes:
        print(f"fmuloop: note: {one_line(note)}", file=sys.stderr)
    for f in r.fmus:
        print(f"extracted {f}")
    print(f"wrote {r.diagram} (run it: fmuloop run {r.diagram})")
    return 0


COMMANDS = {"run": _run, "validate": _validate, "sweep": batch_cli.sweep,
            "tune": batch_cli.tune, "graph": _graph,
            "schema": _schema, "blocks": _blocks, "fmu": _fmu, "linearize": _linearize,
            "ssp": _ssp, "export": _export, "report": lambda a: _results("report", a),
            "compare": lambda a: _results("compare", a)}


def _results(cmd: str, a) -> int:
    from fmuloop.runner.app import results_cli
    return getattr(results_cli, cmd)(a)


def main(argv: list[str] | None = None) -> int:
    """Run the command ``argv`` (default: the program's arguments); return its exit code.
    Called as the program (no ``argv``), it then freezes what is left (``gc.freeze``): the
    interpreter's collections at exit skip those objects, which would slow the end of every
    compiled run or sweep (numba's and LLVM's objects); every file is closed by then."""
    try:
        return _main_with_warnings(argv)
    finally:
        if argv is None:
            gc.freeze()


def _main_with_warnings(argv: list[str] | None) -> int:
    with warnings.catch_warnings():
        warnings.simplefilter("default", FmuloopWarning)
        others = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            """``fmuloop: warning: MESSAGE`` for ours, the previous format for the rest."""
            if issubclass(category, FmuloopWarning):
                print(f"fmuloop: warning: {one_line(message)}", file=sys.stderr)
            else:
                others(message, category, filename, lineno, file, line)
        warnings.showwarning = show
        return _main(argv)


def _main(argv: list[str] | None) -> int:
    from fmuloop.runner.engine.master import Interrupted

    a = _parser().parse_args(argv)
    try:
        limits = current()
        for text in a.limits:
            limits = parse_limit(text, limits)
        with use(limits), stop_signals():
            return COMMANDS[a.cmd](a)
    except Interrupted as err:
        print(f"fmuloop: {one_line(err)}", file=sys.stderr)
        return 130
    except FmuloopError as err:
        print(f"fmuloop: error: {one_line(err)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("fmuloop: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return _closed_stdout()


def _closed_stdout() -> int:
    """The reader of stdout went away (``fmuloop schema | head``): stop quietly, as Unix tools
    do, with exit 1 (no traceback, and none at interpreter exit when Python flushes stdout)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
    return 1


if __name__ == "__main__":
    sys.exit(main())
