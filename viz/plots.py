"""Figures of one or more solutions, as PNG and PDF files (matplotlib's Agg
canvas: no display, no pyplot state).

- ``excitations``: every muscle's excitation over the gait cycle, 0 to 100 %
  of the reported window t0..t1, all solutions overlaid (the paper's Figures
  4-5 compare formulations this way);
- ``activations``: dynamic activations against static optimization's
  (Figure 6), static optimization run at the first solution's times unless a
  static folder is given;
- ``tendon_forces``: tendon force of every muscle [N];
- ``reserves``: reserve torque of every balanced coordinate [N m].

matplotlib is the optional extra ``plot`` (``pip install 'mrsolve[plot]'``).
"""

from __future__ import annotations

import io
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mrsolve.kinematics.storage import Table
from mrsolve.models.exceptions import DataFileError, MrsolveError
from mrsolve.models.files import ensure_folder, write_atomic

__all__ = ["Curve", "plot_results", "FIGURES", "require_matplotlib", "check_formats"]

#: Figure names, in the order they are made.
FIGURES = ("excitations", "activations", "tendon_forces", "reserves")

_STYLES = ("-", "--", "-.", ":")
_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2")


def require_matplotlib():
    """Import matplotlib, or raise :class:`MrsolveError` saying how to get it."""
    try:
        import matplotlib  # noqa: F401
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise MrsolveError(
            "plots need matplotlib, which is not installed: pip install 'mrsolve[plot]' "
            "(or pip install matplotlib)"
        ) from None
    return Figure, FigureCanvasAgg


def check_formats(formats: Iterable[str], option: str = "formats") -> tuple[str, ...]:
    """The file types `formats` (e.g. ``("png", "PDF")``), lowercased, each
    once, checked against those matplotlib's canvas writes: MrsolveError,
    naming `option`, for an unknown one or none at all."""
    require_matplotlib()
    from matplotlib.backend_bases import FigureCanvasBase

    supported = sorted(FigureCanvasBase.get_supported_filetypes())
    wanted = tuple(dict.fromkeys(f.strip().lower() for f in formats if f.strip()))
    unknown = [f for f in wanted if f not in supported]
    if unknown or not wanted:
        what = f"unknown file type {', '.join(map(repr, unknown))}" if unknown else "no file type"
        raise MrsolveError(
            f"{option}: {what}; give one or more (comma-separated) of {', '.join(supported)}"
        )
    return wanted


@dataclass(frozen=True)
class Curve:
    """One solution in a figure.

    Attributes:
        result: Its output.
        label: Legend text.
        window: (t0, t1) [s] mapped to 0 and 100 % of the cycle.
    """

    result: object
    label: str
    window: tuple[float, float]

    def percent(self, times: np.ndarray) -> np.ndarray:
        t0, t1 = self.window
        return 100.0 * (times - t0) / (t1 - t0 if t1 > t0 else 1.0)


def _grid(n: int) -> tuple[int, int]:
    cols = min(max(1, math.ceil(math.sqrt(n))), 8)
    return math.ceil(n / cols), cols


def _panel_figure(Figure, names: list[str], title: str):
    rows, cols = _grid(len(names))
    # Fixed margins [in] (matplotlib's constrained layout costs seconds on
    # a 7 x 7 grid): title above, x labels and the legend below.
    width, height = 2.9 * cols + 0.9, 2.2 * rows + 1.5
    top, bottom, left, right = 0.55, 0.95, 0.8, 0.15
    fig = Figure(figsize=(width, height))
    fig.subplots_adjust(
        left=left / width,
        right=1 - right / width,
        top=1 - top / height,
        bottom=bottom / height,
        hspace=0.42,
        wspace=0.28,
    )
    axes = fig.subplots(rows, cols, squeeze=False, sharex=True)
    fig.suptitle(title, fontsize=13, y=1 - 0.12 / height, va="top")
    for k, ax in enumerate(axes.flat):
        if k >= len(names):
            ax.set_visible(False)
            continue
        ax.set_title(names[k], fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.set_xlim(0, 100)
        ax.tick_params(labelsize=8)
    return fig, axes.flat[: len(names)], rows, cols


def _label_axes(axes, rows: int, cols: int, n: int, ylabel: str) -> None:
    for k, ax in enumerate(axes):
        r, c = divmod(k, cols)
        if c == 0:
            ax.set_ylabel(ylabel, fontsize=9)
        # Bottom panel of each column (the last row may be short).
        if k + cols >= n:
            ax.set_xlabel("gait cycle [%]", fontsize=9)
            ax.tick_params(labelbottom=True)


def _muscle_figure(
    Figure,
    curves: list[tuple[Curve, str, dict]],
    names: list[str],
    title: str,
    ylabel: str,
    ylim: tuple[float, float] | None,
):
    """Panels per column name; `curves` holds (curve, table name, style)."""
    fig, axes, rows, cols = _panel_figure(Figure, names, title)
    handles = {}
    for curve, table_name, style in curves:
        table: Table | None = curve.result.table(table_name)
        if table is None:
            continue
        x = curve.percent(table.times)
        for ax, name in zip(axes, names, strict=True):
            if name in table.labels:
                (line,) = ax.plot(x, table.column(name), **style)
                handles.setdefault(style["label"], line)
    for ax in axes:
        if ylim is not None:
            ax.set_ylim(*ylim)
    _label_axes(axes, rows, cols, len(names), ylabel)
    if handles:
        fig.legend(
            list(handles.values()),
            list(handles.keys()),
            loc="lower center",
            bbox_to_anchor=(0.5, 0.0),
            ncols=min(len(handles), 3),
            fontsize=9,
            frameon=False,
        )
    return fig


def _style(k: int, label: str) -> dict:
    return {
        "color": _COLORS[k % len(_COLORS)],
        "linestyle": _STYLES[(k // len(_COLORS)) % len(_STYLES)],
        "linewidth": 1.4,
        "label": label,
    }


def plot_results(
    results: list,
    out_dir: str | Path,
    *,
    static=None,
    formats: tuple[str, ...] = ("png", "pdf"),
    dpi: int = 110,
) -> list[Path]:
    """Draw the figures of `results` into `out_dir`.

    Args:
        results: Solve results (:class:`mrsolve.ocp.output.Result`; the first
            is the reference: its window and muscles order the panels).
        out_dir: Folder for the files (created).
        static: A static optimization result to draw against the
            activations, or None.
        formats: File types (``png``, ``pdf``, ``svg``; :func:`check_formats`).
        dpi: Resolution of raster files.

    Returns:
        The files written, ``<figure>.<format>`` for each of :data:`FIGURES`
        that has data. Every file is rendered before the first is written:
        a format that fails (``pgf`` without LaTeX) leaves nothing.
    """
    Figure, FigureCanvasAgg = require_matplotlib()
    formats = check_formats(formats)
    if not results:
        raise MrsolveError("give at least one solve output folder")
    ref = results[0]
    window = ref.window
    names = [r.label for r in results]
    if len(set(names)) < len(names):  # same label twice: add the folder path
        names = [f"{r.label} [{r.folder.parent}]" for r in results]
    curves = [
        Curve(r, lab, r.window if "t0" in r.summary else window)
        for r, lab in zip(results, names, strict=True)
    ]
    so = None
    if static is not None:
        label = "static optimization"
        if Path(static.folder).is_dir():
            label += f" ({static.folder.name})"
        so = Curve(static, label, window)
    muscles: list[str] = []
    for c in curves:
        muscles += [m for m in c.result.muscles if m not in muscles]
    figures = {}
    styles = [(c, _style(k, c.label)) for k, c in enumerate(curves)]
    figures["excitations"] = _muscle_figure(
        Figure,
        [(c, "excitations", s) for c, s in styles],
        muscles,
        "Muscle excitations",
        "excitation [-]",
        (0.0, 1.02),
    )
    act_curves = [(c, "activations", s) for c, s in styles if not c.result.is_static]
    static_curves = [c for c in curves if c.result.is_static] + ([so] if so else [])
    for k, c in enumerate(static_curves):
        style = {"color": "k", "linestyle": _STYLES[1 + k % 3], "linewidth": 1.6, "label": c.label}
        act_curves.append((c, "activations", style))
    figures["activations"] = _muscle_figure(
        Figure,
        act_curves,
        muscles,
        "Activations: dynamic optimization against static optimization",
        "activation [-]",
        (0.0, 1.02),
    )
    figures["tendon_forces"] = _muscle_figure(
        Figure,
        [(c, "tendon_forces", s) for c, s in styles],
        muscles,
        "Tendon forces",
        "tendon force [N]",
        None,
    )
    reserve_names: list[str] = []
    for c in curves:
        t = c.result.table("reserves")
        if t is not None:
            reserve_names += [lab for lab in t.labels if lab not in reserve_names]
    if reserve_names:
        figures["reserves"] = _muscle_figure(
            Figure,
            [(c, "reserves", s) for c, s in styles],
            reserve_names,
            "Reserve torques",
            "reserve torque [N m]",
            None,
        )
    rendered = {}
    for name in FIGURES:
        fig = figures.get(name)
        if fig is None or not any(ax.lines for ax in fig.axes):
            continue
        FigureCanvasAgg(fig)
        for fmt in formats:
            rendered[f"{name}.{fmt}"] = _render(fig, fmt, dpi)
    out = ensure_folder(out_dir)
    written = []
    for file_name, data in rendered.items():
        try:
            written.append(write_atomic(out / file_name, data))
        except OSError as e:
            raise DataFileError(str(out / file_name), f"cannot write ({e.strerror or e})") from e
    return written


def _render(fig, fmt: str, dpi: int) -> bytes:
    """`fig` as a `fmt` file; MrsolveError if matplotlib cannot write it."""
    buffer = io.BytesIO()
    try:
        fig.savefig(buffer, dpi=dpi, format=fmt)
    except (RuntimeError, OSError, ValueError) as e:
        reason = " ".join(str(e).split())
        raise MrsolveError(f"matplotlib cannot write {fmt} files here: {reason}") from e
    return buffer.getvalue()
