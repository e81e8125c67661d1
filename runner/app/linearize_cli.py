"""``fmuloop linearize``: the command-line face of :mod:`linearize` (report, files, Bode plot).

    fmuloop linearize DIAGRAM --inputs block.port[...] ... --outputs block.port[...] ...
                      [--at T] [--dt DT] [--nonsmooth error|drop] [-o FILE.npz|.mat]
                      [--bode FILE.png] [--hz] [--set KEY=VALUE ...]
"""
from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np

from fmuloop.errors import LinearizationError


def add_parser(diagram_cmd) -> None:
    """Register the subcommand on the CLI's parser (``diagram_cmd`` adds DIAGRAM and --set)."""
    c = diagram_cmd("linearize", "Jacobian linearisation about the state at time T: poles, "
                    "zeros, DC gain, Bode plot, A/B/C/D to .npz/.mat")
    c.add_argument("--inputs", nargs="+", action="extend", required=True,
                   metavar="BLOCK.PORT[i]", help="ports opened for perturbation inputs (an "
                   "input port is cut from its wire; an output port is replaced for its readers)")
    c.add_argument("--outputs", nargs="+", action="extend", required=True,
                   metavar="BLOCK.PORT[i]", help="ports read as outputs")
    c.add_argument("--at", type=float, metavar="T", help="operating point: the state the "
                   "diagram reaches at time T (default: the start time)")
    c.add_argument("--dt", type=float, metavar="DT", help="discrete-time linearisation at "
                   "this period (needed when sampled blocks lie in the loop)")
    c.add_argument("--nonsmooth", choices=["error", "drop"], default="error",
                   help="a jump (sgn) at the operating point: refuse (default) or leave it "
                        "out and linearise the continuous part")
    c.add_argument("-o", "--output", metavar="FILE", help="save A, B, C, D, dt, the names and "
                   "the operating point (.npz or .mat)")
    c.add_argument("--bode", metavar="FILE.png", help="Bode plot of every input -> output "
                   "channel on one magnitude/phase pair")
    c.add_argument("--hz", action="store_true", help="Bode frequency axis in Hz (default rad/s)")


def _complex(z: complex) -> str:
    z = complex(z)
    if abs(z.imag) <= 1e-12 * max(1.0, abs(z)):
        return f"{z.real:.6g}"
    return f"{z.real:.6g}{'+' if z.imag >= 0 else '-'}{abs(z.imag):.6g}j"


def _roots(r) -> str:
    r = sorted(np.asarray(r, dtype=complex).ravel(), key=lambda z: (z.real, z.imag))
    return ", ".join(_complex(z) for z in r) if r else "none"


def format_report(lin, file: str) -> str:
    """Poles, zeros and the DC gain table of a :class:`Linearization`."""
    import control

    ss = lin.sys
    kind = f"discrete time, dt = {lin.dt:g} s" if lin.dt else "continuous time"
    lines = [f"{file}: linearised at t = {lin.t:g} s ({kind}): {ss.nstates} states, "
             f"{ss.ninputs} inputs, {ss.noutputs} outputs"]
    if lin.exact:
        lines.append(f"exact (linear) blocks: {', '.join(lin.exact)}; the others by central "
                     "differences")
    lines.append(f"poles: {_roots(ss.poles())}")
    try:
        lines.append(f"zeros: {_roots(control.zeros(ss))}")
    except Exception as err:  # python-control / slycot limits: report, do not fail the run
        lines.append(f"zeros: not computed ({err})")
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        try:
            K = np.atleast_2d(np.real_if_close(ss.dcgain()))
            K = np.asarray(K).reshape(ss.noutputs, ss.ninputs)
        except (np.linalg.LinAlgError, ValueError):
            K = np.full((ss.noutputs, ss.ninputs), np.inf)
    lines.append("DC gain (rows: outputs, columns: inputs):")
    w = max(12, *(len(n) for n in lin.inputs))
    lines.append(" " * max(len(n) for n in lin.outputs) + "  " +
                 "  ".join(f"{n:>{w}}" for n in lin.inputs))
    for name, row in zip(lin.outputs, K):
        lines.append(f"{name:{max(len(n) for n in lin.outputs)}}  " +
                     "  ".join(f"{_complex(v):>{w}}" for v in row))
    return "\n".join(lines)


def file_arrays(lin) -> dict:
    """The arrays ``-o`` saves (see ``blocks/ltifile.py``)."""
    s = lin.sys
    return {"A": np.asarray(s.A), "B": np.asarray(s.B), "C": np.asarray(s.C),
            "D": np.asarray(s.D), "dt": np.float64(lin.dt or 0.0),
            "states": np.array(lin.states, dtype=str), "inputs": np.array(lin.inputs, dtype=str),
            "outputs": np.array(lin.outputs, dtype=str), "t": np.float64(lin.t),
            "x0": lin.x, "u0": lin.u, "y0": lin.y}


def save(lin, path: Path) -> Path:
    from fmuloop.blocks.ltifile import lti_file_bytes
    from fmuloop.runner.results.atomic import write_bytes_atomic

    suffix = path.suffix.lower()
    if suffix not in (".npz", ".mat"):
        raise LinearizationError(f"-o {path}: expected a .npz or .mat file name")
    return write_bytes_atomic(path, lti_file_bytes(suffix, file_arrays(lin)))


def bode_figure(systems, labels, hz: bool = False, title: str = ""):
    """Magnitude and phase of every (system, input, output) channel on one pair of axes."""
    import control
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 6), layout="constrained")
    ax_m, ax_p = fig.subplots(2, 1, sharex=True)
    for lti, label in zip(systems, labels):
        resp = control.frequency_response(lti)
        w = np.asarray(resp.omega) / (2 * np.pi if hz else 1.0)
        mag = np.asarray(resp.magnitude).reshape(lti.noutputs, lti.ninputs, -1)
        ph = np.unwrap(np.asarray(resp.phase).reshape(lti.noutputs, lti.ninputs, -1), axis=-1)
        for i in range(lti.noutputs):
            for j in range(lti.ninputs):
                name = label(i, j) if callable(label) else label
                ax_m.loglog(w, mag[i, j], label=name, lw=1.2)
                ax_p.semilogx(w, np.degrees(ph[i, j]), lw=1.2)
    ax_m.set_ylabel("magnitude")
    ax_p.set_ylabel("phase (deg)")
    ax_p.set_xlabel("frequency (Hz)" if hz else "frequency (rad/s)")
    for ax in (ax_m, ax_p):
        ax.grid(True, which="both", alpha=0.3)
    ax_m.legend(fontsize=8, loc="best")
    if title:
        ax_m.set_title(title, fontsize=10)
    return fig


def run(a) -> int:
    from fmuloop.runner.app.api import load_diagram
    from fmuloop.runner.app.linearize import linearize_diagram
    from fmuloop.runner.results.plots import save_figure_atomic

    d = load_diagram(a.diagram, a.overrides)
    lin = linearize_diagram(d, a.inputs, a.outputs, at=a.at, dt=a.dt, nonsmooth=a.nonsmooth)
    print(format_report(lin, d.file))
    for note in lin.notes:
        print(f"fmuloop: note: {note}", file=sys.stderr)
    if a.output:
        print(f"wrote {save(lin, Path(a.output))}")
    if a.bode:
        fig = bode_figure([lin.sys], [lambda i, j: f"{lin.inputs[j]} -> {lin.outputs[i]}"],
                          hz=a.hz, title=f"{d.name}: linearised at t = {lin.t:g} s")
        print(f"wrote {save_figure_atomic(fig, Path(a.bode))}")
    return 0
