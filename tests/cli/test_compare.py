"""`fmuloop compare A B` as a user runs it: exit 0 within the tolerance, 1 outside it (the
signal and time located), 2 when the inputs cannot be compared (one line); different time
grids interpolated (error within the linear interpolation bound), one-sided signals listed,
a run that stops early is a difference; the Chapter 4 study interpreted against compiled."""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from .test_report import run

ROOT = Path(__file__).resolve().parents[2]


def write_signals(folder: Path, t: np.ndarray, cols: dict[str, np.ndarray],
                  header_time: str = "t", quote: bool = False) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "signals.csv"
    with open(path, "w", newline="") as f:
        w = csv.writer(f, quoting=csv.QUOTE_NONNUMERIC if quote else csv.QUOTE_MINIMAL)
        w.writerow([header_time] + list(cols))
        for i in range(len(t)):
            w.writerow([repr(float(t[i]))] + [repr(float(v[i])) for v in cols.values()]
                       if not quote else [float(t[i])] + [float(v[i]) for v in cols.values()])
    return path


def one_error_line(p) -> str:
    assert "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fmuloop: error:"), p.stderr
    return lines[0]


def test_same_grid_spike_is_found_and_located(tmp_path):
    t = np.linspace(0, 2, 2001)
    x, y = np.sin(3 * t), np.cos(t)
    write_signals(tmp_path / "a", t, {"p.x[0]": x, "p.y[0]": y})
    y2 = y.copy()
    y2[1234] += 3e-7
    write_signals(tmp_path / "b", t, {"p.x[0]": x, "p.y[0]": y2})
    out = tmp_path / "cmp"
    p = run("compare", tmp_path / "a", tmp_path / "b", "--atol", "1e-6", "--rtol", "0",
            "--out", out)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "A and B agree: 2 signals within the tolerance" in p.stdout
    p = run("compare", tmp_path / "a", tmp_path / "b", "--atol", "1e-8", "--rtol", "0",
            "--out", out)
    assert p.returncode == 1
    row = next(line for line in p.stdout.splitlines() if line.startswith("p.y[0]"))
    cells = [c.strip() for c in row.split("|")]
    assert float(cells[1]) == pytest.approx(3e-7, rel=1e-6)
    assert float(cells[2]) == pytest.approx(t[1234]) and cells[-1] == "OUTSIDE"
    assert "1 of 2 signals outside the tolerance; largest: p.y[0]" in p.stdout
    assert (out / "differences.png").read_bytes()[:4] == b"\x89PNG"
    rows = list(csv.DictReader(open(out / "differences.csv")))
    assert [(r["signal"], r["status"]) for r in rows] == [("p.y[0]", "outside"),
                                                          ("p.x[0]", "ok")]
    # relative tolerance: 3e-7 on |y| ~ 0.33 is 9e-7 relative
    assert run("compare", tmp_path / "a", tmp_path / "b", "--atol", "0", "--rtol", "1e-6",
               "--out", out).returncode == 0
    assert run("compare", tmp_path / "a", tmp_path / "b", "--atol", "0", "--rtol", "5e-7",
               "--out", out).returncode == 1


def test_different_grids_are_interpolated_within_the_linear_bound(tmp_path):
    h = 1e-3
    ta, tb = np.arange(0, 1 + h / 2, h), np.linspace(0, 1, 1430)
    write_signals(tmp_path / "a", ta, {"s.y": np.sin(5 * ta)})
    write_signals(tmp_path / "b", tb, {"s.y": np.sin(5 * tb)})
    # |sin'' | <= 25: linear interpolation errs at most 25 h^2 / 8 per side
    bound = 25 * max(h, tb[1] - tb[0]) ** 2 / 8
    p = run("compare", tmp_path / "a", tmp_path / "b", "--rtol", "0", "--atol", str(2 * bound),
            "--out", tmp_path / "c")
    assert p.returncode == 0 and "interpolated onto the union of both grids" in p.stdout
    n = len(np.unique(np.concatenate([ta, tb])))
    assert f"at {n} times in [0, 1] s" in p.stdout
    p = run("compare", tmp_path / "a", tmp_path / "b", "--rtol", "0", "--atol",
            str(bound / 100), "--out", tmp_path / "c")
    assert p.returncode == 1


def test_one_sided_signals_are_listed_and_a_folder_meets_a_foreign_csv(tmp_path):
    t = np.linspace(0, 1, 101)
    write_signals(tmp_path / "a", t, {"p.x[0]": t ** 2, "p.extra[0]": t})
    # FMPy's write_csv style: "time" and quoted names
    ref = write_signals(tmp_path / "ref", t, {"p.x[0]": t ** 2, "q": 1 + t},
                        header_time="time", quote=True).rename(tmp_path / "reference.csv")
    p = run("compare", tmp_path / "a", tmp_path / "reference.csv", "--out", tmp_path / "c")
    assert p.returncode == 0, p.stderr
    assert "only in A (not compared): p.extra[0]" in p.stdout
    assert "only in B (not compared): q" in p.stdout
    assert "compared 1 signals" in p.stdout
    p = run("compare", tmp_path / "a", ref.parent / "reference.csv", "--signals", "nothing*",
            "--out", tmp_path / "c")
    assert p.returncode == 2 and "no signal matching nothing* in common" in one_error_line(p)


def test_a_run_that_stops_early_differs_unless_the_window_excludes_it(tmp_path):
    t = np.linspace(0, 2, 201)
    write_signals(tmp_path / "a", t, {"p.x[0]": np.sin(t)})
    write_signals(tmp_path / "b", t[:101], {"p.x[0]": np.sin(t[:101])})
    p = run("compare", tmp_path / "a", tmp_path / "b", "--out", tmp_path / "c")
    assert p.returncode == 1
    assert "not covered: B" in p.stdout and "ends at t = 1 s, before the compared span ends " \
                                             "(2 s)" in p.stdout
    p = run("compare", tmp_path / "a", tmp_path / "b", "--window", "0.2", "0.8", "--out",
            tmp_path / "c")
    assert p.returncode == 0 and "at 61 times in [0.2, 0.8] s" in p.stdout


def _ragged(d):
    d.mkdir()
    (d / "signals.csv").write_text("t,a.x\n0,1\n0.1,2\n0.2,3,4\n")


def _word(d):
    d.mkdir()
    (d / "signals.csv").write_text("t,a.x\n0,1\n0.1,two\n")


def _backwards(d):
    d.mkdir()
    (d / "signals.csv").write_text("t,a.x\n0,1\n0.2,2\n0.1,3\n")


def _header_only_names(d):
    d.mkdir()
    (d / "signals.csv").write_text("t\n0\n")


@pytest.mark.parametrize("make, expected", [
    (None, "missing: no such file or folder"),
    (lambda d: d.mkdir(), "not a results folder (no run.json, signals.csv or summary.json)"),
    (_ragged, "signals.csv:4: 3 values; the header has 2 columns"),
    (_word, "signals.csv:3: column 'a.x': 'two' is not a number"),
    (_backwards, "signals.csv:4: time 0.1 is before the previous row's 0.2"),
    (_header_only_names, "signals.csv:1: header 't': expected time and at least one signal"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, make, expected):
    good = tmp_path / "good"
    write_signals(good, np.linspace(0, 1, 11), {"a.x": np.zeros(11)})
    bad = tmp_path / "missing"
    if make is not None:
        make(bad)
    for a, b in ((good, bad), (bad, good)):
        p = run("compare", a, b, "--out", tmp_path / "c")
        assert p.returncode == 2 and expected in one_error_line(p)
    assert not (tmp_path / "c").exists()
    p = run("compare", good, good, "--window", "1", "0")
    assert p.returncode == 2 and "expected finite T0 < T1" in one_error_line(p)


def test_chapter4_interpreted_and_compiled_agree_to_1e10(tmp_path):
    """The Chapter 4 study (10 blocks, 152 states), 0.3 s, NPZ (exact): the two backends
    agree within 1e-10 absolute (README: to about 1e-12 over the full run)."""
    diagram = ROOT / "diagrams" / "ch4_observer.yaml"
    outs = {}
    for backend in ("interpreted", "compiled"):
        outs[backend] = tmp_path / backend
        p = run("run", diagram, "--set", "simulation.stop_time=0.3", "--set",
                "simulation.format=npz", "--backend", backend, "--out", outs[backend],
                "--no-plots", "--no-progress")
        assert p.returncode == 0, p.stderr
    p = run("compare", outs["interpreted"], outs["compiled"], "--rtol", "0", "--atol", "1e-10",
            "--out", tmp_path / "c")
    assert p.returncode == 0, p.stdout
    assert "signals.npz" in p.stdout and "A and B agree: 20 signals" in p.stdout
    assert "row by row" in p.stdout and "at 301 times" in p.stdout
