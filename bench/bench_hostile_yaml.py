"""Benchmark: time and memory of refusing hostile YAML (tests/cli/hostile.py).

    python bench/bench_hostile_yaml.py

Each case runs through the real command line (``fmuloop validate`` or ``sweep``), one after
the other in a fresh process (peak RSS reset before each); printed: CPU and wall seconds of the
command (interpreter start-up and imports excluded) and the peak RSS, against the budgets of
issue 11 (2 s, 300 MB).
"""
from __future__ import annotations

import importlib.util
import sys
import tempfile
from pathlib import Path
from docs_report import run  # noqa: E402  (bench/docs_report.py, next to this script)

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("hostile", ROOT / "tests" / "cli" / "hostile.py")
hostile = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(hostile)


def main() -> int:
    print(f"{'case':28s} {'cpu s':>7s} {'wall s':>7s} {'RSS MB':>7s}  within 2 s / 300 MB")
    worst = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        results = hostile.probe(list(hostile.CASES), Path(tmp))
    for name, r in results.items():
        ok = r["cpu"] < 2.0 and r["rss_mb"] < 300 and r["rc"] == 1
        worst = max(worst, r["cpu"])
        print(f"{name:28s} {r['cpu']:7.3f} {r['wall']:7.3f} {r['rss_mb']:7.1f}  "
              f"{'yes' if ok else 'NO'}")
    print(f"largest CPU time {worst:.3f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(run(main, __file__))
