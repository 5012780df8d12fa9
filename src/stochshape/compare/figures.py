"""Figures of a reconstruction comparison: error against the budget ``K``, log-log.

* :func:`input_figure`: one figure per mesh (a row of panels per map, a column per error
  measure) and one for the analytic functions (a panel per function, relative L2 error);
* :func:`overview_figure`: the relative L2 error of every input and map, a panel each.

Every figure has one legend, shared by its panels. A basis has the same colour and
marker in every panel and figure (:func:`basis_styles`, by its place among the
comparison's bases) and in both modes; a mode has one line style (solid: linear, dashed:
best K). matplotlib is imported when a figure is first drawn, and draws with its Agg
canvas, without pyplot (so no global state and no display).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..atomic import atomic_path
from ..errors import InvalidParameterError
from ..resources import optional_package
from .results import MEASURES, MODES, Comparison

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = [
    "FUNCTIONS_FIGURE",
    "MODE_STYLES",
    "basis_styles",
    "figure_inputs",
    "input_figure",
    "overview_figure",
    "write_figures",
]

#: The name of the figure of the analytic functions (the others are named by their mesh).
FUNCTIONS_FIGURE = "functions"
#: Line style of each mode.
MODE_STYLES: dict[str, str] = {"linear": "-", "best": "--"}
_MODE_LABELS = {"linear": "linear (first K)", "best": "best K (largest)"}
#: Colour-blind safe colours (Okabe and Ito), then markers, given to the bases in order.
_COLOURS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#F0E442")
_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
#: Panel size in inches: four panels make a page width (7 inches); a figure is at least
#: wide enough for a legend of five entries on one line.
_PANEL = (1.75, 1.6)
_MIN_WIDTH = 5.6
_LEGEND_HEIGHT = 0.45
_STYLE = {
    "font.size": 7,
    "axes.titlesize": 7,
    "axes.labelsize": 7,
    "xtick.labelsize": 6,
    "ytick.labelsize": 6,
    "legend.fontsize": 7,
    "lines.linewidth": 1.0,
    "lines.markersize": 3,
    "pdf.fonttype": 42,  # TrueType fonts in PDF, as journals ask
}
_METADATA = {"png": None, "pdf": {"CreationDate": None}, "svg": {"Date": None}}  # reproducible files


def basis_styles(bases: Sequence[str]) -> dict[str, tuple[str, str]]:
    """``{basis: (colour, marker)}``, by place in ``bases``; distinct pairs for up to 64 bases."""
    n = len(_COLOURS)
    return {b: (_COLOURS[i % n], _MARKERS[(i + i // n) % len(_MARKERS)]) for i, b in enumerate(bases)}


def figure_inputs(result: Comparison) -> list[str]:
    """The figures :func:`input_figure` draws: :data:`FUNCTIONS_FIGURE`, then each mesh measured."""
    return [name for _, name in _figure_keys(result)]


def _figure_keys(result: Comparison) -> list[tuple[str, str]]:
    """``(kind, name)`` of each input figure: ``("function", FUNCTIONS_FIGURE)``, then ``("mesh", name)``."""
    meshes = {r.input for r in result.rows if r.kind == "mesh"}
    out = [("function", FUNCTIONS_FIGURE)] if any(r.kind == "function" for r in result.rows) else []
    return out + [("mesh", m) for m in result.meshes if m in meshes]


def input_figure(result: Comparison, name: str) -> Figure:
    """The figure of one mesh (``name``), or of the analytic functions (:data:`FUNCTIONS_FIGURE`).

    A mesh has a row of panels per map that was measured and a column per error measure;
    the functions a panel per function, relative L2 error only. A mesh named like
    :data:`FUNCTIONS_FIGURE` is drawn rather than the functions (:func:`write_figures`
    writes both).
    """
    if name not in result.meshes and name != FUNCTIONS_FIGURE:
        known = ", ".join(figure_inputs(result))
        raise InvalidParameterError(f"no input named {name!r} in the comparison; inputs: {known}")
    return _input_figure(result, "mesh" if name in result.meshes else "function", name)


def _input_figure(result: Comparison, kind: str, name: str) -> Figure:
    """The figure of a mesh (``kind == "mesh"``) or of the functions."""
    series = _series(result)
    if kind == "function":
        panels = [((f, "-"), "rel_l2", f) for f in result.functions if (f, "-") in series]
        columns, title, rows = min(4, max(len(panels), 1)), "analytic functions on the sphere", None
    else:
        maps = [p for p in result.parameterisations if (name, p) in series]
        panels = [((name, p), m, label) for p in maps for m, label in MEASURES.items()]
        columns, title, rows = len(MEASURES), name, [f"{p} map" for p in maps]
    if not panels:
        raise InvalidParameterError(f"nothing was measured for {name!r}; see the comparison's skips")
    return _figure(result, series, panels, columns, title, rows)


def overview_figure(result: Comparison) -> Figure:
    """The relative L2 error of every input and map that was measured, a panel each."""
    series = _series(result)
    keys = [(f, "-") for f in result.functions] + [(m, p) for m in result.meshes for p in result.parameterisations]
    panels = [(k, "rel_l2", k[0] if k[1] == "-" else f"{k[0]} ({k[1]})") for k in keys if k in series]
    if not panels:
        raise InvalidParameterError("nothing was measured; see the comparison's skips")
    return _figure(result, series, panels, min(4, len(panels)), "relative L2 error")


def write_figures(result: Comparison, folder: str | Path, formats: Sequence[str]) -> dict[str, Path]:
    """Write :func:`overview_figure` as ``errors.<format>`` and each :func:`input_figure` as
    ``figures/<name>.<format>`` (the name made safe for a file), atomically.

    Returns the paths written by their name relative to ``folder``.
    """
    folder = Path(folder)
    keys = _figure_keys(result)
    if not keys:
        return {}
    paths = _save(overview_figure(result), folder, "errors", formats)
    for (kind, name), slug in zip(keys, _slugs([name for _, name in keys])):
        paths.update(_save(_input_figure(result, kind, name), folder, f"figures/{slug}", formats))
    return paths


# -- drawing ------------------------------------------------------------------------------------

Series = dict[tuple[str, str], dict[tuple[str, str], list]]


def _series(result: Comparison) -> Series:
    """``{(input, map): {(basis, mode): [row, ...] by K}}`` of the measured rows."""
    out: Series = {}
    for r in result.rows:
        out.setdefault((r.input, r.parameterisation), {}).setdefault((r.basis, r.mode), []).append(r)
    for lines in out.values():
        for rows in lines.values():
            rows.sort(key=lambda r: r.K)
    return out


@contextmanager
def _style() -> Iterator[None]:
    """The figures' matplotlib settings, for drawing and saving."""
    import matplotlib

    with matplotlib.rc_context(_STYLE):
        yield


def _figure(
    result: Comparison, series: Series, panels: list, columns: int, title: str, rows: Sequence[str] | None = None
) -> Figure:
    """Panels ``((input, map), measure, title)`` on a grid of ``columns``, with one shared legend.

    ``rows`` names each row of panels (on the left of its first panel).
    """
    optional_package("matplotlib", "plots", "the comparison's figures")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    n_rows = math.ceil(len(panels) / columns)
    styles = basis_styles(result.bases)
    with _style():
        size = (max(_PANEL[0] * columns, _MIN_WIDTH), _PANEL[1] * n_rows + _LEGEND_HEIGHT)
        fig = Figure(figsize=size, layout="constrained")
        FigureCanvasAgg(fig)
        axes = fig.subplots(n_rows, columns, squeeze=False).ravel()
        drawn: set[str] = set()
        for ax, (key, measure, label) in zip(axes, panels):
            drawn |= _panel(ax, series.get(key, {}), measure, styles, result.budgets)
            ax.set_title(label)
        for ax in axes[len(panels) :]:
            ax.set_axis_off()
        for i, ax in enumerate(axes[::columns]):
            ax.set_ylabel("error (relative)" if rows is None else f"{rows[i]}\nerror (relative)")
        fig.suptitle(title, fontsize=8)
        _legend(fig, [b for b in result.bases if b in drawn], styles)
    return fig


def _panel(ax: Axes, lines: dict, measure: str, styles: dict, budgets: Sequence[int]) -> set[str]:
    """Draw one measure's lines against K in ``ax``; return the bases drawn."""
    from matplotlib.ticker import NullLocator

    drawn = set()
    for (basis, mode), rows in sorted(lines.items(), key=lambda item: (list(styles).index(item[0][0]), item[0][1])):
        pts = [(r.K, getattr(r, measure)) for r in rows if math.isfinite(getattr(r, measure))]
        if not pts:
            continue
        k, e = zip(*pts)
        colour, marker = styles[basis]
        ax.plot(k, np.maximum(e, 1e-16), color=colour, marker=marker, linestyle=MODE_STYLES[mode],
                label=f"{basis} ({mode})")
        drawn.add(basis)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xticks(list(budgets), labels=[str(k) for k in budgets])
    ax.xaxis.set_minor_locator(NullLocator())
    ax.set_xlabel("K")
    ax.grid(True, alpha=0.25, linewidth=0.5)
    return drawn


def _legend(fig: Figure, bases: Sequence[str], styles: dict) -> None:
    """One legend below the panels: a colour and marker per basis, a line style per mode (one line
    up to six entries, else two)."""
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=styles[b][0], marker=styles[b][1], linestyle="-", label=b) for b in bases]
    handles += [Line2D([], [], color="0.35", linestyle=MODE_STYLES[m], label=_MODE_LABELS[m]) for m in MODES]
    ncols = len(handles) if len(handles) <= 6 else math.ceil(len(handles) / 2)
    fig.legend(handles=handles, loc="outside lower center", ncols=ncols, frameon=False)


# -- files --------------------------------------------------------------------------------------


def _save(fig: Figure, folder: Path, stem: str, formats: Sequence[str]) -> dict[str, Path]:
    """Write ``fig`` as ``folder / stem.<format>`` for each format, atomically.

    The layout is computed for the first format and kept for the others (the same
    figure, drawn faster).
    """
    paths = {}
    with _style():
        for fmt in formats:
            name = f"{stem}.{fmt}"
            with atomic_path(folder / name) as tmp:
                fig.savefig(tmp, format=fmt, dpi=200, metadata=_METADATA[fmt])
            fig.set_layout_engine("none")
            paths[name] = folder / name
    return paths


def _slugs(names: Sequence[str]) -> list[str]:
    """A distinct file-name stem for each name (letters, digits, ``.``, ``_`` and ``-``)."""
    out: list[str] = []
    for name in names:
        base = re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "input"
        slug, n = base, 2
        while slug.lower() in {s.lower() for s in out}:  # distinct on case-insensitive file systems too
            slug, n = f"{base}-{n}", n + 1
        out.append(slug)
    return out
