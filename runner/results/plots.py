"""Plots of a run from the YAML ``plots:`` entries: PNG files, or matplotlib ``Figure`` objects
for the Python API (matplotlib's object API, no pyplot state).

Each entry ``{file, title, panels: [...]}`` makes one figure with its panels stacked. A panel::

    signals:   [plant.q[0], obs.xhat]   # logged columns or whole ports (one line per element)
    reference: [ref.q[0], ref.q]        # optional, same length (or one entry): plot s - r
    scale: 1.0                          # multiply the plotted values
    kind: time | spectrum               # spectrum: one-sided amplitude spectrum 2|rfft|/N
    window: [t0, t1]                    # time span used (default whole run)
    labels: ["e1", ...]                 # legend entries, one per plotted line
    ylabel, xlabel, title: text
    yscale: linear | log                # default linear (time), log (spectrum)
    fmax: 50                            # spectrum: highest frequency shown (Hz)

Figures are written atomically (temporary file then ``os.replace``).
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from fmuloop.errors import DiagramError
from fmuloop.runner.results.decimate import minmax_decimate
from fmuloop.runner.results.paths import bad_output_name, inside

__all__ = ["make_plots", "draw_figures", "draw_panel", "check_plots", "PANEL_KEYS",
           "signal_lookup", "amplitude_spectrum"]

PANEL_KEYS = {"signals", "reference", "scale", "kind", "window", "labels", "ylabel", "xlabel",
              "title", "yscale", "fmax"}
FIGURE_KEYS = {"file", "title", "panels", "width", "panel_height", "dpi"}
_REF = re.compile(r"^(?P<port>[^\[\]]+?)(\[(?P<a>[0-9]*)(?P<colon>:)?(?P<b>[0-9]*)\])?$")
_MAX_POINTS = 4000   # time plots of longer runs are drawn as a min/max envelope of this many


def _get(obj: Any, key: str, default: Any = None) -> Any:
    if isinstance(obj, Mapping):
        return obj.get(key, default)
    return getattr(obj, key, default)


def _as_list(v: Any) -> list:
    if v is None:
        return []
    return [v] if isinstance(v, str) else list(v)


def _columns_of(name: str, logged: Sequence[str]) -> list[str] | None:
    """Logged column names a reference ``block.port``, ``block.port[i]`` or ``block.port[i:j]``
    stands for, or None if (part of) it is not logged."""
    m = _REF.match(name.strip())
    if not m:
        return None
    port = m.group("port")
    if m.group("a") is None and m.group("colon") is None:           # whole port
        cols = [c for c in logged if c == port or c.startswith(port + "[")]
        return cols or None
    if m.group("colon"):
        a = int(m.group("a") or 0)
        if not m.group("b"):
            have = [c for c in logged if c.startswith(port + "[")]
            idx = sorted(int(c[len(port) + 1:-1]) for c in have)
            b = idx[-1] + 1 if idx else a
        else:
            b = int(m.group("b"))
        want = [f"{port}[{i}]" for i in range(a, b)]
    else:
        want = [f"{port}[{int(m.group('a'))}]"]
    s = set(logged)
    return want if want and all(w in s for w in want) else None


def _diagram_error(path: tuple, msg: str, where: str) -> DiagramError:
    return DiagramError(msg, where=where)


def _check_keys(spec: Any, allowed, path: tuple, where: str, error) -> None:
    if isinstance(spec, Mapping):
        bad = set(spec) - allowed
        if bad:
            raise error(path, f"unknown key(s) {sorted(bad)}; expected some of "
                              f"{sorted(allowed)}", where)


def check_plots(plots_spec: Sequence[Any] | None, logged_columns: Sequence[str],
                stop_time: float | None = None, error: Callable = _diagram_error) -> None:
    """Validate ``plots:`` against the logged columns: raise for a plotted signal that is not
    logged (saying to add it to ``log:``), an unknown key or kind, a missing file name, a plot
    without panels, a panel without signals, a reference list of the wrong length, a window
    that is not finite ``t0 <= t1`` (or, given ``stop_time``, outside ``[0, stop_time]``).
    ``error(path, msg, where)`` makes the exception (``path`` inside ``plots:``, for the line);
    default ``DiagramError(msg, where=where)``."""
    from fmuloop.runner.results.metrics import check_window, window_pair
    for i, fig in enumerate(plots_spec or []):
        where = f"plots[{i}]"
        _check_keys(fig, FIGURE_KEYS, (i,), where, error)
        file = _get(fig, "file")
        if not file or not str(file).lower().endswith(".png"):
            raise error((i, "file"), f"'file' must be a PNG file name like tracking.png, got "
                                     f"{file!r}", where)
        bad = bad_output_name(file, ".png")
        if bad:
            raise error((i, "file"), f"'file' {bad}", where)
        for key in ("title",):
            _check_text(fig, key, (i, key), where, error)
        panels = _get(fig, "panels") or []
        if not panels:
            raise error((i, "panels"), "a plot needs at least one entry in 'panels'", where)
        for j, p in enumerate(panels):
            pw, pp = f"{where} ({file}) panel {j}", (i, "panels", j)
            _check_keys(p, PANEL_KEYS, pp, pw, error)
            kind = _get(p, "kind") or "time"
            if kind not in ("time", "spectrum"):
                raise error(pp + ("kind",), f"kind {kind!r}; expected 'time' or 'spectrum'", pw)
            sigs, refs = _as_list(_get(p, "signals")), _as_list(_get(p, "reference"))
            if not sigs:
                raise error(pp + ("signals",), "a panel needs a non-empty 'signals' list", pw)
            if refs and len(refs) not in (1, len(sigs)):
                raise error(pp + ("reference",), f"'reference' has {len(refs)} entries for "
                            f"{len(sigs)} signals; expected one per signal (or a single one)", pw)
            for name in sigs + refs:
                if _columns_of(str(name), logged_columns) is None:
                    raise error(pp, f"signal {name!r} is plotted but not logged; add it "
                                    f"(or its port) to `log:`", pw)
            if _get(p, "window") is not None:
                try:
                    window_pair(_get(p, "window"), pw)
                    if stop_time is not None:
                        check_window(_get(p, "window"), stop_time, where=pw)
                except DiagramError as err:
                    raise error(pp + ("window",), err.msg, pw) from err
            ys = _get(p, "yscale")
            if ys is not None and ys not in ("linear", "log"):
                raise error(pp + ("yscale",), f"yscale {ys!r}; expected 'linear' or 'log'", pw)
            for key in ("title", "ylabel", "xlabel", "labels"):
                _check_text(p, key, pp + (key,), pw, error)


def _is_math(text: str) -> bool:
    """matplotlib's rule: an even, non-zero number of unescaped dollar signs is mathtext."""
    n = text.count("$") - text.count(r"\$")
    return n > 0 and n % 2 == 0


def _check_text(spec: Any, key: str, path: tuple, where: str, error) -> None:
    """A title or label must be text matplotlib can draw: its mathtext (``$...$``) must
    parse, as matplotlib would only find out while saving the figure."""
    value = _get(spec, key)
    for i, text in enumerate(_as_list(value) if key == "labels" else [value]):
        if not isinstance(text, str) or not _is_math(text):
            continue
        from matplotlib.mathtext import MathTextParser
        try:
            MathTextParser("path").parse(text, dpi=72)
        except (ValueError, RuntimeError) as err:
            lines = str(err).strip().splitlines() or [type(err).__name__]
            what = lines[-1].split("Exception: ", 1)[-1]
            raise error(path + ((i,) if key == "labels" else ()),
                        f"{key} {text!r} is not valid mathtext: {what}", where) from err


def signal_lookup(columns: Sequence[str], signals: Mapping[str, np.ndarray]
                  ) -> Callable[[str], np.ndarray]:
    """A ``name -> (N, k)`` resolver over a recorder's ``columns`` and its grouped ``signals``
    (``Recorder.arrays()[1]``), understanding ``block.port``, ``[i]`` and ``[i:j]``."""
    from fmuloop.runner.results.recorder import group_columns
    where: dict[str, tuple[str, int]] = {}
    for key, idx in group_columns(list(columns)).items():
        for pos, j in enumerate(idx):
            where[columns[j]] = (key, pos)

    def lookup(name: str) -> np.ndarray:
        cols = _columns_of(name, columns)
        if cols is None:
            raise KeyError(name)
        return np.column_stack([signals[where[c][0]][:, where[c][1]] for c in cols])
    return lookup


def _resolve(signals: Mapping[str, np.ndarray] | Callable, name: str) -> np.ndarray:
    if callable(signals) and not isinstance(signals, Mapping):
        arr = np.asarray(signals(name), dtype=float)
    elif name in signals:
        arr = np.asarray(signals[name], dtype=float)
    else:
        m = _REF.match(name)
        port = m.group("port") if m else name
        if not m or port not in signals:
            raise KeyError(f"signal {name!r} not in the results")
        arr = np.asarray(signals[port], dtype=float)
        arr = arr.reshape(arr.shape[0], -1)
        if m.group("colon"):
            arr = arr[:, int(m.group("a") or 0): (int(m.group("b")) if m.group("b") else None)]
        elif m.group("a") is not None:
            arr = arr[:, [int(m.group("a"))]]
    return arr.reshape(arr.shape[0], -1)


def amplitude_spectrum(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One-sided amplitude spectrum of ``x`` (N, k) sampled at ``t``: frequencies (Hz) and
    ``2|rfft(x - mean)|/N`` (a sine of amplitude A shows a peak of height ~A). Non-uniform
    samples are first interpolated onto a uniform grid."""
    t = np.asarray(t, float)
    x = np.asarray(x, float).reshape(len(t), -1)
    if len(t) < 2:
        return np.zeros(1), np.zeros((1, x.shape[1]))
    dt = np.diff(t)
    h = float(np.median(dt))
    if np.ptp(dt) > 1e-6 * h:
        tu = t[0] + h * np.arange(int(round((t[-1] - t[0]) / h)) + 1)
        x = np.column_stack([np.interp(tu, t, x[:, k]) for k in range(x.shape[1])])
    n = x.shape[0]
    amp = 2.0 * np.abs(np.fft.rfft(x - x.mean(axis=0), axis=0)) / n
    return np.fft.rfftfreq(n, h), amp


def _panel(ax, p: Any, t: np.ndarray, signals) -> None:
    sigs, refs = _as_list(_get(p, "signals")), _as_list(_get(p, "reference"))
    if len(refs) == 1 and len(sigs) > 1:
        refs = refs * len(sigs)
    scale = float(_get(p, "scale", 1.0))      # 0 is a value (a zeroed trace), not "absent"
    kind = _get(p, "kind") or "time"
    win = _get(p, "window")
    sel = slice(None)
    if win is not None:
        idx = np.nonzero((t >= float(win[0]) - 1e-9) & (t <= float(win[1]) + 1e-9))[0]
        sel = slice(idx[0], idx[-1] + 1) if len(idx) else slice(0, 0)
    tw = t[sel]
    lines, names = [], []
    for k, name in enumerate(sigs):
        y = _resolve(signals, str(name))[sel]
        label = str(name)
        if refs:
            r = _resolve(signals, str(refs[k]))[sel]
            y = y - r
            label = f"{name} - {refs[k]}"
        y = y * scale
        for c in range(y.shape[1]):
            lines.append(y[:, c])
            names.append(label if y.shape[1] == 1 else f"{label}[{c}]")
    labels = _as_list(_get(p, "labels"))
    if labels:
        names = [str(labels[i]) if i < len(labels) else names[i] for i in range(len(names))]
    if kind == "spectrum":
        if len(tw) >= 2:
            f, amp = amplitude_spectrum(tw, np.column_stack(lines))
            for c, nm in enumerate(names):
                ax.plot(f[1:], amp[1:, c], label=nm, lw=1.0)
            fmax = _get(p, "fmax")
            if fmax is not None:
                ax.set_xlim(0, float(fmax))
        ax.set_yscale(_get(p, "yscale") or "log")
        ax.set_xlabel(_get(p, "xlabel") or "frequency (Hz)")
    else:
        for y, nm in zip(lines, names):
            ax.plot(*minmax_decimate(tw, y, 2 * _MAX_POINTS), label=nm, lw=1.0)
        ax.set_yscale(_get(p, "yscale") or "linear")
        ax.set_xlabel(_get(p, "xlabel") or "t (s)")
    if _get(p, "ylabel"):
        ax.set_ylabel(str(_get(p, "ylabel")))
    if _get(p, "title"):
        ax.set_title(str(_get(p, "title")), fontsize=10)
    ax.grid(True, alpha=0.3)
    if names:
        ax.legend(fontsize=8, loc="best", ncol=min(3, len(names)))


def save_figure_atomic(fig, path: Path, dpi: int = 120) -> Path:
    """``fig.savefig`` to a temporary PNG next to ``path``, then ``os.replace``."""
    from fmuloop.runner.results.atomic import write_atomic
    return write_atomic(path, lambda f: fig.savefig(f, format="png", dpi=dpi))


def _figures(plots_spec: Sequence[Any] | None, t: np.ndarray, signals):
    """``(spec, Figure)`` for every ``plots:`` entry (matplotlib's object API: no pyplot
    state, nothing written)."""
    from matplotlib.figure import Figure
    t = np.asarray(t, dtype=float)
    for fig_spec in plots_spec or []:
        panels = _get(fig_spec, "panels") or []
        width = float(_get(fig_spec, "width", 8.0) or 8.0)
        ph = float(_get(fig_spec, "panel_height", 2.6) or 2.6)
        fig = Figure(figsize=(width, 0.6 + ph * max(1, len(panels))), layout="constrained")
        axes = fig.subplots(max(1, len(panels)), 1, squeeze=False)[:, 0]
        for ax, p in zip(axes, panels):
            _panel(ax, p, t, signals)
        if _get(fig_spec, "title"):
            fig.suptitle(str(_get(fig_spec, "title")))
        yield fig_spec, fig


def draw_figures(plots_spec: Sequence[Any] | None, t: np.ndarray,
                 signals: Mapping[str, np.ndarray] | Callable[[str], np.ndarray]) -> dict:
    """The ``plots:`` entries as matplotlib ``Figure`` objects keyed by their file name, drawn
    as :func:`make_plots` draws them, without writing anything."""
    return {str(_get(spec, "file")): fig for spec, fig in _figures(plots_spec, t, signals)}


def draw_panel(panel: Mapping[str, Any], t: np.ndarray, signals, title: str = ""):
    """One panel (the keys of a ``plots:`` panel) as a ``Figure`` of its own."""
    return next(_figures([{"title": title, "panels": [panel]}], t, signals))[1]


def make_plots(plots_spec: Sequence[Any] | None, t: np.ndarray,
               signals: Mapping[str, np.ndarray] | Callable[[str], np.ndarray],
               out_dir: Path | str) -> list[Path]:
    """Draw every ``plots:`` entry into ``out_dir/<file>``; return the written paths.

    ``signals`` maps ``"block.port"`` (N, width) and/or column names ``"block.port[i]"`` (N,) to
    arrays, or is a callable ``name -> array`` (e.g. ``signal_lookup(columns, signals)``, which
    also handles partially logged ports)."""
    out_dir = Path(out_dir)
    written = []
    for spec, fig in _figures(plots_spec, t, signals):
        written.append(save_figure_atomic(fig, inside(out_dir, str(_get(spec, "file"))),
                                          dpi=int(_get(spec, "dpi", 120) or 120)))
    return written
