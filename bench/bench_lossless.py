"""Benchmark: the cost per step of lossless results (issue 25) against the code before them.

    python bench/bench_lossless.py [--base COMMIT] [--repeat 7] [--only pd_robot/compiled]
    python bench/bench_lossless.py --callgrind [--base COMMIT] [--repeat 2] [--only ...]

Before (A): the commit ``--base`` (default: e4c0cad, the code before the lossless path),
exported into a temporary folder and imported from there (``compare_checkouts.export`` and
``site``). After (B): this checkout. Every run is what a user runs: ``fmuloop run DIAGRAM
--no-plots --no-progress`` in a fresh process (``python -m fmuloop.runner``), supervised with
``--timeout`` (a limit never reached), else in-process; the two sides run in turns, A then B
then B then A ..., so a slow spell of a loaded machine falls on both.

Runs: pd_robot and the Chapter 4 study (ch4_observer), interpreted and compiled, each
supervised (the lossless path: its rows in memory shared with the parent) and in-process,
results written to a temporary folder. Per run, from its run.json: the loop's microseconds
per step, ``(wall_time_s - backend.prepare_s) / steps``: the time loop with its recording and
metrics, where it runs (in the child when supervised), without the one-time load of the
compiled code from the disk cache (``prepare_s``: the same code in A and B and in both modes,
0.3-1.3 s, which swamps the loop of a short run), and the wall time of the whole command.
Printed: the best of ``--repeat`` of each side and the ratio B / A.

Why fresh processes: a long-lived worker that calls ``run_diagram`` again and again (this
script's first version) keeps the compiled code in memory after its first
in-process run, whereas each supervised child loaded it again inside its timed loop: its
supervised runs looked 3x as slow per step as its in-process ones, which no CLI user sees.

``--callgrind``: instructions per step instead of time (valgrind's count, the same whatever
the load: 3 % of pd_robot compiled is 9 ns per step, which wall time on a shared machine
cannot resolve). Per side one process under ``valgrind --tool=callgrind --dump-instr=no
--cache-sim=no`` (the API in-process, ``run_diagram(supervise=False)``: one process, checked)
runs each case of ``IR_CASES`` once to warm up, then ``--repeat`` times at a short and at a
long stop time (1 ms steps); client requests (``CALLGRIND_ZERO_STATS`` before a run,
``CALLGRIND_DUMP_STATS_AT`` after it) count each run alone, from ``load_diagram`` to the
published files, so ``Ir/step = (Ir(long) - Ir(short)) / (steps(long) - steps(short))``: the
loop, its hand-off to the recorder and the metrics, the CSV, per step; start-up and per-run
work cancel. Printed: the mean of the pairs, their spread, and the Ir per step by the object
file the instructions ran in (the loop's and the CSV's machine code, libm, numpy, Python).
The compile caches are warmed first under valgrind's tool ``none`` (a few times faster): a
cache key holds the host CPU, and the CPU valgrind shows a program is not the machine's, so
the code is compiled for that CPU (in A and in B alike), never under callgrind. What depends
on wall time is set to what a native run of these lengths does: the compiled loop's chunks
grow to ``loop.CHUNK`` steps (``CHUNK_SECONDS`` infinite; a native pd_robot run's do, a
slower loop's may stay smaller) and there is no 0.5 s flush ticker (a native run of these
lengths ends before its first tick); ``PYTHONHASHSEED=0``, one BLAS thread. The two sides run
at the same time.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from compare_checkouts import export, site  # noqa: E402  (bench/, next to this script)
from docs_report import run  # noqa: E402  (bench/docs_report.py, next to this script)

ROOT = Path(__file__).resolve().parents[1]
BASE = "e4c0cad"                      # the code before the lossless path (issue 25)
#: (diagram, backend, simulated seconds): compiled runs are longer (1-20 us per step)
CASES = [("pd_robot", "interpreted", 10), ("pd_robot", "compiled", 400),
         ("ch4_observer", "interpreted", 4), ("ch4_observer", "compiled", 40)]
#: --callgrind: (diagram, backend, short and long stop time s)
IR_CASES = [("pd_robot", "compiled", 2, 102), ("ch4_observer", "compiled", 2, 22),
            ("pd_robot", "interpreted", 1, 5)]
#: the environment of a counted run: the same hashes, no BLAS threads
IR_ENV = {"PYTHONHASHSEED": "0", "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
          "MKL_NUM_THREADS": "1"}
MARKS_C = r"""
#include <valgrind/callgrind.h>
void zero(void) { CALLGRIND_ZERO_STATS; }
void dump(const char *what) { CALLGRIND_DUMP_STATS_AT(what); }
"""
IR_WORKER = r"""
import ctypes, json, sys, tempfile, threading
from pathlib import Path
from fmuloop.runner.engine.compiled import loop
from fmuloop.runner.results import recorder
from fmuloop.runner.app.api import load_diagram, run_diagram
loop.CHUNK_SECONDS = float("inf")            # chunks grow to loop.CHUNK (B; A has none)
recorder._start_ticker = lambda rec, interval: threading.Event()   # no wall-clock flushes
marks = ctypes.CDLL(sys.argv[1])             # outside valgrind its requests do nothing
for q in json.loads(sys.argv[2]):
    with tempfile.TemporaryDirectory() as out:
        marks.zero()
        d = load_diagram(q["diagram"], [f"simulation.stop_time={q['stop']}",
                                        f"simulation.backend={q['backend']}"])
        run_diagram(d, out_dir=out, plots=False, supervise=False)
        marks.dump(q["label"].encode())
        info = json.loads((Path(out) / "run.json").read_text(encoding="utf-8"))
    print(json.dumps({"label": q["label"], "steps": info["steps"],
                      "backend": info["backend"]["backend"]}), flush=True)
"""


def unpack(commit: str, where: Path) -> Path:
    """A folder from which the package of ``commit`` imports (compare_checkouts.py: the tree
    exported with ``git archive``, mapped as pyproject.toml maps it)."""
    return site(export(commit, where / "src"), where / "pkg")


class Side:
    """One checkout: ``fmuloop run`` with its package and a compile cache of its own."""

    def __init__(self, name: str, path: Path | None, tmp: Path):
        self.env = {**os.environ, "FMULOOP_CACHE_DIR": str(tmp / f"cache-{name}")}
        self.env.pop("PYTHONPATH", None)
        if path is not None:
            self.env["PYTHONPATH"] = str(path)
        self.name, self.out = name, tmp / f"out-{name}"

    def run(self, diagram: str, stop: float, backend: str, supervise: bool) -> dict:
        shutil.rmtree(self.out, ignore_errors=True)
        cmd = [sys.executable, "-m", "fmuloop.runner", "run", diagram, "--set",
               f"simulation.stop_time={stop}", "--backend", backend, "--no-plots",
               "--no-progress", "--out", str(self.out)]
        cmd += ["--timeout", "1e6"] if supervise else []
        t0 = time.perf_counter()
        p = subprocess.run(cmd, env=self.env, cwd=self.out.parent, capture_output=True,
                           text=True)
        total = time.perf_counter() - t0
        if p.returncode != 0:
            raise RuntimeError(f"{self.name}: {' '.join(cmd)} failed:\n{p.stderr}")
        info = json.loads((self.out / "run.json").read_text(encoding="utf-8"))
        b = info.get("backend") or {}
        assert b.get("backend") == backend, info
        loop = info["wall_time_s"] - float(b.get("prepare_s") or 0.0)
        return {"us": 1e6 * loop / info["steps"], "total": total}


def counted(side: Side, tmp: Path, marks: Path, queries: list[dict],
            tool: str = "callgrind") -> subprocess.Popen:
    """``side``'s worker running ``queries`` under valgrind's ``tool`` (started, not waited
    for)."""
    cmd = ["valgrind", f"--tool={tool}", f"--log-file={tmp / f'vg-{side.name}-{tool}.log'}"]
    if tool == "callgrind":
        cmd += ["--dump-instr=no", "--cache-sim=no",
                f"--callgrind-out-file={tmp / f'cg-{side.name}'}.%p"]
    cmd += [sys.executable, "-c", IR_WORKER, str(marks), json.dumps(queries)]
    return subprocess.Popen(cmd, env={**side.env, **IR_ENV}, cwd=tmp, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def dumps(tmp: Path, name: str) -> dict[str, tuple[int, dict[str, int]]]:
    """Of each run of side ``name`` (the label of its dump): its Ir and its Ir by object file
    (``objects``)."""
    files = sorted(tmp.glob(f"cg-{name}.*"), key=lambda f: int(f"0{f.suffix[1:]}")
                   if f.name.count(".") == 2 else 0)
    pids = {f.name.split(".")[1] for f in files}
    if len(pids) != 1:
        raise RuntimeError(f"{name}: callgrind files of {len(pids)} processes (a run forked?)")
    got, names = {}, {}
    for f in files:                 # in dump order: a name is written once, in its first dump
        text = f.read_text(errors="replace")
        label = re.search(r"^desc: Trigger: Client Request: (.*)$", text, re.M)
        # summary: the events since the zero (totals, the sum of the cost lines, also holds
        # the calls that were running at the zero)
        total = re.search(r"^summary: (\d+)", text, re.M)
        by = objects(text, names)
        if label and total:
            got[label.group(1)] = int(total.group(1)), by
    return got


def objects(text: str, names: dict[str, str]) -> dict[str, int]:
    """Self Ir by object file of a callgrind dump of one event (``ob=`` sets the object of the
    cost lines that follow; the line after ``calls=`` is a call's inclusive cost, left out);
    ``names``: the compressed names ``(id) name`` seen so far, updated."""
    by: dict[str, int] = {}
    ob, call = "?", False
    for line in text.splitlines():
        if line.startswith(("ob=", "cob=")):
            m = re.match(r"c?ob=\((\d+)\)(?: (.*))?", line)
            if m and m.group(2):
                names[m.group(1)] = m.group(2)
            if line[0] == "o":
                ob = names.get(m.group(1), "?") if m else line[3:]
        elif line.startswith("calls="):
            call = True
        elif line[:1].isdigit() or line[:1] in "+-*":
            if call:
                call = False
                continue
            cost = line.split()
            if len(cost) > 1:
                by[ob] = by.get(ob, 0) + int(cost[1])
    return by


#: object files (their names up to the first dot) as the report groups them
GROUPS = {"???": "numba", "libm": "libm", "libpython3": "Python",
          "_multiarray_umath": "numpy", "libc": "libc"}


def group(ob: str) -> str:
    return GROUPS.get(Path(ob).name.split(".")[0], "other")


def callgrind(a) -> None:
    """The ``--callgrind`` report (module docstring)."""
    with tempfile.TemporaryDirectory(prefix="bench_lossless_cg_") as tmp:
        tmp = Path(tmp)
        (tmp / "marks.c").write_text(MARKS_C)
        marks = tmp / "marks.so"
        subprocess.run(["cc", "-shared", "-fPIC", "-O1", "-o", str(marks), str(tmp / "marks.c")],
                       check=True)
        sides = [Side("A", unpack(a.base, tmp / "base"), tmp), Side("B", None, tmp)]
        cases = [c for c in IR_CASES if a.only is None or a.only == f"{c[0]}/{c[1]}"]
        queries, warm = [], []
        for diagram, backend, short, long in cases:
            q = {"diagram": str(ROOT / "diagrams" / f"{diagram}.yaml"), "backend": backend}
            warm.append({**q, "stop": 0.01, "label": f"{diagram}/{backend}/warm"})
            queries.append(warm[-1])
            queries += [{**q, "stop": stop, "label": f"{diagram}/{backend}/{stop}/{k}"}
                        for k in range(a.repeat) for stop in (short, long)]
        t0 = time.perf_counter()
        for side, p in [(side, counted(side, tmp, marks, warm, "none")) for side in sides]:
            out, err = p.communicate()                 # the compile caches, valgrind's CPU
            if p.returncode != 0:
                raise RuntimeError(f"{side.name}: the warm-up failed:\n{err[-3000:]}")
        t1 = time.perf_counter()
        procs = [counted(side, tmp, marks, queries) for side in sides]
        steps, ir = {}, {}
        for side, p in zip(sides, procs):
            out, err = p.communicate()
            if p.returncode != 0:
                raise RuntimeError(f"{side.name}: the counted worker failed:\n{err[-3000:]}")
            for line in out.splitlines():
                r = json.loads(line)
                steps[side.name, r["label"]] = r["steps"]
                assert r["backend"] == r["label"].split("/")[1], r
            ir.update({(side.name, k): v for k, v in dumps(tmp, side.name).items()})
        print(f"A = {a.base} (before), B = this checkout; instructions (callgrind Ir) per step "
              f"= (Ir(long) - Ir(short)) / (steps(long) - steps(short)), one run each, one "
              f"process per side, the API in-process; the mean of {a.repeat} pair(s) and their "
              f"spread; caches warmed in {t1 - t0:.0f} s, counted in "
              f"{time.perf_counter() - t1:.0f} s")
        report(cases, a.repeat, steps, ir)


def report(cases: list, repeat: int, steps: dict, ir: dict) -> None:
    """The tables of ``--callgrind``: ``steps[side, label]`` and ``ir[side, label]`` (the Ir
    of the run, its Ir by object file) of the runs."""
    print(f"{'diagram':14s} {'backend':11s} {'stops s':>7s} {'A short':>8s} "
          f"{'A Ir/step':>10s} {'B Ir/step':>10s} {'B/A':>6s} {'spread A, B':>12s}")
    where = {}
    for diagram, backend, short, long in cases:
        per, by = {}, {}
        for s in "AB":
            per[s] = []
            for k in range(repeat):
                lo, hi = (f"{diagram}/{backend}/{stop}/{k}" for stop in (short, long))
                n = steps[s, hi] - steps[s, lo]
                per[s].append((ir[s, hi][0] - ir[s, lo][0]) / n)
                for ob in set(ir[s, hi][1]) | set(ir[s, lo][1]):
                    g = by.setdefault((s, group(ob)), [])
                    g.append((ir[s, hi][1].get(ob, 0) - ir[s, lo][1].get(ob, 0)) / n)
        ma, mb = (sum(per[s]) / len(per[s]) for s in "AB")
        sa, sb = ((max(per[s]) - min(per[s])) / m for s, m in (("A", ma), ("B", mb)))
        first = ir["A", f"{diagram}/{backend}/{short}/0"][0]
        print(f"{diagram:14s} {backend:11s} {f'{short}/{long}':>7s} {first / 1e9:7.3f}G "
              f"{ma:10.0f} {mb:10.0f} {mb / ma:6.3f} {100 * sa:5.2f}%,{100 * sb:5.2f}%",
              flush=True)
        where[diagram, backend] = {k: sum(v) / repeat for k, v in by.items()}
    print("\nthe same Ir per step by where they ran (self cost by object file; numba: the "
          "machine code of the loop and of the CSV writer)")
    cols = [*dict.fromkeys(GROUPS.values()), "other"]
    print(f"{'diagram':14s} {'backend':11s} {'side':4s} " + " ".join(f"{c:>7s}" for c in cols))
    for (diagram, backend), w in where.items():
        for s in "AB":
            print(f"{diagram:14s} {backend:11s} {s:4s} " + " ".join(
                f"{w.get((s, c), 0.0):7.0f}" for c in cols))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--base", default=BASE)
    ap.add_argument("--repeat", type=int, default=None,
                    help="runs of each side (default 7), pairs of runs with --callgrind (2)")
    ap.add_argument("--only", default=None, metavar="DIAGRAM/BACKEND",
                    help="one case, e.g. pd_robot/compiled")
    ap.add_argument("--callgrind", action="store_true",
                    help="instructions per step under valgrind instead of time")
    a = ap.parse_args(argv)
    if a.callgrind:
        a.repeat = a.repeat or 2
        return callgrind(a)
    a.repeat = a.repeat or 7
    with tempfile.TemporaryDirectory(prefix="bench_lossless_") as tmp:
        tmp = Path(tmp)
        base = Side("A", unpack(a.base, tmp / "base"), tmp)
        new = Side("B", None, tmp)
        print(f"A = {a.base} (before), B = this checkout; `fmuloop run` in a fresh process per "
              f"run; loop us/step (without the load of the compiled code) and the command's "
              f"wall s, best of {a.repeat}, runs alternating")
        print(f"{'diagram':14s} {'backend':11s} {'mode':11s} {'A us/step':>10s} "
              f"{'B us/step':>10s} {'B/A':>6s} {'A run s':>8s} {'B run s':>8s}")
        for diagram, backend, stop in CASES:
            if a.only is not None and a.only != f"{diagram}/{backend}":
                continue
            for supervise in (True, False):
                q = {"diagram": str(ROOT / "diagrams" / f"{diagram}.yaml"), "stop": stop,
                     "backend": backend, "supervise": supervise}
                base.run(**{**q, "stop": 0.01}), new.run(**{**q, "stop": 0.01})  # caches
                got = {"A": [], "B": []}
                for k in range(a.repeat):
                    for side in ((base, new) if k % 2 == 0 else (new, base)):
                        got[side.name].append(side.run(**q))
                ua, ub = (min(r["us"] for r in got[s]) for s in "AB")
                ta, tb = (min(r["total"] for r in got[s]) for s in "AB")
                mode = "supervised" if supervise else "in-process"
                print(f"{diagram:14s} {backend:11s} {mode:11s} {ua:10.3f} {ub:10.3f} "
                      f"{ub / ua:6.3f} {ta:8.2f} {tb:8.2f}", flush=True)


if __name__ == "__main__":
    # --callgrind --write-docs: a section of its own beside the wall-clock report
    raise SystemExit(run(main, __file__, name="bench_lossless_callgrind"
                         if "--callgrind" in sys.argv else None))
