"""Stop ``fmuloop run`` with SIGTERM at random moments, 20 times in-process and 20 times
supervised (issue 25), and check every outcome as tests/fmus/test_lossless.py does: complete
signals, run.json and metrics.json that end at the same step, status ``interrupted``,
nothing temporary left.

    python bench/bench_stop_trials.py [--trials 20] [--seed 25]

The run takes 60 s of simulated time at 1 ms (the native PD robot loop, or the robot FMU,
co-simulation, supervised). One run of each, not stopped, measures how long the command
takes; the moments are then uniform over that time (startup, compile, the time loop,
publishing) and a tenth more (after the end). Prints a count of the outcomes (stopped before
the output folder existed, interrupted, finished) per case.
"""
from __future__ import annotations

import argparse
import random
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

from docs_report import run  # noqa: E402  (bench/docs_report.py, next to this script)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.cli.test_bad_input import GOOD  # noqa: E402
from tests.fmus.diagrams import robot_fmu_diagram  # noqa: E402
from tests.fmus.stop_trials import check_folder, stop_at  # noqa: E402

STOP = 60.0


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--seed", type=int, default=25)
    a = ap.parse_args(argv)
    from fmuloop.fmus.build import build
    with tempfile.TemporaryDirectory(prefix="bench_stop_") as tmp:
        tmp = Path(tmp)
        fmu = build("two_link_robot", tmp / "fmus", fmi_version="2.0")[0]
        texts = {
            "in-process": (GOOD.replace("stop_time: 0.1", f"stop_time: {STOP:g}").replace(
                "log: [plant.q]", "log: [plant.q, ctrl.u]\nmetrics:\n  q_final: {kind: final, "
                "signal: plant.q}"), 2),
            "supervised": (robot_fmu_diagram(fmu, "cs", stop=STOP, step=1e-3, metrics=(
                "  q_final: {kind: final, signal: plant.x}")), 4)}
        rng = random.Random(a.seed)
        for case, (text, columns) in texts.items():
            f = tmp / f"{case}.yaml"
            f.write_text(text)
            t0 = time.monotonic()
            rc, err = stop_at(["run", f, "--out", tmp / f"{case}-whole", "--no-plots",
                               "--no-progress"], tmp, 1e9)
            span = 1.1 * (time.monotonic() - t0)
            assert rc == 0, err
            print(f"{case}: the command takes {span / 1.1:.2f} s not stopped", flush=True)
            seen = Counter()
            for k in range(a.trials):
                out = tmp / f"{case}-{k}"
                delay = rng.uniform(0.0, span)
                rc, err = stop_at(["run", f, "--out", out, "--no-plots", "--no-progress"], out,
                                  delay)
                outcome = check_folder(out, rc, err, STOP, "q_final", columns)
                seen[outcome] += 1
                print(f"{case} trial {k + 1:2d}: SIGTERM at {delay:5.2f} s -> exit {rc:4d}, "
                      f"{outcome}", flush=True)
            print(f"{case}: {a.trials} trials, all consistent: "
                  + ", ".join(f"{n} {o}" for o, n in sorted(seen.items())), flush=True)


if __name__ == "__main__":
    raise SystemExit(run(main, __file__))
