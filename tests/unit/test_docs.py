"""The README is the front door and the docs/ pages hold the rest: the README stays short and
links every page, links between the pages resolve, the architecture page's map matches the
tree (every module of core/ and runner/ is on it, every file it names exists) and the user
guide's Python API block runs."""
from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
LINK = re.compile(r"\]\(([^)#\s]+\.md)(#[^)\s]*)?\)")


def test_the_readme_is_short_and_links_every_page():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 250
    linked = {m.group(1) for m in LINK.finditer(readme)}
    pages = {f"docs/{p.name}" for p in DOCS.glob("*.md")}
    assert pages and pages <= linked, pages - linked


def _anchors(text: str) -> set[str]:
    """GitHub's anchors of the headings of a Markdown text."""
    heads = [ln.lstrip("#").strip() for ln in text.splitlines() if re.match(r"#+ ", ln)]
    return {re.sub(r"[^\w\- ]", "", h.lower()).replace(" ", "-") for h in heads}


def test_every_link_between_the_pages_resolves():
    for page in [ROOT / "README.md", *DOCS.glob("*.md")]:
        for m in LINK.finditer(page.read_text()):
            target = (page.parent / m.group(1)).resolve()
            assert target.is_file(), f"{page.name}: {m.group(1)}"
            if m.group(2):
                assert m.group(2)[1:] in _anchors(target.read_text()), \
                    f"{page.name}: {m.group(1)}{m.group(2)}"


def architecture_block() -> str:
    text = (DOCS / "architecture.md").read_text()
    section = text[text.index("## The map"):]
    return section[section.index("```") + 3:].split("```", 1)[0]


def test_every_runner_and_core_module_is_on_the_map():
    block = architecture_block()
    for folder in ("core", "runner"):
        for f in (ROOT / folder).rglob("*.py"):
            if f.name in ("__init__.py", "__main__.py") or "solvers" in f.parts:
                continue
            assert re.search(rf"\b{re.escape(f.name)}\b", block), f"{f} is not on the map"


def test_every_file_on_the_map_exists():
    names = set(re.findall(r"\b([a-z_]+\.py)\b", architecture_block()))
    existing = {f.name for folder in ("core", "blocks", "fmus", "runner", "studies")
                for f in (ROOT / folder).rglob("*.py")}
    assert names and not names - existing, names - existing


def python_api_example() -> str:
    text = (DOCS / "guide.md").read_text()
    section = text[text.index("## Python API"):]
    return section[section.index("```python\n") + 10:].split("```", 1)[0]


def test_the_python_api_example_runs_and_writes_nothing(tmp_path, monkeypatch, capsys):
    """The guide's Python API block, executed as a notebook user pastes it (in a folder
    holding the diagrams), with the numbers it prints."""
    import numpy as np

    (tmp_path / "diagrams").symlink_to(ROOT / "diagrams")
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    exec(compile(python_api_example(), "docs/guide.md", "exec"), ns)
    assert [p.name for p in tmp_path.iterdir()] == ["diagrams"]       # nothing written
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].startswith("q(2) = [") and "rms error [" in printed[0]
    assert printed[1].startswith("(2001, 8) ['pd_tracking.png'] [")
    res, q, df, ss = ns["res"], ns["q"], ns["df"], ns["ss"]
    assert q.shape == (2001, 2) and res.t[-1] == 2
    assert res.metrics["q_final"] == q[-1].tolist()
    assert list(df.columns[:2]) == ["plant.q[0]", "plant.q[1]"]
    # kp = 30 (the example's d.set): measured poles of the loop about q = 0
    np.testing.assert_allclose(sorted(ss.poles().real), [-91.0217, -3.9196, -2.4311, -1.7776],
                               rtol=1e-4)
    assert np.all(ss.poles().imag == 0)
