"""The files of a reconstruction comparison: records, tables and figures.

:func:`write_results` writes, into one folder and each file atomically
(:func:`~stochshape.atomic.atomic_path`):

* ``results.csv``: one row per measurement, the fields of
  :class:`~stochshape.compare.ComparisonRow`;
* ``skipped.csv``: one row per combination left out, the fields of
  :class:`~stochshape.compare.SkippedRow` (its cause and reason);
* ``summary.md``: one table per error measure (relative L2, RMS, Chamfer, Hausdorff),
  a row per input, map, basis and mode, a column per budget, a section naming the map
  each selector parameterisation (``auto``) chose for each mesh, and a section listing
  every skip with its reason;
* ``summary.tex``: the same tables in LaTeX (``booktabs``);
* ``errors.{png,pdf,svg}`` and ``figures/<input>.{png,pdf,svg}``: the figures of
  :mod:`stochshape.compare.figures`.

In the tables the smallest error of an input and map at each budget is in bold, and a
combination that was not measured shows a dash.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path

from ..atomic import atomic_path
from ..errors import InvalidParameterError
from .results import MEASURES, MODES, Comparison, ComparisonRow, SkippedRow

__all__ = [
    "FIGURE_FORMATS",
    "TableLine",
    "table_lines",
    "records_csv",
    "markdown_summary",
    "latex_summary",
    "write_results",
    "describe_outputs",
]

#: The figure formats written by default.
FIGURE_FORMATS: tuple[str, ...] = ("png", "pdf", "svg")

#: What each measure is, for the tables.
_MEASURE_NOTES: dict[str, str] = {
    "rel_l2": (
        "Relative L2 error ||s - s_K|| / ||s|| on the sphere: for the analytic functions on the "
        "Gauss–Legendre reference grid, for meshes at the mapped vertices weighted by their spherical "
        "areas (of the centred shape); for a basis of the mesh itself (a map onto the mesh, such as "
        "`intrinsic`), on the surface: at the vertices weighted by the basis' quadrature, the mesh's "
        "vertex areas."
    ),
    "rms": "RMS distance between corresponding vertices, relative to the bounding-box diagonal.",
    "chamfer": (
        "Symmetric mean surface distance (d(A, B) + d(B, A)) / 2 over area-uniform samples, relative "
        "to the bounding-box diagonal."
    ),
    "hausdorff": "Largest sampled surface distance in either direction, relative to the bounding-box diagonal.",
}
_MESHES_ONLY = "Meshes only: an analytic function has no vertices or surface, so only its relative L2 error is defined."
_DASH = "—"


@dataclass(frozen=True)
class TableLine:
    """One line of a measure's table: an input, map, basis and mode, a value per budget.

    Attributes
    ----------
    input, parameterisation, basis, mode : as in :class:`~stochshape.compare.ComparisonRow`.
    values : the measure at each budget of the comparison; ``None`` where not measured.
    smallest : whether each value is the smallest of its input and map at that budget.
    """

    input: str
    parameterisation: str
    basis: str
    mode: str
    values: tuple[float | None, ...]
    smallest: tuple[bool, ...]


def table_lines(result: Comparison, measure: str) -> list[TableLine]:
    """The lines of the table of one measure (a key of :data:`~stochshape.compare.MEASURES`).

    Ordered by input (functions first), map, basis and mode; a basis appears for an input
    and map where it has at least one measurement. The ``rel_l2`` table holds functions
    and meshes, the others meshes only.
    """
    if measure not in MEASURES:
        raise InvalidParameterError(f"measure must be one of {', '.join(MEASURES)}, got {measure!r}")
    values: dict[tuple[str, str], dict[tuple[str, str], dict[int, float]]] = {}
    for r in result.rows:
        if measure == "rel_l2" or r.kind == "mesh":
            group = values.setdefault((r.input, r.parameterisation), {})
            group.setdefault((r.basis, r.mode), {})[r.K] = getattr(r, measure)
    lines = []
    for key in _groups(result):
        if key in values:
            lines += _group_lines(result, key, values[key])
    return lines


def _groups(result: Comparison) -> list[tuple[str, str]]:
    """Every ``(input, map)`` in table order: the functions, then each mesh by map."""
    return [(f, "-") for f in result.functions] + [(m, p) for m in result.meshes for p in result.parameterisations]


def _group_lines(
    result: Comparison, key: tuple[str, str], values: dict[tuple[str, str], dict[int, float]]
) -> list[TableLine]:
    """The lines of one input and map, with the smallest value at each budget marked."""
    cells = {
        (b, mode): tuple(values[(b, mode)].get(K) for K in result.budgets)
        for b in result.bases
        for mode in MODES
        if (b, mode) in values
    }
    smallest = []
    for j in range(len(result.budgets)):
        finite = [v[j] for v in cells.values() if v[j] is not None and math.isfinite(v[j])]
        smallest.append(min(finite) if finite else None)
    return [
        TableLine(key[0], key[1], b, mode, v, tuple(x is not None and x == s for x, s in zip(v, smallest)))
        for (b, mode), v in cells.items()
    ]


# -- CSV ----------------------------------------------------------------------------------------


def records_csv(records: Iterable[ComparisonRow | SkippedRow], kind: type[ComparisonRow] | type[SkippedRow]) -> str:
    """CSV text of records of one kind, a header with the field names first."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=[f.name for f in fields(kind)], lineterminator="\n")
    writer.writeheader()
    writer.writerows(asdict(r) for r in records)
    return buf.getvalue()


# -- Markdown -----------------------------------------------------------------------------------


def markdown_summary(result: Comparison) -> str:
    """``summary.md``: what was compared, a table per measure, and every skip with its reason."""
    lines = ["# Reconstruction error at equal coefficient budgets", "", *_markdown_intro(result)]
    for measure, title in MEASURES.items():
        lines += ["", f"## {title[0].upper()}{title[1:]}", "", _MEASURE_NOTES[measure]]
        if measure != "rel_l2":
            lines[-1] += " " + _MESHES_ONLY
        lines += ["", *_markdown_table(result, table_lines(result, measure))]
    if result.choices:
        lines += ["", "## Chosen maps", "", *_markdown_choices(result)]
    lines += ["", "## Skipped", "", *_markdown_skipped(result.skipped)]
    return "\n".join(lines) + "\n"


def _markdown_intro(result: Comparison) -> list[str]:
    """The paragraph saying what was compared."""
    inputs = []
    if result.functions:
        inputs.append(f"{len(result.functions)} analytic functions on the sphere ({', '.join(result.functions)})")
    if result.meshes:
        inputs.append(f"{len(result.meshes)} meshes ({', '.join(result.meshes)})")
    return [
        f"Budgets K = {', '.join(map(str, result.budgets))}. Inputs: {' and '.join(inputs) or 'none'}. "
        f"Bases: {', '.join(result.bases) or 'none'}. Maps (meshes): {', '.join(result.parameterisations) or 'none'}. "
        f"{len(result.rows)} measurements; {len(result.skipped)} skips (listed under Skipped, and in skipped.csv)."
        + _selectors_sentence(result),
        "",
        "`linear`: the first K elements of the basis (coarse levels first); `best`: the K largest "
        "coefficients. Bold: the smallest error of an input and map at each K. "
        f"{_DASH}: not measured (see Skipped).",
    ]


def _selectors_sentence(result: Comparison) -> str:
    """What the selector parameterisations (``auto``) chose, in one sentence; empty if there are none."""
    selectors = list(dict.fromkeys(c.parameterisation for c in result.choices))
    if not selectors:
        return ""
    verb = "chooses" if len(selectors) == 1 else "choose"
    return (f" Selectors (meshes): {', '.join(selectors)}, which only {verb} among the maps: its rows for a "
            "mesh are those of the map it chose (listed under Chosen maps).")


def _markdown_choices(result: Comparison) -> list[str]:
    """The table of the maps the selectors chose, a line per mesh and selector."""
    out = ["| input | map | chosen | measured | reason |", "|---|---|---|---|---|"]
    for c in result.choices:
        measured = bool(c.chosen) and any(
            r.input == c.input and r.parameterisation == c.chosen for r in result.rows
        )
        cells = (c.input, c.parameterisation, c.chosen or _DASH, "yes" if measured else "no", c.reason)
        out.append("| " + " | ".join(_md_escape(x) for x in cells) + " |")
    return out


def _markdown_table(result: Comparison, lines: Sequence[TableLine]) -> list[str]:
    """A Markdown table of one measure's lines, or a sentence if there are none."""
    if not lines:
        return ["Nothing was measured."]
    out = [
        "| input | map | basis | mode | " + " | ".join(f"K = {K}" for K in result.budgets) + " |",
        "|---|---|---|---|" + "---:|" * len(result.budgets),
    ]
    for line in lines:
        cells = [_md_cell(v, s) for v, s in zip(line.values, line.smallest)]
        names = [_md_escape(x) for x in (line.input, line.parameterisation, line.basis, line.mode)]
        out.append("| " + " | ".join(names + cells) + " |")
    return out


def _markdown_skipped(skipped: Sequence[SkippedRow]) -> list[str]:
    """The table of skips, or a sentence if there are none."""
    if not skipped:
        return ["Nothing was skipped."]
    out = ["| input | map | basis | K | mode | cause | reason |", "|---|---|---|---|---|---|---|"]
    for s in skipped:
        out.append("| " + " | ".join(_md_escape(str(x)) for x in (s.input, s.parameterisation, s.basis, s.K,
                                                                    s.mode, s.cause, s.reason)) + " |")
    return out


def _md_cell(value: float | None, smallest: bool) -> str:
    """A value with three significant digits, bold if it is the smallest; a dash if missing."""
    if value is None:
        return _DASH
    text = f"{value:.3g}"
    return f"**{text}**" if smallest else text


def _md_escape(text: str) -> str:
    """Text safe in a Markdown table cell (one line, no column separators)."""
    return " ".join(text.split()).replace("|", "\\|")


# -- LaTeX --------------------------------------------------------------------------------------


def latex_summary(result: Comparison) -> str:
    """``summary.tex``: the tables of :func:`markdown_summary` as LaTeX, in ``booktabs`` style.

    One ``table`` environment per measure with a caption and a label
    ``tab:compare-<measure>``; the file needs ``\\usepackage{booktabs}`` only.
    """
    out = [
        "% Reconstruction error at equal coefficient budgets (written by stochshape compare).",
        "% Needs \\usepackage{booktabs}. Skips and their reasons: summary.md, skipped.csv.",
    ]
    for measure in MEASURES:
        lines = table_lines(result, measure)
        if lines:
            out += ["", *_latex_table(result, measure, lines)]
    return "\n".join(out) + "\n"


_TEX_TITLES = {
    "rel_l2": "Relative $L^2$ error",
    "rms": "RMS vertex distance",
    "chamfer": "Chamfer distance",
    "hausdorff": "Hausdorff distance",
}


def _latex_table(result: Comparison, measure: str, lines: Sequence[TableLine]) -> list[str]:
    """One ``table`` environment."""
    n = len(result.budgets)
    caption = f"{_TEX_TITLES.get(measure, MEASURES[measure])} at $K$ coefficients"
    caption += ", relative to the bounding-box diagonal (meshes only)" if measure != "rel_l2" else ""
    caption += (". Linear: the first $K$ elements; best: the $K$ largest coefficients. Bold: the smallest "
                "of each input and map at each $K$; --: not measured.")
    out = [
        "\\begin{table}[htbp]",
        "\\centering",
        f"\\caption{{{_tex_escape(caption, math_ok=True)}}}",
        f"\\label{{tab:compare-{measure.replace('_', '-')}}}",
        f"\\begin{{tabular}}{{llll{'r' * n}}}",
        "\\toprule",
        f"Input & Map & Basis & Mode & \\multicolumn{{{n}}}{{c}}{{$K$}} \\\\",
        f"\\cmidrule(l){{5-{4 + n}}}",
        " & & & & " + " & ".join(map(str, result.budgets)) + " \\\\",
    ]
    previous: TableLine | None = None
    for line in lines:
        group = (line.input, line.parameterisation)
        new_group = previous is None or group != (previous.input, previous.parameterisation)
        if new_group:
            out.append("\\midrule")
        names = [
            _tex_escape(line.input) if new_group else "",
            ("--" if line.parameterisation == "-" else _tex_escape(line.parameterisation)) if new_group else "",
            _tex_escape(line.basis) if new_group or line.basis != previous.basis else "",
            line.mode,
        ]
        cells = [_tex_number(v, s) for v, s in zip(line.values, line.smallest)]
        out.append(" & ".join(names + cells) + " \\\\")
        previous = line
    return out + ["\\bottomrule", "\\end{tabular}", "\\end{table}"]


def _tex_number(value: float | None, smallest: bool) -> str:
    """Three significant digits, in scientific notation below 1e-3 or from 1e4; ``--`` if missing."""
    if value is None:
        return "--"
    if not math.isfinite(value):
        return "n/a"
    if value == 0 or 1e-3 <= abs(value) < 1e4:
        text = f"{value:.3g}"
        return f"\\textbf{{{text}}}" if smallest else text
    mantissa, exponent = f"{value:.2e}".split("e")
    mantissa = mantissa.rstrip("0").rstrip(".")
    body = f"{mantissa}\\times10^{{{int(exponent)}}}"
    return f"$\\mathbf{{{body}}}$" if smallest else f"${body}$"


_TEX_SPECIAL = {
    "\\": "\\textbackslash{}", "&": "\\&", "%": "\\%", "$": "\\$", "#": "\\#", "_": "\\_",
    "{": "\\{", "}": "\\}", "~": "\\textasciitilde{}", "^": "\\textasciicircum{}",
}


def _tex_escape(text: str, *, math_ok: bool = False) -> str:
    """Text safe in LaTeX; with ``math_ok``, ``$...$`` spans are kept as they are."""
    if math_ok:
        parts = text.split("$")
        return "$".join(p if i % 2 else _tex_escape(p) for i, p in enumerate(parts))
    return "".join(_TEX_SPECIAL.get(c, c) for c in text)


# -- Writing ------------------------------------------------------------------------------------


def write_results(
    result: Comparison, out: str | os.PathLike, *, formats: Sequence[str] = FIGURE_FORMATS
) -> dict[str, Path]:
    """Write the records, tables and figures of a comparison into the folder ``out``.

    Parameters
    ----------
    result : what :func:`~stochshape.compare.compare_reconstruction` returned.
    out : the folder (created if missing).
    formats : the figure formats, among :data:`FIGURE_FORMATS`; none writes no figure.

    Returns
    -------
    dict
        The paths written, by their name relative to ``out`` (``"results.csv"``,
        ``"skipped.csv"``, ``"summary.md"``, ``"summary.tex"``, ``"errors.pdf"``,
        ``"figures/<input>.png"``, ...), in the order written.
    """
    formats = tuple(formats)
    unknown = sorted(set(formats) - set(FIGURE_FORMATS))
    if unknown:
        raise InvalidParameterError(f"figure formats must be among {', '.join(FIGURE_FORMATS)}, got {unknown!r}")
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    texts = {
        "results.csv": records_csv(result.rows, ComparisonRow),
        "skipped.csv": records_csv(result.skipped, SkippedRow),
        "summary.md": markdown_summary(result),
        "summary.tex": latex_summary(result),
    }
    paths = {}
    for name, text in texts.items():
        with atomic_path(folder / name) as tmp:
            tmp.write_text(text, encoding="utf-8")
        paths[name] = folder / name
    if formats:
        from .figures import write_figures

        paths.update(write_figures(result, folder, formats))
    return paths


def describe_outputs(paths: Iterable[str]) -> str:
    """The names of written files in short, one name per file stem: ``errors.{png,pdf}``."""
    stems: dict[str, list[str]] = {}
    for name in paths:
        stem, dot, suffix = name.rpartition(".")
        stems.setdefault(stem if dot else name, []).append(suffix if dot else "")
    parts = []
    for stem, suffixes in stems.items():
        if len(suffixes) == 1:
            parts.append(f"{stem}.{suffixes[0]}" if suffixes[0] else stem)
        else:
            parts.append(f"{stem}.{{{','.join(suffixes)}}}")
    return ", ".join(parts)
