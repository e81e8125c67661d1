"""``--write-docs``: a bench script's report written into its section of docs/benchmarks.md.

Every bench script ends with ``raise SystemExit(run(main, __file__))``. With ``--write-docs``
among its arguments, what the script prints is also written, with the command, the date, the
machine (CPU, cores, load average at the start), the versions and the commit, between the
markers ``<!-- bench:NAME begin -->`` and ``<!-- bench:NAME end -->`` of the page (the section
is added, in name order, if the page has none yet). The page's figures are the scripts' own
output, never typed in.
"""
from __future__ import annotations

import datetime
import os
import platform
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "benchmarks.md"
FLAG = "--write-docs"


class _Tee:
    """Writes to the terminal and keeps a copy."""

    def __init__(self, stream):
        self.stream, self.parts = stream, []

    def write(self, s):
        self.parts.append(s)
        return self.stream.write(s)

    def flush(self):
        self.stream.flush()

    def __getattr__(self, name):
        return getattr(self.stream, name)


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _versions() -> str:
    from importlib import metadata
    out = [f"Python {platform.python_version()}"]
    for pkg in ("numpy", "numba", "fmpy"):
        try:
            out.append(f"{pkg} {metadata.version(pkg)}")
        except metadata.PackageNotFoundError:
            pass
    return ", ".join(out)


def _commit() -> str:
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                             capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=ROOT, capture_output=True, text=True, timeout=10).stdout
        return (rev + (" with local changes" if dirty.strip() else "")) or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def machine() -> str:
    """One line on where and when a report was made."""
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return (f"{now}; {_cpu()}, {os.cpu_count()} CPUs, load average {load:.1f} at the start; "
            f"{platform.system()} {platform.release()}; {_versions()}; commit {_commit()}")


def section(name: str, command: str, where: str, output: str) -> str:
    return (f"<!-- bench:{name} begin -->\n## {name}\n\n`{command}`, {where}\n\n```\n"
            f"{output.rstrip()}\n```\n<!-- bench:{name} end -->\n")


def write_section(name: str, text: str, page: Path = PAGE) -> None:
    """Put ``text`` (a ``section``) in place of ``name``'s section of ``page``."""
    old = page.read_text() if page.exists() else "# Benchmarks\n"
    pat = re.compile(rf"<!-- bench:{re.escape(name)} begin -->.*?<!-- bench:{re.escape(name)} "
                     r"end -->\n", re.S)
    if pat.search(old):
        new = pat.sub(lambda _: text, old)
    else:
        names = re.findall(r"<!-- bench:(\S+) begin -->", old)
        later = [n for n in names if n > name]
        if later:
            at = old.index(f"<!-- bench:{later[0]} begin -->")
            new = old[:at] + text + "\n" + old[at:]
        else:
            new = old.rstrip("\n") + "\n\n" + text
    tmp = page.with_suffix(".md.tmp")
    tmp.write_text(new)
    tmp.replace(page)


def run(main, file: str, name: str | None = None):
    """Run a bench script's ``main``; with ``--write-docs``, write its report into the page
    (into the section ``name``, default the script's name: a mode with a report of its own)."""
    if FLAG not in sys.argv:
        return main()
    sys.argv.remove(FLAG)
    name = name or Path(file).stem
    command = " ".join(["python", f"bench/{Path(file).name}", *sys.argv[1:]])
    where = machine()
    tee = _Tee(sys.stdout)
    sys.stdout = tee
    try:
        code = main()
    finally:
        sys.stdout = tee.stream
    write_section(name, section(name, command, where, "".join(tee.parts)))
    print(f"wrote the {name} section of {PAGE.relative_to(ROOT)}")
    return code
