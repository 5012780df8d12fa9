"""Writing a fit: ``fit.json``, a Markdown summary and a plot of fitted against empirical variance.

:func:`write_report` is what a command line ``stochshape fit RUN_DIR --process NAME --out DIR``
calls after :func:`~stochshape.inference.fit` (or :func:`~stochshape.inference.compare_models`).
Every file is written atomically (:func:`stochshape.atomic.atomic_path`). matplotlib is
imported only for the plot, with the non-interactive Agg canvas.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..atomic import atomic_path
from ..resources import optional_package
from .estimate import FitResult, ModelComparison

__all__ = ["write_report", "markdown_report", "FILES"]

#: The files :func:`write_report` writes, by role.
FILES: dict[str, str] = {"json": "fit.json", "markdown": "fit.md", "plot": "fit_variance.png"}


def _num(x: float, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return f"{x:.{digits}g}"


def markdown_report(result: FitResult, comparison: ModelComparison | None = None, title: str | None = None) -> str:
    """The Markdown summary of a fit (and of a comparison): parameters, criteria, notes, diagnostics."""
    lines = [f"# {title or 'Fit'}: process `{result.process}`, covariance `{result.covariance}`", ""]
    ci = result.confint(0.95)
    lines += ["| parameter | estimate | standard error | 95% interval |", "|---|---:|---:|---:|"]
    for key, value in result.params.items():
        lo, hi = ci[key]
        lines.append(f"| `{key}` | {_num(value)} | {_num(result.stderr[key], 3)} | {_num(lo)} to {_num(hi)} |")
    if result.mean is not None:
        lines.append(f"| `process.mean` | ({result.mean.shape[0]} x 3 values in fit.json) | | |")
    lines.append("")
    if result.fixed:
        lines.append("Held fixed: " + ", ".join(f"`{k}` = {v}" for k, v in result.fixed.items()) + ".")
        lines.append("")
    lines += [
        f"log-likelihood {result.loglik:.3f}; AIC {result.aic:.3f}; BIC {result.bic:.3f}; "
        f"k = {result.n_params} estimated scalars; n = {result.n_obs} scalar observations; "
        f"likelihood: {result.method}; converged: {'yes' if result.converged else 'no'}.",
        "",
    ]
    if result.notes:
        lines += ["Notes:", ""] + [f"- {n}" for n in result.notes] + [""]
    if comparison is not None:
        lines += ["## Model comparison", "", comparison.to_markdown(), ""]
    d = result.diagnostics
    if d:
        lines += level_table(d, "Mean squared increment per unit time, by level")
        if "lag1_empirical" in d:
            lines += [
                f"Lag-1 correlation of the increments (pooled, each coefficient weighted by its fitted "
                f"1 / eigenvalue): empirical {_num(d['lag1_empirical'], 3)}, fitted {_num(d['lag1_fitted'], 3)}.",
                "",
            ]
    return "\n".join(lines)


def write_report(
    result: FitResult,
    out_dir: str | os.PathLike,
    *,
    comparison: ModelComparison | None = None,
    title: str | None = None,
    plot: bool = True,
) -> dict[str, Path]:
    """Write ``fit.json``, ``fit.md`` and ``fit_variance.png`` for a fit into ``out_dir``.

    Parameters
    ----------
    result : the fit to report (for a comparison, usually its best model).
    out_dir : the folder (created if needed).
    comparison : a :class:`~stochshape.inference.ModelComparison` to add: its table goes into
        ``fit.json`` (key ``"comparison"``) and ``fit.md``, and its models' fitted variances
        into the plot.
    title : the heading of ``fit.md``.
    plot : write the plot (needs matplotlib).

    Returns
    -------
    dict
        ``{"json": path, "markdown": path, "plot": path}`` of the files written.

    ``fit.json`` holds :meth:`FitResult.as_dict`: ``process``, ``covariance``, ``params``,
    ``stderr``, ``vcov``, ``loglik``, ``aic``, ``bic``, ``n_obs``, ``n_params``, ``fixed``,
    ``config``, ``converged``, ``method``, ``notes``, ``diagnostics`` (and ``mean``,
    ``mean_stderr`` for a profiled mean); ``nan`` is written as ``null``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {role: out / name for role, name in FILES.items()}
    data = result.as_dict()
    if comparison is not None:
        comp = comparison.as_dict()
        data["comparison"] = {"best_aic": comp["best_aic"], "best_bic": comp["best_bic"], "table": comp["table"]}
    with atomic_path(paths["json"]) as tmp:
        tmp.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n")
    text = markdown_report(result, comparison, title)
    if plot:
        text += f"\n![fitted and empirical variance]({FILES['plot']})\n"
    with atomic_path(paths["markdown"]) as tmp:
        tmp.write_text(text)
    if plot:
        _plot(result, comparison, paths["plot"])
    else:
        del paths["plot"]
    return paths


def level_table(d: Mapping[str, Any], heading: str) -> list[str]:
    """The Markdown lines of a fit's per-level check: measured against fitted, by basis level.

    ``d`` holds equal-length sequences ``level``, ``frequency``, ``count``, ``empirical``
    and ``fitted`` (a fit's ``diagnostics``).
    """
    lines = [
        f"## {heading}",
        "",
        "| level | frequency | coefficients | empirical | fitted | empirical / fitted |",
        "|---:|---:|---:|---:|---:|---:|",
    ]
    for i in range(len(d["level"])):
        ratio = d["empirical"][i] / d["fitted"][i] if d["fitted"][i] > 0 else math.nan
        lines.append(
            f"| {d['level'][i]} | {_num(d['frequency'][i])} | {d['count'][i]} | {_num(d['empirical'][i])} "
            f"| {_num(d['fitted'][i])} | {_num(ratio, 3)} |"
        )
    return [*lines, ""]


def _plot(result: FitResult, comparison: ModelComparison | None, path: Path) -> None:
    optional_package("matplotlib", "plots", "the fit report's plot")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import LogLocator, NullFormatter, ScalarFormatter

    fig = Figure(figsize=(9.0, 4.0))
    FigureCanvasAgg(fig)
    ax, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    d = result.diagnostics
    ax.loglog(d["frequency"], d["empirical"], "ko", label="empirical")
    fits = comparison.results if comparison is not None else {result.process: result}
    for i, (label, r) in enumerate(fits.items()):
        rd = r.diagnostics
        ax.loglog(rd["frequency"], rd["fitted"], "-", color=f"C{i}", label=f"fitted: {label}")
        ax2.bar(i, rd["lag1_fitted"], color=f"C{i}", label=label + (f" (AIC {r.aic:.1f})" if comparison else ""))
    ax2.axhline(d["lag1_empirical"], color="k", linestyle="--", label="empirical")
    ax2.set_xticks(range(len(fits)), list(fits), fontsize=8)
    ax2.set_ylabel("lag-1 correlation of increments")
    ax2.set_title("time correlation: what separates the processes", fontsize=9)
    ax2.legend(fontsize=7)
    ax.set_xlabel("frequency (degree + 1, or 2^level)")
    ax.set_ylabel("mean squared increment per unit time")
    ax.set_title(f"{result.process} / {result.covariance}: variance by level", fontsize=9)
    ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
