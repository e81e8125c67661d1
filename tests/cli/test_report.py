"""`fmuloop report` and `fmuloop run --report` as a user runs them: one self-contained page
(plotly inlined, no network), the data it plots equal to the run's, large runs decimated with
their extrema kept, failed runs and sweeps, bad input; and the page in a real headless
Chromium (tests/cli/browser.py; skipped where /usr/bin/chromium or Playwright is absent)."""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fmuloop.runner.app.report.run_page import POINTS
from fmuloop.runner.results.decimate import minmax_decimate

from . import browser
from .test_run_outputs import CMD, DIAGRAM, read_csv, write


def page_data(html: str) -> dict:
    m = re.search(r'<script type="application/json" id="fmuloop-data">(.*?)</script>', html,
                  re.S)
    return json.loads(m.group(1).replace("<\\/", "</"))


def run(*args, cwd=None):
    return subprocess.run(CMD + [str(a) for a in args], capture_output=True, text=True,
                          cwd=cwd)


def test_run_report_is_one_offline_page_of_the_run(tmp_path):
    f = write(tmp_path)
    out = tmp_path / "out"
    p = run("run", f, "--out", out, "--report", "--no-progress")
    assert p.returncode == 0, p.stderr
    assert f"report written to {out / 'report.html'}" in p.stdout
    html = (out / "report.html").read_text()
    # self-contained: plotly inlined, nothing fetched from elsewhere
    from plotly.offline import get_plotlyjs
    assert get_plotlyjs() in html and "Plotly.newPlot" in html
    ours = html.replace(get_plotlyjs(), "")           # the page around plotly.js
    assert not re.search(r"<script[^>]+src=|<link|@import|https?:|<img[^>]+src=['\"]?[a-z]+:",
                         ours.replace("data:image/png;base64,", "")
                         .replace('xmlns="http://www.w3.org/2000/svg"', "")), "a remote resource"
    for name in ("ref", "plant", "ctrl"):
        assert f'id="block-{name}" data-block="{name}"' in html
    metrics = json.loads((out / "metrics.json").read_text())
    for name in metrics:
        assert f"<td>{name}</td>" in html
    assert 'class="status ok">ok<' in html and "interpreted" in html
    data = page_data(html)
    header, rows = read_csv(out / "signals.csv")
    assert [g["key"] for g in data["groups"]] == ["plant.q", "ref.q", "ctrl.u"]
    assert data["blocks"] == ["ctrl", "plant", "ref"]
    for g in data["groups"]:
        for tr in g["traces"]:
            j = header.index(tr["name"])
            assert np.allclose(tr["x"], rows[:, 0], rtol=1e-6, atol=1e-12)
            assert np.allclose(tr["y"], rows[:, j], rtol=1e-6, atol=1e-12)
    assert sorted(q.name for q in out.iterdir()) == sorted(
        [".fmuloop-manifest.json", "diagram.resolved.yaml", "metrics.json", "run.json",
         "signals.csv", "tracking.png", "report.html"])
    p2 = run("report", out)                            # the command rewrites it, same page
    assert p2.returncode == 0 and p2.stdout.strip() == f"wrote {out / 'report.html'}"


def test_failed_run_report_says_what_happened(tmp_path):
    f = write(tmp_path, DIAGRAM.replace("kp: 20, kd: 10", "kp: 20, kd: 1.0e5"))
    out = tmp_path / "out"
    p = run("run", f, "--out", out, "--report", "--no-plots", "--no-progress")
    assert p.returncode == 1 and "Traceback" not in p.stderr
    html = (out / "report.html").read_text()
    status = json.loads((out / "run.json").read_text())["status"]
    assert status.startswith("failed") and "diverged" in status
    assert "What happened" in html and "diverged" in html and "class=\"status bad\"" in html
    assert page_data(html)["groups"]                   # the rows up to the failure, plotted


def test_a_compile_error_writes_no_report_of_older_results(tmp_path):
    f = write(tmp_path)
    out = tmp_path / "out"
    assert run("run", f, "--out", out, "--no-progress").returncode == 0
    f.write_text(DIAGRAM.replace("kp: 20", "kp: -1"))
    p = run("run", f, "--out", out, "--report", "--no-progress")
    assert p.returncode == 1 and not (out / "report.html").exists()


def test_minmax_decimation_keeps_every_bucket_extremum():
    rng = np.random.default_rng(3)
    t = np.linspace(0, 10, 100_001)
    y = np.sin(t) + 0.01 * rng.standard_normal(t.size)
    y[54_321] = 5.0                                    # a one-sample spike
    y[77_777] = -4.0
    td, yd = minmax_decimate(t, y, 3000)
    assert len(td) <= 3000 + 100 and np.all(np.diff(td) >= 0)
    assert yd.max() == 5.0 and yd.min() == -4.0 and td[np.argmax(yd)] == t[54_321]
    b = 100_001 // 1500
    for k in (0, 700, 1499):                           # every bucket's min and max are kept
        seg = y[k * b:(k + 1) * b]
        assert seg.min() in yd and seg.max() in yd
    assert minmax_decimate(t[:10], y[:10], 3000)[1].tolist() == y[:10].tolist()


def test_large_run_is_decimated_and_links_the_full_data(tmp_path):
    text = DIAGRAM.replace("stop_time: 0.1", "stop_time: 12").replace("plots:", "plots_:")
    text = text.split("plots_:")[0]
    f = write(tmp_path, text)
    out = tmp_path / "out"
    assert run("run", f, "--out", out, "--report", "--no-progress").returncode == 0
    html = (out / "report.html").read_text()
    header, rows = read_csv(out / "signals.csv")
    assert rows.shape[0] == 12_001 > POINTS
    for g in page_data(html)["groups"]:
        assert g["decimated"] and g["samples"] == 12_001
        for tr in g["traces"]:
            y = rows[:, header.index(tr["name"])]
            assert len(tr["y"]) <= POINTS + 10
            assert np.isclose(max(tr["y"]), y.max(), rtol=1e-6)
            assert np.isclose(min(tr["y"]), y.min(), rtol=1e-6)
    assert "<a href='signals.csv'>signals.csv</a>" in html


def test_sweep_report_links_each_variant(tmp_path):
    f = write(tmp_path, DIAGRAM.split("plots:")[0])
    sweep = tmp_path / "s.yaml"
    sweep.write_text("grid:\n  blocks.ctrl.params.kd: [10, 20, 1.0e+5]\n")
    out = tmp_path / "sw"
    p = run("sweep", f, sweep, "--out", out, "--workers", "1")
    assert p.returncode == 1                           # the kd = 1e5 variant diverges
    p = run("report", out)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == f"wrote {out / 'report.html'} and 3 variant reports"
    html = (out / "report.html").read_text()
    assert "<a href='000/report.html'>000</a>" in html and "001/report.html" in html
    assert "002/report.html" in html and "class='failed'" in html
    sub = (out / "001" / "report.html").read_text()
    assert "href='../report.html'" in sub and page_data(sub)["groups"]


def _empty_folder(p):
    (p / "empty").mkdir()
    return p / "empty"


def _a_file(p):
    (p / "f.txt").write_text("x")
    return p / "f.txt"


@pytest.mark.parametrize("make, expected", [
    (lambda p: p / "missing", "no such folder"),
    (_empty_folder, "not a results folder"),
    (_a_file, "not a folder"),
])
def test_report_bad_input_is_one_line(tmp_path, make, expected):
    p = run("report", make(tmp_path))
    assert p.returncode == 1 and "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("fmuloop: error:") and expected in lines[0]
    assert not list(tmp_path.rglob("report.html"))


@pytest.mark.skipif(not browser.available(),
                    reason="needs /usr/bin/chromium (apt-get install chromium) and Playwright")
def test_report_in_headless_chromium(tmp_path):
    f = write(tmp_path)
    out = tmp_path / "out"
    assert run("run", f, "--out", out, "--report", "--no-progress").returncode == 0
    shot = Path(os.environ.get("FMULOOP_REPORT_SCREENSHOT", tmp_path / "shot.png"))
    seen = browser.inspect_report(out / "report.html", block="plant", screenshot=shot)
    assert seen["errors"] == []
    assert seen["plots"] == 3 and seen["drawn"] >= 1 and seen["traces"] >= 2
    assert seen["blocks"] == ["ref", "ctrl", "plant"]
    assert seen["shown"] == ["plant.q"] and seen["shown_drawn"] == 1
    assert seen["selected"] == ["plant"] and "Signals of block plant" in seen["selection"]
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
