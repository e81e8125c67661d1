"""Benchmark: issue 25's hostile inputs, before (the commit the issue was filed against) and now.

    python bench/bench_hostile_inputs.py [--base COMMIT] [--timeout 20] [--as-mb 3000]

Each case runs the real command line in a fresh process under an address-space limit
(``--as-mb``) and is killed after ``--timeout`` seconds: first with the package of ``--base``
(A, exported with ``git archive`` as compare_checkouts.py does), then with this checkout (B).
Printed per side: the exit code (``kill`` when the timeout ended it), wall seconds, peak
resident MB (``VmHWM`` at exit, or ``ru_maxrss`` of a killed process), the MB it wrote to
disk (``ru_oublock``) and the start of the last line of stderr. The inputs are built here
(archives, XML, FIFOs), scaled to what a shared machine takes: the issue's 1.5 GB expansions
are 600 MB, its 3 GB resource 1 GB.
"""
from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

from compare_checkouts import export, site  # noqa: E402  (bench/, next to this script)
from docs_report import run  # noqa: E402  (bench/docs_report.py, next to this script)

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.cli.bounded import CLI  # noqa: E402  (fmuloop, writing its own peak at exit)

BASE = "95faa42"                      # where issue 25's branch started
MB = 1_000_000
MD_HEAD = ('<?xml version="1.0" encoding="UTF-8"?>\n'
           '<fmiModelDescription fmiVersion="2.0" modelName="m" guid="{1}">\n'
           '  <CoSimulation modelIdentifier="m"/>\n')
MD_TAIL = '  <ModelStructure/>\n</fmiModelDescription>\n'
SSD_HEAD = ('<?xml version="1.0" encoding="UTF-8"?>\n<ssd:SystemStructureDescription '
            'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
            'version="1.0" name="s">\n')


def zeros(f, n: int) -> None:
    for k in range(0, n, MB):
        f.write(bytes(min(MB, n - k)))


def build_inputs(w: Path, fmu: Path) -> list[tuple[str, list[str]]]:
    """The cases: (name, arguments of fmuloop), their files made in ``w``."""
    fifo = w / "pipe.fmu"
    os.mkfifo(fifo)
    with zipfile.ZipFile(w / "vars.fmu", "w", zipfile.ZIP_DEFLATED) as z, \
            z.open("modelDescription.xml", "w") as f:
        f.write(MD_HEAD.encode() + b"<ModelVariables>\n")
        for k in range(0, 800_000, 1000):
            f.write("".join(f'<ScalarVariable name="v{i}" valueReference="{i}"><Real/>'
                            f'</ScalarVariable>\n' for i in range(k, k + 1000)).encode())
        f.write(b"</ModelVariables>\n" + MD_TAIL.encode())
    with zipfile.ZipFile(w / "mdbomb.fmu", "w", zipfile.ZIP_DEFLATED) as z, \
            z.open("modelDescription.xml", "w") as f:
        f.write(MD_HEAD.encode() + b"<!--")
        zeros(f, 600 * MB)
        f.write(b"-->" + MD_TAIL.encode())
    with zipfile.ZipFile(w / "ssdbomb.ssp", "w", zipfile.ZIP_DEFLATED) as z, \
            z.open("SystemStructure.ssd", "w") as f:
        f.write(SSD_HEAD.encode() + b"<!--")
        zeros(f, 600 * MB)
        f.write(b"-->\n</ssd:SystemStructureDescription>\n")
    with zipfile.ZipFile(fmu) as zi, \
            zipfile.ZipFile(w / "resource.fmu", "w", zipfile.ZIP_DEFLATED) as zo:
        for item in zi.infolist():
            zo.writestr(item, zi.read(item.filename))
        with zo.open("resources/zeros.bin", "w") as f:
            zeros(f, 1000 * MB)
    (w / "robot.yaml").write_text(f"""\
simulation: {{stop_time: 0.01, step: 1.0e-3, solver: rk4}}
blocks:
  ref:   {{type: trajectory, params: {{q: ["0.5*sin(2*t)", "0.5*cos(2*t)"]}}}}
  plant: {{type: fmu, path: resource.fmu, kind: cs, inputs: {{u: [tau1, tau2]}},
           outputs: {{x: [q1, q2, dq1, dq2]}}}}
  ctrl:  {{type: pd_controller, params: {{kp: 20, kd: 10}}}}
connections: [ref.q -> ctrl.q_d, ref.dq -> ctrl.dq_d, "plant.x[0:2] -> ctrl.q",
              "plant.x[2:4] -> ctrl.dq", ctrl.u -> plant.u]
""")
    os.mkfifo(w / "base.yaml")
    (w / "extends.yaml").write_text("extends: base.yaml\nsimulation: {stop_time: 1}\n")
    (w / "grid.yaml").write_text("grid:\n" + "".join(
        f"  blocks.ctrl.params.{k}: [{', '.join(str(i) for i in range(1, 101))}]\n"
        for k in ("kp", "kd")) + "  simulation.seed: [" + ", ".join(
        str(i) for i in range(100)) + "]\n")
    pd = str(ROOT / "diagrams" / "pd_robot.yaml")
    return [
        ("fmu info /dev/zero", ["fmu", "info", "/dev/zero"]),
        ("ssp import /dev/zero", ["ssp", "import", "/dev/zero", "-o", "imp/d.yaml"]),
        ("fmu info FIFO", ["fmu", "info", str(fifo)]),
        ("run, extends: a FIFO", ["run", str(w / "extends.yaml"), "--out", "out"]),
        ("fmu info 800000 variables", ["fmu", "info", str(w / "vars.fmu")]),
        ("fmu info 600 MB XML", ["fmu", "info", str(w / "mdbomb.fmu")]),
        ("ssp import 600 MB SSD", ["ssp", "import", str(w / "ssdbomb.ssp"), "-o", "imp/d.yaml"]),
        ("validate, 1 GB resource", ["validate", str(w / "robot.yaml")]),
        ("sweep of 10^6 variants", ["sweep", pd, str(w / "grid.yaml"), "--out", "sw"]),
    ]


def probe(args: list[str], cwd: Path, pythonpath: Path | None, timeout: float,
          as_mb: int) -> tuple[str, float, float, float, str]:
    """(exit code or 'kill', wall s, peak MB, MB written to disk, last stderr line) of
    ``fmuloop ARGS``."""
    fd, peak = tempfile.mkstemp(prefix="hostile-peak-")
    os.close(fd)
    env = {**os.environ, "FMULOOP_PROBE_PEAK": peak}
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    limit = as_mb * 1024 * 1024

    def pre():
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    with tempfile.TemporaryFile() as err:
        t0 = time.monotonic()
        p = subprocess.Popen([sys.executable, "-c", CLI, *args], cwd=cwd, env=env,
                             stdout=subprocess.DEVNULL, stderr=err, preexec_fn=pre)
        rc = None
        while rc is None:
            pid, status, usage = os.wait4(p.pid, os.WNOHANG)
            if pid:
                rc = str(os.waitstatus_to_exitcode(status))
            elif time.monotonic() - t0 > timeout:
                p.kill()
                _, status, usage = os.wait4(p.pid, 0)
                rc = "kill"
            else:
                time.sleep(0.02)
        p.returncode = 0                  # reaped here
        seconds = time.monotonic() - t0
        err.seek(0)
        text = err.read().decode(errors="replace")
    try:
        mb = int(Path(peak).read_text()) / 1024
    except ValueError:
        mb = usage.ru_maxrss / 1024       # killed before its exit handler ran
    os.unlink(peak)
    lines = text.strip().splitlines()
    return rc, seconds, mb, usage.ru_oublock * 512 / MB, (lines[-1] if lines else "")[:80]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--base", default=BASE)
    ap.add_argument("--timeout", type=float, default=20.0)
    ap.add_argument("--as-mb", type=int, default=3000)
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench_hostile_") as tmp:
        tmp = Path(tmp)
        fmu = tmp / "robot.fmu"
        subprocess.run([sys.executable, "-m", "fmuloop.runner", "fmu", "build",
                        "two_link_robot", "--fmi", "2", "-o", str(fmu)], check=True,
                       capture_output=True)
        base = site(export(a.base, tmp / "base" / "src"), tmp / "base" / "pkg")
        print(f"A = {a.base} (before), B = this checkout; each killed after {a.timeout:g} s, "
              f"address space {a.as_mb} MB")
        print(f"{'case':26s} {'side':4s} {'exit':>5s} {'s':>6s} {'peak MB':>8s} "
              f"{'disk MB':>8s}  last line")
        (tmp / "w").mkdir()
        for k, (name, args) in enumerate(build_inputs(tmp / "w", fmu)):
            for side, path in (("A", base), ("B", None)):
                cwd = tmp / f"{side}{k}"
                cwd.mkdir()
                rc, s, mb, disk, line = probe(args, cwd, path, a.timeout, a.as_mb)
                print(f"{name:26s} {side:4s} {rc:>5s} {s:6.1f} {mb:8.0f} {disk:8.0f}  {line}",
                      flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(run(main, __file__))
