"""Running the real command line on hostile input, measured: a fresh process under an address
space limit, its exit code, stdout, stderr, wall seconds and peak resident memory (its own,
from ``wait4``), and a checksum of a sentinel tree that nothing may change."""
from __future__ import annotations

import hashlib
import os
import resource
import stat
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

#: address space of a probed command (Python, numpy, scipy and fmpy take ~1 GB of it)
AS_LIMIT_MB = 3000


@dataclass
class Probe:
    rc: int
    stdout: str
    stderr: str
    seconds: float
    peak_mb: float

    @property
    def line(self) -> str:
        """The one error line (asserting there is exactly one, and no traceback)."""
        lines = self.stderr.strip().splitlines()
        assert "Traceback" not in self.stderr, self.stderr
        errs = [ln for ln in lines if ln.startswith("fmuloop: error: ")]
        assert len(errs) == 1, self.stderr
        return errs[0]


#: run in the probed process: at exit it writes its own peak resident size (``VmHWM``, of the
#: program after exec: ``ru_maxrss`` would also count the test process it was forked from)
PEAK = """\
import atexit, os
def _peak():
    with open("/proc/self/status") as f:
        kb = next(ln.split()[1] for ln in f if ln.startswith("VmHWM"))
    with open(os.environ["FMULOOP_PROBE_PEAK"], "w") as f:
        f.write(kb)
atexit.register(_peak)
"""
CLI = PEAK + "import runpy, sys\nsys.argv[0] = 'fmuloop'\n" \
    "runpy.run_module('fmuloop.runner', run_name='__main__')\n"


def probe(*args, cwd=None, timeout: float = 120, as_mb: int = AS_LIMIT_MB,
          env: dict | None = None, code: str | None = None) -> Probe:
    """``fmuloop ARGS`` in a fresh process (``python -m fmuloop.runner``; with ``code``:
    ``python -c CODE ARGS``), its address space limited to ``as_mb``; killed after
    ``timeout`` s."""
    limit = as_mb * 1024 * 1024
    cmd = [sys.executable, "-c", PEAK + code if code is not None else CLI]
    fd, peak_file = tempfile.mkstemp(prefix="probe-peak-")
    os.close(fd)
    env = {**(env or {}), "FMULOOP_PROBE_PEAK": peak_file}

    def preexec():
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    t0 = time.monotonic()
    p = subprocess.Popen([*cmd, *map(str, args)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=cwd,
                         env={**os.environ, **(env or {})}, preexec_fn=preexec)
    out: dict[str, bytes] = {}
    readers = [threading.Thread(target=lambda k=k, f=f: out.__setitem__(k, f.read()))
               for k, f in (("out", p.stdout), ("err", p.stderr))]
    for r in readers:
        r.start()
    timer = threading.Timer(timeout, p.kill)
    timer.start()
    try:
        _, status, usage = os.wait4(p.pid, 0)
    finally:
        timer.cancel()
    p.returncode = os.waitstatus_to_exitcode(status)
    for r in readers:
        r.join()
    seconds = time.monotonic() - t0
    assert seconds < timeout, f"killed after {timeout} s"
    try:
        peak = int(Path(peak_file).read_text()) / 1024
    except ValueError:                       # killed before its exit: the upper bound
        peak = usage.ru_maxrss / 1024
    finally:
        os.unlink(peak_file)
    return Probe(p.returncode, out["out"].decode(errors="replace"),
                 out["err"].decode(errors="replace"), seconds, peak)


def tree_digest(root: Path) -> str:
    """A checksum of everything under ``root`` (names, kinds, modes, link targets, contents),
    without following links."""
    h = hashlib.sha256()
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        dirnames.sort()
        for name in sorted(dirnames + filenames):
            p = Path(dirpath) / name
            st = os.lstat(p)
            h.update(f"{p.relative_to(root)}|{stat.S_IFMT(st.st_mode)}|"
                     f"{stat.S_IMODE(st.st_mode)}".encode())
            if stat.S_ISLNK(st.st_mode):
                h.update(os.readlink(p).encode())
            elif stat.S_ISREG(st.st_mode):
                h.update(p.read_bytes())
    return h.hexdigest()


def sentinel_tree(root: Path) -> Path:
    """A folder of files that look like fmuloop's (results, temporary files, a hidden
    folder) which a command writing elsewhere must leave as they are."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "signals.csv").write_text("t,x\n0,1\n")
    (root / "run.json").write_text('{"status": "mine"}\n')
    (root / ".notes.part").write_text("my notes\n")
    (root / ".bashrc").write_text("export A=1\n")
    (root / ".fmuloop-tmp-mine").mkdir(exist_ok=True)
    (root / ".fmuloop-tmp-mine" / "keep").write_text("keep\n")
    (root / "sub").mkdir(exist_ok=True)
    (root / "sub" / "data.bin").write_bytes(bytes(range(256)))
    return root


#: the most a refused command may take: it reads nothing of the hostile input
SECONDS, PEAK_MB = 40, 400


def refused(p: Probe, *needles: str, seconds: float = SECONDS, peak_mb: float = PEAK_MB,
            max_chars: int = 2500) -> str:
    """The one error line of a refused probe (exit code 1, no traceback), asserting it holds
    every needle, is bounded in length and came fast, in bounded memory."""
    assert p.rc == 1, (p.rc, p.stderr)
    line = p.line
    for n in needles:
        assert n in line, (n, line)
    assert len(line) < max_chars and p.seconds < seconds and p.peak_mb < peak_mb, \
        (len(line), p.seconds, p.peak_mb)
    return line
