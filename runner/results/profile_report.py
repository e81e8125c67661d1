"""The report of ``fmuloop run --profile``: a text table and a bar chart (``profile.png``) of
where the run spent its time, per block method and per phase of a step (see
``fmuloop.runner.engine.profile``)."""
from __future__ import annotations

from pathlib import Path

from fmuloop.runner.results.metric_tables import text_table
from fmuloop.runner.results.plots import save_figure_atomic

SOLVER_STEP = "solver step (all stages)"


def phase_rows(profile) -> list[tuple[str, int, float]]:
    """The phases, with the solver's own arithmetic (its step minus its stages) and the
    master loop's own work (the wall time minus the timed phases) apart."""
    rows = [r for r in profile.rows(profile.phases) if r[0] != SOLVER_STEP and r[1]]
    top = sum(s for name, _, s in rows if not name.startswith("solver "))
    step = profile.phases.get(SOLVER_STEP)
    if step is not None and step[0]:
        stages = sum(s for name, _, s in rows if name.startswith("solver "))
        rows.append(("solver arithmetic (X = x0 + h sum a K)", step[0],
                     max(0.0, profile.seconds(step) - stages)))
        top += profile.seconds(step)
    steps = max(r[1] for r in rows) if rows else 0
    rows.append(("master loop (finiteness check, the rest)", steps,
                 max(0.0, profile.wall_s - top)))
    return sorted(rows, key=lambda r: -r[2])


def format_profile(profile) -> str:
    """Two tables: per block method, per phase; time, calls, microseconds per call and share
    of the run's wall time."""
    wall = profile.wall_s or 1e-12

    def table(title, rows):
        body = [[name, f"{n}", f"{1e3 * s:.1f}", f"{1e6 * s / max(n, 1):.2f}",
                 f"{100 * s / wall:.1f} %"] for name, n, s in rows]
        head = [title.split(" ")[1], "calls", "ms", "us/call", "share"]
        return f"{title}\n" + text_table(head, body)
    blocks = [r for r in profile.rows(profile.blocks) if r[1]]
    return (f"profile of {wall:.3f} s of stepping (interpreted backend; the clock's own cost "
            "taken off)\n\n" + table("per block", blocks) + "\n\n"
            + table("per phase", phase_rows(profile)))


def draw_profile(profile, path: Path) -> Path:
    """Horizontal bars of the two tables (ms), one panel each."""
    from matplotlib.figure import Figure

    panels = [("per block (block, type, method)", [r for r in profile.rows(profile.blocks)
                                                    if r[1]]),
              ("per phase of a step", phase_rows(profile))]
    heights = [max(1, len(rows)) for _, rows in panels]
    fig = Figure(figsize=(9, 1.2 + 0.32 * sum(heights)), layout="constrained")
    axes = fig.subplots(2, 1, gridspec_kw={"height_ratios": heights})
    for ax, (title, rows) in zip(axes, panels):
        names = [r[0] for r in rows][::-1]
        ms = [1e3 * r[2] for r in rows][::-1]
        ax.barh(names, ms, color="tab:blue")
        ax.set_title(title, fontsize=10, loc="left")
        ax.set_xlabel("ms")
        ax.tick_params(axis="y", labelsize=8)
        ax.grid(axis="x", alpha=0.3)
    fig.suptitle(f"where {profile.wall_s:.3f} s of stepping went")
    return save_figure_atomic(fig, Path(path))
