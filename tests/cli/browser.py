"""Open an fmuloop report in a real headless Chromium (Debian's /usr/bin/chromium, driven by
Playwright) and say what a person would see: console errors, plots drawn, what a click on a
block shows. Used by tests/cli/test_report.py; also a script:

    python tests/cli/browser.py results/pd_robot/report.html --block plant -o /tmp/shot.png \
        [--full-page]
"""
from __future__ import annotations

import argparse
import json
import shutil
import tempfile
from pathlib import Path

CHROMIUM = "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]


def available() -> bool:
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return False
    return Path(CHROMIUM).exists()


def inspect_report(page_path: str | Path, block: str | None = None,
                   screenshot: str | Path | None = None, full_page: bool = False) -> dict:
    """Load ``page_path`` (a file URL, no server), wait for the plots in view, click
    ``block`` in the diagram if given, and return what the page shows: ``errors`` (console
    errors, page errors, requests that left the machine), ``plots`` (plot divs), ``drawn``
    (plots with a plotly SVG), ``traces`` (line traces drawn), and after the click ``shown``
    (the keys of the visible plots), ``shown_drawn``, ``selection`` (the caption)."""
    from playwright.sync_api import sync_playwright

    errors: list[str] = []
    profile = tempfile.mkdtemp(prefix="fmuloop-chromium-")
    try:
        with sync_playwright() as p:
            ctx = p.chromium.launch_persistent_context(
                profile, executable_path=CHROMIUM, headless=True, args=ARGS,
                viewport={"width": 1400, "height": 1000})
            page = ctx.new_page()
            page.on("console", lambda m: errors.append(f"console {m.type}: {m.text}")
                    if m.type in ("error", "warning") else None)
            page.on("pageerror", lambda e: errors.append(f"page error: {e}"))
            page.on("request", lambda r: errors.append(f"network request: {r.url}")
                    if not r.url.startswith(("file:", "data:", "blob:", "about:")) else None)
            page.goto(Path(page_path).resolve().as_uri())
            page.evaluate("document.getElementById('signals').scrollIntoView()")  # lazy plots
            page.wait_for_function("document.querySelectorAll('.plot .main-svg').length > 0 "
                                   "|| document.querySelectorAll('.plot').length === 0",
                                   timeout=30000)
            out = page.evaluate("""() => ({
                plots: document.querySelectorAll('.plot').length,
                drawn: document.querySelectorAll('.plot .main-svg').length > 0 ?
                    new Set([...document.querySelectorAll('.plot .main-svg')].map(
                        s => s.closest('.plot').id)).size : 0,
                traces: document.querySelectorAll('.plot .scatterlayer .trace').length,
                blocks: [...document.querySelectorAll('.diagram g.block')].map(
                    g => g.dataset.block)})""")
            if block is not None:
                page.click(f"#block-{block} rect.block-box")
                page.wait_for_timeout(300)
                page.wait_for_function(
                    "[...document.querySelectorAll('.plot:not(.hidden)')].every("
                    "d => d.querySelector('.main-svg'))", timeout=30000)
                out.update(page.evaluate("""() => ({
                    shown: [...document.querySelectorAll('.plot:not(.hidden)')].map(
                        d => d.dataset.key),
                    shown_drawn: [...document.querySelectorAll('.plot:not(.hidden)')].filter(
                        d => d.querySelector('.main-svg .scatterlayer .trace')).length,
                    selection: document.getElementById('selection-text').textContent,
                    selected: [...document.querySelectorAll('.diagram g.block.selected')].map(
                        g => g.dataset.block)})"""))
            if screenshot is not None:
                page.screenshot(path=str(screenshot), full_page=full_page)
            ctx.close()
    finally:
        shutil.rmtree(profile, ignore_errors=True)
    out["errors"] = errors
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("page")
    ap.add_argument("--block")
    ap.add_argument("-o", "--screenshot")
    ap.add_argument("--full-page", action="store_true", help="the whole page, not the view")
    a = ap.parse_args()
    print(json.dumps(inspect_report(a.page, a.block, a.screenshot, a.full_page), indent=2))
