"""Writing a fit on a tree: ``fit.json``, ``fit.md`` and ``fit_tree.png``, as :func:`~.report.write_report` does.

:func:`write_tree_report` is what ``stochshape fit LEAVES --tree TREE.nwk`` calls after
:func:`stochshape.trees.fit_tree` (for one process, or for each of a comparison). The
report has the sections of the report of a fit in time: the estimates with their standard
errors and 95 % intervals, the log-likelihood, AIC and BIC, the model comparison (AIC and
BIC differences, Akaike weights, the best model by each), and a table and a plot of what
the data show against what each model implies:

* **by level** of the basis: the mean squared deviation of the leaf values from the root
  (from the root's known shape for ``root="law"``, from the leaves' mean for ``"flat"``),
  empirical and as each fitted model implies it;
* **by shared time** (the plot's right panel): the covariance of the values at two leaves,
  pooled over the coefficients (each divided by its eigenvalue), against the time the
  two leaves share from the root. Without mean reversion it grows in line with the shared
  time; mean reversion bends it down: this is what separates the processes on a tree, as
  the lag-1 correlation does in time.

The fitted moments are computed from the law on the tree (:class:`stochshape.trees.TreeLaw`)
in ``O(N K)`` per model, whatever the process, by one pass down the tree: with ``P_c`` the
product of the gains from the root to ``c`` and ``W_c = W_p + v_c / P_c^2`` (``W_root`` the
root's variance), ``Cov(x_i, x_j) = P_i P_j W_m``, ``m`` the two nodes' most recent common
ancestor. Every file is written atomically; matplotlib is imported only for the plot.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import atomic_path
from ..resources import optional_package
from ..trees import TreeFit, TreeLaw
from .estimate import by_level
from .report import _num, level_table

__all__ = ["TREE_FILES", "PAIR_LEAVES", "tree_diagnostics", "tree_comparison", "markdown_tree_report",
           "write_tree_report"]

#: The files :func:`write_tree_report` writes, by role.
TREE_FILES: dict[str, str] = {"json": "fit.json", "markdown": "fit.md", "plot": "fit_tree.png"}
#: Leaves whose pairs the shared-time diagnostic takes, at most (evenly spaced in leaf order beyond).
PAIR_LEAVES = 40
#: How the likelihood is computed, as ``method`` of the report.
METHOD = "exact tree likelihood (Felsenstein's pruning)"


def _moments(law: TreeLaw) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``P (N, K)`` gain products from the root, ``W (N, K)`` (module docstring) and means ``(N, K, 3)``."""
    tree = law.tree
    N, K = law.gain.shape
    P, W = np.ones((N, K)), np.empty((N, K))
    mean = np.empty((N, K, 3))
    W[0], mean[0] = law.root_variance, law.root_mean
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        for c in range(1, N):  # preorder: the parent first
            p = int(tree.parent[c])
            P[c] = P[p] * law.gain[c]
            W[c] = W[p] + law.variance[c] / (P[c] * P[c])
            mean[c] = law.offset[c] + law.gain[c][:, None] * mean[p]
    return P, W, mean


def _pair_leaves(tree: Any) -> np.ndarray:
    """The leaves (node indices) whose pairs the shared-time diagnostic takes."""
    leaves = np.asarray(tree.leaves)
    if len(leaves) <= PAIR_LEAVES:
        return leaves
    picked: np.ndarray = leaves[np.unique(np.linspace(0, len(leaves) - 1, PAIR_LEAVES).round().astype(int))]
    return picked


def _ancestors(tree: Any, i: int) -> set[int]:
    out = {i}
    while tree.parent[i] >= 0:
        i = int(tree.parent[i])
        out.add(i)
    return out


def tree_diagnostics(
    law: TreeLaw,
    leaves: Any,
    eigenvalues: Any,
    *,
    root: str,
    levels: Sequence[int] | np.ndarray,
    frequencies: Sequence[float] | np.ndarray | None = None,
) -> dict[str, Any]:
    """What the leaves show against what a law on the tree implies (see the module docstring).

    Parameters
    ----------
    law : the fitted law (:func:`stochshape.trees.tree_law` of the fitted process and rate).
    leaves : ``(L, K, 3)`` coefficients at the leaves, in the tree's leaf order.
    eigenvalues : ``(K,)`` the covariance's eigenvalues (not times a fitted rate): the pooled
        covariances divide each coefficient by its eigenvalue, the same for every model.
    root : ``"law"`` (deviations from the root's mean) or ``"flat"`` (from the leaves' mean).
    levels, frequencies : ``(K,)`` the basis level and frequency of each coefficient
        (default frequency ``level + 1``).

    Returns
    -------
    dict
        ``level``, ``frequency``, ``count``, ``empirical``, ``fitted``: per level, the mean
        squared deviation of a leaf value (one coefficient, one coordinate); ``pairs``:
        ``shared`` (the shared time of two leaves; a leaf's depth for the leaf with itself),
        ``empirical`` and ``fitted`` (the covariance of two leaves' deviations, pooled over
        the coefficients with a positive eigenvalue, each divided by its eigenvalue) and
        ``leaves`` (the pairs' leaves, at most :data:`PAIR_LEAVES`).
    """
    tree = law.tree
    y = np.asarray(leaves, dtype=np.float64)
    lam = np.asarray(eigenvalues, dtype=np.float64)
    lv = np.asarray(levels)
    freq = lv.astype(np.float64) + 1.0 if frequencies is None else np.asarray(frequencies, dtype=np.float64)
    P, W, mean = _moments(law)
    idx = np.asarray(tree.leaves)
    L = len(idx)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        step = np.empty(P.shape)  # what each node adds to W
        step[0] = law.root_variance
        step[1:] = law.variance[1:] / (P[1:] * P[1:])
        below = np.zeros(P.shape)  # the sum of P over the leaves below each node
        below[idx] = P[idx]
        for c in range(len(tree.names) - 1, 0, -1):  # preorder reversed: children first
            below[int(tree.parent[c])] += below[c]
        U = np.empty(P.shape)  # (S 1)_i = P_i U_i: U sums step * below along the path from the root
        U[0] = step[0] * below[0]
        for c in range(1, len(tree.names)):
            U[c] = U[int(tree.parent[c])] + step[c] * below[c]
    Pl, ml = P[idx], mean[idx]  # (L, K), (L, K, 3)
    var = Pl * Pl * W[idx]  # the leaves' variances
    if root == "law":
        r = y - law.root_mean[None]  # deviations from the root's shape
        mu = ml - law.root_mean[None]
        centre = None
    else:  # about the leaves' mean: the fitted covariance is H S H, with H the centring
        r = y - y.mean(axis=0)
        mu = ml - ml.mean(axis=0)
        row_sums = Pl * U[idx] / L  # (S 1)_i / L
        total = np.sum(step * below * below, axis=0) / (L * L)  # 1'S1 / L^2
        centre = (row_sums, total)
    emp = np.mean(r * r, axis=(0, 2))
    if centre is None:
        fit = np.mean(var, axis=0) + np.mean(mu * mu, axis=(0, 2))
    else:
        fit = np.mean(var - 2 * centre[0], axis=0) + centre[1] + np.mean(mu * mu, axis=(0, 2))
    out: dict[str, Any] = by_level(lv, freq, emp, fit)
    active = lam > 0
    w = np.where(active, 1.0 / np.where(active, lam, 1.0), 0.0)
    n = 3.0 * max(int(active.sum()), 1)
    chosen = _pair_leaves(tree)
    row = {int(leaf): k for k, leaf in enumerate(idx)}
    anc = {int(i): _ancestors(tree, int(i)) for i in chosen}
    pairs: dict[str, Any] = {"leaves": [tree.names[int(i)] for i in chosen], "shared": [], "empirical": [],
                             "fitted": []}
    for a, i in enumerate(chosen):
        for j in chosen[a:]:
            m = max(anc[int(i)] & anc[int(j)])  # preorder: the deepest common ancestor has the largest index
            ri, rj = row[int(i)], row[int(j)]
            cov = P[i] * P[j] * W[m]
            if centre is not None:
                cov = cov - centre[0][ri] - centre[0][rj] + centre[1]
            fitted = 3 * cov + np.einsum("kc,kc->k", mu[ri], mu[rj])
            pairs["shared"].append(float(tree.depth[m]))
            pairs["empirical"].append(float(np.einsum("kc,kc,k->", r[ri], r[rj], w)) / n)
            pairs["fitted"].append(float(np.sum(fitted * w)) / n)
    out["pairs"] = pairs
    return out


def tree_comparison(fits: Mapping[str, TreeFit]) -> dict[str, Any]:
    """Models fitted on one tree, ranked as :class:`~stochshape.inference.ModelComparison` ranks them.

    Returns
    -------
    dict
        ``best_aic``, ``best_bic`` (labels) and ``table``: one row per model, in the order
        given, with ``model``, ``process``, ``k``, ``n_obs``, ``loglik``, ``aic``, ``bic``,
        ``delta_aic``, ``delta_bic``, ``aic_weight``.
    """
    labels = list(fits)
    aic = np.array([fits[m].aic for m in labels])
    bic = np.array([fits[m].bic for m in labels])
    weights = np.exp(-0.5 * (aic - aic.min()))
    weights /= weights.sum()
    table = [
        {"model": m, "process": str(fits[m].process.name), "k": len(fits[m].estimates), "n_obs": fits[m].n_obs,
         "loglik": fits[m].loglik, "aic": fits[m].aic, "bic": fits[m].bic, "delta_aic": float(aic[i] - aic.min()),
         "delta_bic": float(bic[i] - bic.min()), "aic_weight": float(weights[i])}
        for i, m in enumerate(labels)
    ]
    return {"best_aic": labels[int(np.argmin(aic))], "best_bic": labels[int(np.argmin(bic))], "table": table}


def _comparison_markdown(comparison: Mapping[str, Any]) -> str:
    lines = [
        "| model | k | log-likelihood | AIC | ΔAIC | BIC | ΔBIC | Akaike weight |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row in comparison["table"]:
        mark = (" (best AIC)" if row["model"] == comparison["best_aic"] else "") + (
            " (best BIC)" if row["model"] == comparison["best_bic"] else "")
        lines.append(
            f"| {row['model']}{mark} | {row['k']} | {row['loglik']:.2f} | {row['aic']:.2f} | {row['delta_aic']:.2f} "
            f"| {row['bic']:.2f} | {row['delta_bic']:.2f} | {row['aic_weight']:.3f} |"
        )
    lines += ["", f"n = {comparison['table'][0]['n_obs']} scalar observations in each likelihood."]
    return "\n".join(lines)


def _record(label: str, fit: TreeFit, diagnostics: Mapping[str, Any] | None) -> dict[str, Any]:
    """The JSON record of one fit, with the keys of :meth:`~stochshape.inference.FitResult.as_dict` where they apply."""
    return {
        "process": label,
        "config": fit.process.to_config(),
        "params": fit.estimates,
        "stderr": fit.standard_errors,
        "intervals_95": {k: list(v) for k, v in fit.intervals.items()},
        "loglik": fit.loglik,
        "aic": fit.aic,
        "bic": fit.bic,
        "n_obs": fit.n_obs,
        "n_params": len(fit.estimates),
        "rate": fit.rate,
        "root": fit.root,
        "converged": fit.converged,
        "method": METHOD,
        "diagnostics": dict(diagnostics) if diagnostics is not None else {},
    }


def _notes(fit: TreeFit) -> list[str]:
    notes = []
    if "rate" in fit.estimates:
        notes.append("`rate` multiplies the covariance's eigenvalues (the process has no parameter of its own).")
    if fit.root == "flat":
        notes.append("The root's shape is unknown: it is integrated out under a flat prior (restricted likelihood).")
    else:
        notes.append("The root's shape is known (a tree run's root): the likelihood is that of the leaves given it.")
    if not fit.converged:
        notes.append("The optimiser did not report convergence: start elsewhere with --set process.KEY=VALUE.")
    return notes


def markdown_tree_report(
    label: str,
    fit: TreeFit,
    *,
    comparison: Mapping[str, Any] | None = None,
    diagnostics: Mapping[str, Any] | None = None,
    title: str | None = None,
    n_leaves: int | None = None,
    left_out: Mapping[str, str] | None = None,
) -> str:
    """The Markdown summary of a fit on a tree: parameters, criteria, notes, comparison, diagnostics."""
    where = "a tree" if n_leaves is None else f"a tree of {n_leaves} leaves"
    lines = [f"# {title or 'Fit'}: process `{label}` on {where}", ""]
    lines += ["| parameter | estimate | standard error | 95% interval |", "|---|---:|---:|---:|"]
    for key, value in fit.estimates.items():
        lo, hi = fit.intervals[key]
        lines.append(f"| `{key}` | {_num(value)} | {_num(fit.standard_errors[key], 3)} | {_num(lo)} to {_num(hi)} |")
    lines += [
        "",
        f"log-likelihood {fit.loglik:.3f}; AIC {fit.aic:.3f}; BIC {fit.bic:.3f}; k = {len(fit.estimates)} estimated "
        f"scalars; n = {fit.n_obs} scalar observations; likelihood: {METHOD}, root {fit.root!r}; converged: "
        f"{'yes' if fit.converged else 'no'}.",
        "",
        "Notes:",
        "",
        *[f"- {n}" for n in _notes(fit)],
        "",
    ]
    if comparison is not None:
        lines += ["## Model comparison", "", _comparison_markdown(comparison), ""]
        lines += [f"Left out: `{m}`: {why}" for m, why in (left_out or {}).items()] + ([""] if left_out else [])
    d = diagnostics
    if d and d.get("level"):
        about = "the root's shape" if fit.root == "law" else "the leaves' mean"
        lines += level_table(d, f"Mean squared deviation of a leaf value from {about}, by level")
    return "\n".join(lines)


def write_tree_report(
    fits: Mapping[str, TreeFit],
    chosen: str,
    out_dir: str | os.PathLike,
    *,
    diagnostics: Mapping[str, Mapping[str, Any]] | None = None,
    compare: bool = False,
    title: str | None = None,
    extra: Mapping[str, Any] | None = None,
    left_out: Mapping[str, str] | None = None,
    plot: bool = True,
) -> dict[str, Path]:
    """Write ``fit.json``, ``fit.md`` and ``fit_tree.png`` for fits on a tree into ``out_dir``.

    Parameters
    ----------
    fits : ``{label: TreeFit}``: the fit to report, and with ``compare`` the others.
    chosen : the label of the fit to report.
    out_dir : the folder (created if needed).
    diagnostics : ``{label: tree_diagnostics(...)}`` of each fit (the plot and the level table).
    compare : add the comparison of every fit (:func:`tree_comparison`) to ``fit.json`` and ``fit.md``.
    title : the heading of ``fit.md``.
    extra : more keys of ``fit.json`` (the tree, the leaves).
    left_out : ``{label: reason}`` of models of the comparison that could not be fitted to these leaves.
    plot : write the plot (needs matplotlib).

    Returns
    -------
    dict
        ``{"json": path, "markdown": path, "plot": path}`` of the files written.

    ``fit.json`` holds the keys of :meth:`~stochshape.inference.FitResult.as_dict` that apply
    (``process``, ``config``, ``params``, ``stderr``, ``loglik``, ``aic``, ``bic``, ``n_obs``,
    ``n_params``, ``converged``, ``method``, ``notes``, ``diagnostics``) and ``intervals_95``,
    ``rate``, ``root``; with ``compare``, ``comparison`` (``best_aic``, ``best_bic``,
    ``table``, and ``results``: the record of every fit). ``nan`` is written as ``null``.
    """
    from .estimate import _json_ready

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {role: out / name for role, name in TREE_FILES.items()}
    diags = diagnostics or {}
    fit = fits[chosen]
    data = {**(extra or {}), **_record(chosen, fit, diags.get(chosen)), "notes": _notes(fit)}
    comparison = tree_comparison(fits) if compare else None
    if comparison is not None:
        data["comparison"] = {**comparison, "results": {m: _record(m, f, diags.get(m)) for m, f in fits.items()},
                              "left_out": dict(left_out or {})}
    with atomic_path(paths["json"]) as tmp:
        tmp.write_text(json.dumps(_json_ready(data), indent=2, allow_nan=False) + "\n")
    text = markdown_tree_report(chosen, fit, comparison=comparison, diagnostics=diags.get(chosen), title=title,
                                n_leaves=(extra or {}).get("n_leaves"), left_out=left_out)
    if plot and diags:
        text += f"\n![the leaves against the fitted models]({TREE_FILES['plot']})\n"
    with atomic_path(paths["markdown"]) as tmp:
        tmp.write_text(text)
    if plot and diags:
        shown = {m: f for m, f in fits.items() if m in diags} if compare else {chosen: fit}
        _plot(shown, diags, paths["plot"], root=fit.root)
    else:
        del paths["plot"]
    return paths


def _plot(fits: Mapping[str, TreeFit], diags: Mapping[str, Mapping[str, Any]], path: Path, *, root: str) -> None:
    optional_package("matplotlib", "plots", "the tree fit report's plot")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import LogLocator, NullFormatter, ScalarFormatter

    fig = Figure(figsize=(9.0, 4.0))
    FigureCanvasAgg(fig)
    ax, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    first = diags[next(iter(fits))]
    ax.loglog(first["frequency"], first["empirical"], "ko", label="empirical")
    pairs = first["pairs"]
    if pairs["shared"]:
        ax2.plot(pairs["shared"], pairs["empirical"], "k.", ms=4, label="empirical", zorder=3)
    for i, (label, fit) in enumerate(fits.items()):
        d = diags[label]
        ax.loglog(d["frequency"], d["fitted"], "-", color=f"C{i}", label=f"fitted: {label}")
        p = d["pairs"]
        if p["shared"]:
            order = np.argsort(p["shared"], kind="stable")
            ax2.plot(np.asarray(p["shared"])[order], np.asarray(p["fitted"])[order], "x", color=f"C{i}", ms=4,
                     label=f"fitted: {label}" + (f" (AIC {fit.aic:.1f})" if len(fits) > 1 else ""))
    about = "root's shape" if root == "law" else "leaves' mean"
    ax.set_xlabel("frequency (degree + 1, or 2^level)")
    ax.set_ylabel(f"mean squared deviation from the {about}")
    ax.set_title("leaf values by level", fontsize=9)
    ax.xaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax2.set_xlabel("time shared from the root (a leaf with itself: its depth)")
    ax2.set_ylabel("covariance of two leaves / eigenvalue")
    ax2.set_title("covariance by shared time: what separates the processes", fontsize=9)
    ax2.grid(True, alpha=0.3)
    ax2.legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
