"""What is published when the process of a supervised run died: every step it completed
(the flushed signals and the rows still in its shared chunk, the metrics over exactly those
steps), what ``run.json`` says (signal or exit code, the stack at the fault), and the leftovers
of a run whose supervisor died too."""
from __future__ import annotations

import json
import os
import re
import signal
from pathlib import Path

import numpy as np

from fmuloop.input_files import is_regular
from fmuloop.runner.results.atomic import write_json_atomic
from fmuloop.runner.results.metrics import Metrics
from fmuloop.runner.results.recorder import publish_partial
from fmuloop.runner.results.run_folder import run_folder, wrote
from fmuloop.runner.results.step_rows import StepRows, logged_mask

__all__ = ["amend_status", "crash_details", "describe_exit", "fault_frame",
           "publish_flushed", "publish_orphan"]

def publish_orphan(out_dir: str | os.PathLike, message: str) -> None:
    """Publish what a run whose supervisor died too (a sweep worker killed) left in
    ``out_dir``: its output folder is taken over (``adopt``), the signals cut to complete
    rows (columns from the ``.part`` header) and ``run.json`` with status ``crashed`` and
    ``message`` are written, and the temporary files its manifest lists are removed."""
    out = Path(out_dir)
    if not out.is_dir() or out.is_symlink():
        return
    with run_folder(out, adopt=True) as folder:
        part, columns = out / "signals.csv.part", []
        if is_regular(part):
            with open(part, "rb") as fh:
                head = fh.readline(1 << 20).decode("ascii", "replace").strip().split(",")
            columns = head[1:] if head[:1] == ["t"] and len(head) > 1 else []
        rows, last = 0, None
        if is_regular(part) or is_regular(out / "signals.csv"):
            paths, rows, last = publish_partial(out, columns)
            wrote(*paths.values())
        wrote(write_json_atomic(out / "run.json", {"status": "crashed", "message": message,
                                                   "t_end": last, "rows": rows}))
        folder.drop_adopted()


def publish_flushed(out: Path, c, rows: StepRows, flushed: dict | None) -> dict:
    """Publish every step that the dead child of the compiled diagram ``c`` completed into
    ``out``: the signals it flushed (complete rows) and then the logged rows still in its
    chunk ``rows``; ``metrics.json`` from the metrics state of its last flush mark
    (``flushed``, ``StepRows.flushed``: ``steps``, ``last_step``, ``t``, ``rows``, ``metrics``; None before its first
    flush) continued over the steps in the chunk. The signals, the metrics and the returned
    ``t_end`` / ``steps`` (for ``run.json``) end at the same step."""
    sim = c.diagram.spec.simulation
    ncol = len(c.columns)
    extra = rows.after(flushed["t"] if flushed else None)
    metrics = Metrics(c.metric_specs)
    if flushed:
        metrics.restore(flushed["metrics"])
    if len(extra):
        metrics.record_rows(extra[:, 0], extra[:, 1 + ncol:])
    first = flushed["last_step"] + 1 if flushed else 0
    steps = first + np.arange(len(extra))
    logged = extra[logged_mask(steps, sim.log_interval), :1 + ncol]
    fmt = sim.format
    paths, nrows, _ = publish_partial(out, c.columns,
                                      (fmt,) if isinstance(fmt, str) else tuple(fmt),
                                      extra=logged, first_row=flushed["rows"] if flushed else 0)
    wrote(*paths.values(), write_json_atomic(out / "metrics.json", metrics.results()))
    if len(extra):
        t_end, last = float(extra[-1, 0]), int(steps[-1])
    elif flushed:
        t_end, last = flushed["t"], flushed["last_step"]
    else:
        t_end, last = sim.start_time, 0
    done = bool(len(extra)) or flushed is not None
    return {"t_end": t_end, "steps": last if done else 0, "rows": nrows,
            "metrics_partial": True, "metrics_up_to_t": t_end if done else None}


def crash_details(msg: str, code: int, fault: str, fmus: list[str]) -> dict:
    """What ``run.json`` says of a child that died: message, signal or exit code, FMU blocks,
    the Python stack at the fault."""
    return {"message": msg, **_exit_details(code), "fmu_blocks": fmus,
            "fault_traceback": _fault_lines(fault)}

def amend_status(out: Path, status: str, msg: str, fmus: list[str], t: float,
                 **extra) -> None:
    """Change the status of the ``run.json`` the child wrote (it stopped at ``t``)."""
    path = out / "run.json"
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        info = {}
    info.update({"status": status, "message": msg, "fmu_blocks": fmus,
                 "metrics_partial": True, "metrics_up_to_t": info.get("t_end", t), **extra})
    write_json_atomic(path, info)


def describe_exit(code: int, killed: bool) -> str:
    """How the child ended, for a message: 'exited with code 3', 'was killed by signal ...'."""
    if code >= 0:
        return f"exited with code {code}"
    sig = -code
    try:
        name = signal.Signals(sig).name
    except ValueError:
        name = f"signal {sig}"
    oom = "; the kernel's out-of-memory killer sends it" if sig == signal.SIGKILL \
        and not killed else ""
    return f"was killed by signal {name} ({sig}{oom})"


def _exit_details(code: int) -> dict:
    if code >= 0:
        return {"exit_code": code, "signal": None}
    try:
        name = signal.Signals(-code).name
    except ValueError:
        name = str(-code)
    return {"exit_code": None, "signal": name, "signal_number": -code}


def _fault_lines(fault: str) -> list[str]:
    """The faulthandler report without its list of extension modules."""
    return [ln for ln in fault.splitlines() if ln.strip()
            and not ln.startswith("Extension modules:")]


def fault_frame(fault: str) -> str:
    """``function (file:line)`` of the innermost Python frame at the fault, or ''."""
    m = re.search(r'^\s+File "([^"]+)", line (\d+) in (\S+)', fault, re.M)
    return f"{m.group(3)} ({Path(m.group(1)).name}:{m.group(2)})" if m else ""
