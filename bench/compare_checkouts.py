"""Two checkouts of fmuloop side by side: this one (or ``--this COMMIT``) and another commit
(default ``main``).

    python bench/compare_checkouts.py metrics [--base main] [--backends interpreted,compiled]
    python bench/compare_checkouts.py bench [--base main] [--rounds 2] [-- ARGS of bench_backends]

The other commit is exported with ``git archive`` into a temporary folder and imported from
there: both checkouts run as ``python -m fmuloop.runner`` with ``PYTHONPATH`` on a folder
``fmuloop/`` that maps the checkout's ``core/``, ``blocks/``, ``fmus/`` and ``runner/`` the way
pyproject.toml does (so neither is the installed copy), each with a compile cache of its own.

``metrics`` runs every bundled diagram (a file of ``diagrams/`` with ``blocks:``) of each
checkout on each backend, with the bundled FMUs built once (``fmuloop fmu build``) and shared,
and compares the ``metrics.json`` files byte for byte; exit 1 if any differ. ``bench`` runs
each checkout's ``bench/bench_backends.py`` in turns (the order alternating per round), so
that a slow spell of a shared machine falls on both alike; the reports are printed as they
come, then the best figure of each column per checkout.
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tarfile
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from docs_report import run  # noqa: E402  (bench/docs_report.py, next to this script)

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = {"core": "", "blocks": "blocks", "fmus": "fmus", "runner": "runner"}


def export(rev: str, into: Path) -> Path:
    """The tree of commit ``rev`` in ``into``."""
    into.mkdir(parents=True)
    tar = into.with_suffix(".tar")
    subprocess.run(["git", "archive", "-o", str(tar), rev], cwd=ROOT, check=True)
    with tarfile.open(tar) as tf:
        tf.extractall(into, filter="data") if sys.version_info >= (3, 12) else tf.extractall(into)
    tar.unlink()
    return into


def site(tree: Path, into: Path) -> Path:
    """A folder holding ``fmuloop/`` laid out from ``tree`` as pyproject.toml maps it."""
    pkg = into / "fmuloop"
    pkg.mkdir(parents=True)
    for f in (tree / "core").iterdir():
        if f.suffix == ".py":
            (pkg / f.name).symlink_to(f)
    for folder, name in LAYOUT.items():
        if name:
            (pkg / name).symlink_to(tree / folder)
    return into


class Checkout:
    def __init__(self, label: str, tree: Path, work: Path):
        self.label, self.tree = label, tree
        self.site = site(tree, work / f"site-{label}")
        self.env = dict(os.environ, PYTHONPATH=str(self.site), PYTHONDONTWRITEBYTECODE="1",
                        FMULOOP_CACHE_DIR=str(work / f"cache-{label}"))

    def run(self, *args, cwd=None, **kw) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, *args], env=self.env, cwd=cwd or self.tree,
                              capture_output=True, text=True, **kw)


def diagrams(tree: Path) -> list[Path]:
    return sorted(p for p in (tree / "diagrams").glob("*.yaml")
                  if re.search(r"^blocks:", p.read_text(), re.M))


def metrics(a: Checkout, b: Checkout, backends: list[str], work: Path, jobs: int) -> int:
    built = ROOT / "build" / "fmus"
    if not (built / "two_link_robot.fmu").is_file():
        for model in ("two_link_robot",):
            proc = a.run("-m", "fmuloop.runner", "fmu", "build", model, cwd=ROOT)
            if proc.returncode:
                raise SystemExit(proc.stderr)
    for c in (a, b):
        if not (c.tree / "build").exists():
            (c.tree / "build").symlink_to(ROOT / "build")
    jobs_list = [(c, d, be) for d in diagrams(a.tree) for be in backends for c in (a, b)]

    def one(job):
        c, d, be = job
        out = work / "runs" / c.label / f"{d.stem}-{be}"
        proc = c.run("-m", "fmuloop.runner", "run", str(c.tree / "diagrams" / d.name),
                     "--out", str(out), "--no-plots", "--no-progress", "--backend", be)
        return job, proc.returncode, (proc.stderr or "").strip().splitlines()[-1:]
    results = {}
    with ThreadPoolExecutor(jobs) as pool:
        for (c, d, be), code, err in pool.map(one, jobs_list):
            results[(c.label, d.stem, be)] = code
            print(f"{c.label:6s} {d.stem:28s} {be:12s} exit {code} {' '.join(err)[:100]}",
                  flush=True)
    bad = 0
    print(f"\n{'diagram':28s} {'backend':12s} metrics.json of {a.label} and {b.label}")
    for d in diagrams(a.tree):
        for be in backends:
            files = [work / "runs" / c.label / f"{d.stem}-{be}" / "metrics.json" for c in (a, b)]
            if not all(f.is_file() for f in files):
                verdict = "missing (exit " + ", ".join(
                    str(results.get((c.label, d.stem, be))) for c in (a, b)) + ")"
                bad += 1
            elif files[0].read_bytes() == files[1].read_bytes():
                verdict = f"identical ({files[0].stat().st_size} bytes)"
            else:
                verdict = "DIFFERENT"
                bad += 1
            print(f"{d.stem:28s} {be:12s} {verdict}")
    print(f"\n{'all identical' if not bad else f'{bad} differ or are missing'}")
    return 1 if bad else 0


def bench(a: Checkout, b: Checkout, rounds: int, args: list[str]) -> int:
    rows: dict[str, dict[str, list[list[float]]]] = {a.label: {}, b.label: {}}
    header = ""
    for k in range(rounds):
        for c in ((a, b) if k % 2 == 0 else (b, a)):
            proc = c.run(str(c.tree / "bench" / "bench_backends.py"), *args)
            print(f"--- round {k + 1}, {c.label}\n{proc.stdout}{proc.stderr[-2000:]}", flush=True)
            for line in proc.stdout.splitlines():
                cells = line.split()
                if line.startswith("diagram"):
                    header = line
                elif len(cells) >= 8 and not line.startswith("ch4_snr"):
                    nums = [float(x) if x != "-" else float("nan") for x in cells[1:8]]
                    rows[c.label].setdefault(cells[0], []).append(nums)
    print(f"\nbest of {rounds} rounds per checkout (us/step; lower is better)\n{header}")
    for name in rows[a.label]:
        for c in (a, b):
            got = rows[c.label].get(name, [])
            if got:
                best = [min(r[i] for r in got) for i in range(7)]
                print(f"{name:12s} {c.label:6s} " + " ".join(f"{v:10.3f}" for v in best))
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("what", choices=("metrics", "bench"))
    ap.add_argument("--base", default="main", help="the other commit (default main)")
    ap.add_argument("--this", default=None,
                    help="a commit to compare instead of the working tree (exported too, so "
                         "that edits made meanwhile do not reach the runs)")
    ap.add_argument("--backends", default="interpreted,compiled")
    ap.add_argument("--jobs", type=int, default=2, help="runs at a time (metrics)")
    ap.add_argument("--rounds", type=int, default=2, help="rounds of both (bench)")
    argv = sys.argv[1:] if argv is None else list(argv)
    rest = argv[argv.index("--") + 1:] if "--" in argv else []
    args = ap.parse_args(argv[:argv.index("--")] if "--" in argv else argv)
    rev = subprocess.run(["git", "rev-parse", "--short", args.base], cwd=ROOT, check=True,
                         capture_output=True, text=True).stdout.strip()
    with tempfile.TemporaryDirectory(prefix="fmuloop-compare-") as tmp:
        work = Path(tmp)
        base = Checkout(rev, export(args.base, work / "base"), work)
        this = Checkout("this", ROOT, work) if args.this is None else \
            Checkout("this", export(args.this, work / "this"), work)
        print(f"{base.label}: {base.tree}; this: {this.tree}", flush=True)
        if args.what == "metrics":
            return metrics(base, this, args.backends.split(","), work, args.jobs)
        return bench(base, this, args.rounds, rest)


if __name__ == "__main__":
    raise SystemExit(run(main, __file__))
