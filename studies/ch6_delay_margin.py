"""The delay margin of the Chapter 6 loop, measured by runs: the largest constant input delay
(the plant's and the controller's equal) at which the loop stays stable, for each gain set.

    python studies/ch6_delay_margin.py                          # both bundled gain sets
    python studies/ch6_delay_margin.py diagrams/ch6_delay.yaml --tol 0.05 --stop 40
    python studies/ch6_delay_margin.py diagrams/ch6_delay_fit_all.yaml --scan alpha2=16,32,48,64

A run of ``--stop`` seconds (default 40) at a constant delay tau (ms) is *stable* when it
completes and the largest tracking error over its last quarter is at most ``--growth`` (default
1.1) times the largest over the quarter before: the trajectory of 6.6 is periodic once its
envelope has settled (~10 s), so a stable loop repeats its error and an unstable one grows (or
diverges: the run stops with NaN). The margin is bisected to ``--tol`` ms between the largest
stable and the smallest unstable delay, starting from 1 ms and doubling an upper bound from 10
ms. Table 6-1's rows reach 7, 12, 15 and 25 ms (their maxima); a loop whose margin lies just
above 25 ms sees its 5 sin(t/2) + 20 row near the edge, which is what the paper's 0.91 deg
suggests (issue 26). ``--scan GAIN=v1,v2,...`` (GAIN one of k1, k2, alpha1, alpha2: that
joint's k or alpha in the filter, the observer and the controller at once) measures the margin
at each value, beside the tracking errors of Table 6-1's first and last rows (2 sin(t/10) + 5
and 5 sin(t/2) + 20, 20 s runs) and their ratio: what a gain that moves the margin does to the
errors at small delays and to their growth. Runs use the compiled
backend; nothing is written.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GAIN_SETS = [ROOT / "diagrams" / "ch6_delay.yaml", ROOT / "diagrams" / "ch6_delay_fit_all.yaml"]
DEG = 57.29577951308232
#: Table 6-1's delays (ms): label -> the largest value each reaches
TABLE_MAX = {"2 sin(t/10) + 5": 7, "2 sin(t/10) + 10": 12, "5 sin(t/2) + 10": 15,
             "5 sin(t/2) + 20": 25}


BLOCKS = ("filter", "dnn", "ctrl")           # the blocks that share k and alpha (5-7), (6-22)


def gain_sets(gain: str, value: float) -> dict:
    """The overrides that set one joint's k or alpha (``k1``, ..., ``alpha2``) everywhere."""
    name, joint = gain[:-1], int(gain[-1]) - 1
    return {f"blocks.{b}.params.{name}.{joint}": value for b in BLOCKS}


def run_at(diagram: Path, tau: float, stop: float, sets: dict | None = None
           ) -> tuple[bool, float, float, str]:
    """One run at the constant delay ``tau`` ms: (completed, max |e| deg over the third and over
    the last quarter of the run (the larger link), the error message if it diverged)."""
    import fmuloop
    from fmuloop.errors import FmuloopError

    q = stop / 4
    window = {"kind": "max_abs", "signal": "plant.q", "reference": "ref.q", "scale": DEG}
    d = fmuloop.load(diagram, {**(sets or {}), "simulation.stop_time": stop,
                               "simulation.backend": "compiled", "log": [], "plots": [],
                               "blocks.plant_delay.params.tau_ms": f"{tau!r}",
                               "blocks.pred.params.tau_ms": f"{tau!r}",
                               "metrics.e_third": {**window, "window": [2 * q, 3 * q]},
                               "metrics.e_last": {**window, "window": [3 * q, stop]}})
    try:
        m = d.run(plots=False).metrics
    except FmuloopError as err:
        return False, math.nan, math.nan, str(err).splitlines()[0]
    return True, max(m["e_third"]), max(m["e_last"]), ""


def stable(diagram: Path, tau: float, stop: float, growth: float, log, sets=None) -> bool:
    done, third, last, msg = run_at(diagram, tau, stop, sets)
    ok = done and math.isfinite(last) and last <= growth * third
    what = msg if not done else f"max |e| {third:.4g} -> {last:.4g} deg"
    log(f"  tau = {tau:8.3f} ms: {'stable' if ok else 'UNSTABLE'} ({what})")
    return ok


def margin(diagram: Path, stop: float, growth: float, tol: float, log=print,
           sets: dict | None = None) -> tuple[float, float]:
    """(largest stable, smallest unstable) constant delay in ms, ``tol`` apart."""
    def ok(tau: float) -> bool:
        return stable(diagram, tau, stop, growth, log, sets)
    lo, hi = 1.0, 10.0
    if not ok(lo):
        return 0.0, lo
    while ok(hi):
        lo, hi = hi, 2 * hi
        if hi > 1000:
            return lo, math.inf
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo, hi


def tracking(diagram: Path, sets: dict, tau: str) -> list[float] | None:
    """RMS tracking (deg, per link) at the delay ``tau`` (a Table 6-1 row; None: diverged)."""
    import fmuloop
    from fmuloop.errors import FmuloopError

    d = fmuloop.load(diagram, {**sets, "simulation.backend": "compiled", "log": [],
                               "plots": [], "blocks.plant_delay.params.tau_ms": tau,
                               "blocks.pred.params.tau_ms": tau})
    try:
        return d.run(plots=False).metrics["rms_tracking"]
    except FmuloopError:
        return None


def scan(diagram: Path, spec: str, a) -> int:
    """``--scan GAIN=v1,v2,...``: the margin at each value, and the tracking errors of Table
    6-1's first and last rows (how much they grow from 5 to 20 ms)."""
    gain, _, values = spec.partition("=")
    if gain not in ("k1", "k2", "alpha1", "alpha2") or not values:
        raise SystemExit(f"--scan: expected GAIN=v1,v2,... with GAIN k1, k2, alpha1 or "
                         f"alpha2, got {spec!r}")
    rows = []
    for v in (float(x) for x in values.split(",")):
        sets = gain_sets(gain, v)
        print(f"{diagram} with {gain} = {v:g}:", flush=True)
        lo, hi = margin(diagram, a.stop, a.growth, a.tol, lambda s: print(s, flush=True), sets)
        rows.append((v, lo, hi, tracking(diagram, sets, "2*sin(t/10) + 5"),
                     tracking(diagram, sets, "5*sin(t/2) + 20")))
    print(f"\n{gain} of {diagram.name}: delay margin and RMS tracking (deg) of Table 6-1's "
          "first and last rows (paper: 0.1346 / 0.1820 at 2 sin(t/10) + 5, 0.9134 / 0.9350 "
          "at 5 sin(t/2) + 20: 6.8x / 5.1x)")
    print(f"{gain:>8} {'stable up to':>13} {'unstable from':>14} {'5 ms: 1':>9} {'2':>7} "
          f"{'20 ms: 1':>9} {'2':>7} {'growth 1':>9} {'2':>6}")
    for v, lo, hi, e5, e20 in rows:
        cells = " ".join("diverged" if e is None else f"{e[0]:>9.4f} {e[1]:>7.4f}"
                         for e in (e5, e20))
        if e5 is not None and e20 is not None:
            cells += f" {e20[0] / e5[0]:>8.2f}x {e20[1] / e5[1]:>5.2f}x"
        print(f"{v:>8g} {lo:>10.2f} ms {hi:>11.2f} ms {cells}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("diagrams", nargs="*", type=Path, default=GAIN_SETS,
                    help="Chapter 6 diagrams (default: the one-row and the all-rows gains)")
    ap.add_argument("--stop", type=float, default=40.0, help="run length in s (default 40)")
    ap.add_argument("--growth", type=float, default=1.1, help="largest ratio of the last "
                    "quarter's max error to the one before that still counts as stable")
    ap.add_argument("--tol", type=float, default=0.1, help="bisection tolerance in ms")
    ap.add_argument("--scan", metavar="GAIN=V1,V2,...", help="the margin at each value of one "
                    "gain (k1, k2, alpha1, alpha2) of the first diagram")
    a = ap.parse_args(argv)
    if a.scan:
        return scan(a.diagrams[0], a.scan, a)
    rows = []
    for d in a.diagrams:
        print(f"{d}:", flush=True)
        lo, hi = margin(d, a.stop, a.growth, a.tol, log=lambda s: print(s, flush=True))
        rows.append((d.name, lo, hi))
    print("\ndelay margin (constant delay, plant = controller), and how close each row of "
          "Table 6-1 comes to it (its largest delay / margin):")
    print(f"{'diagram':<26} {'stable up to':>13} {'unstable from':>14}  "
          + "  ".join(f"{k:>16}" for k in TABLE_MAX))
    for name, lo, hi in rows:
        print(f"{name:<26} {lo:>10.2f} ms {hi:>11.2f} ms  "
              + "  ".join(f"{v / lo:>16.2f}" if lo > 0 else f"{'-':>16}"
                          for v in TABLE_MAX.values()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
