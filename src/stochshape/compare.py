"""Reconstruction error of every basis at equal coefficient budgets.

For each input — an analytic function on the sphere, or a mesh mapped by each
parameterisation that accepts it — and each registered basis that can be built at a
given size (:meth:`~stochshape.Basis.with_size`), the input is encoded once with enough
elements for the largest budget and rebuilt from ``K`` coefficients in two ways:

* ``linear``: the first ``K`` elements, in the basis' order (coarse levels first);
* ``best``: the ``K`` largest coefficients, by energy summed over the columns.

Errors:

* ``rel_l2``: the relative ``L^2(S^2)`` error ``||s - s_K|| / ||s||``. For a function,
  on a Gauss–Legendre reference grid of degree ``reference_degree`` (the same grid for
  every basis; coefficients are the grid's quadrature of ``<f, e_k>``). For a mesh, the
  shape function is known at the mapped vertices only: the norm is the discrete one with
  the vertices' spherical areas as weights (:func:`~stochshape.encoding.vertex_weights`),
  of the shape centred at its weighted mean, so translations do not count.
* ``rms`` and ``chamfer`` (meshes only): the RMS vertex distance and the symmetric
  surface distance of :func:`~stochshape.metrics.reconstruction_error`, relative to the
  mesh's bounding-box diagonal.
* ``encode_s`` and ``decode_s``: seconds spent encoding (once per input, map and basis)
  and rebuilding at that budget.

For a mesh the basis is not orthonormal at the scattered vertices, so each budget's
elements (the first ``K``, or the ``K`` of largest energy in the fit with every element)
are fitted on their own by the same weighted least squares, rather than truncated from
the full fit (which, where a map leaves parts of the sphere without vertices, can be far
worse than either).

A mesh with ``V`` vertices determines at most about ``V`` coefficients, so for a mesh each
basis is used at the budgets whose basis has at most ``V / 2`` elements, and the
encoding carries the tiny ridge of every mesh encoding (:data:`~stochshape.leastsquares.RIDGE`): a map that squeezes thin parts of a
mesh leaves regions of the sphere without vertices, where no coefficient is determined. Plugins installed later take part without any
change here, as long as their basis implements ``with_size``.
"""

from __future__ import annotations

import csv
import functools
import io
import math
import os
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from .atomic import atomic_path
from .basis import Basis
from .encoding import vertex_weights
from .errors import FoldedMapError, InvalidParameterError, MeshError, NumericalError
from .geometry import gauss_legendre_grid
from .leastsquares import RIDGE, normal_equations, solve_normal_equations
from .metrics import reconstruction_error
from .registry import Registry
from .validation import int_parameter

__all__ = [
    "BUDGETS",
    "MODES",
    "ComparisonRow",
    "sphere_functions",
    "comparison_bases",
    "compare_reconstruction",
    "write_results",
]

#: The default coefficient budgets.
BUDGETS: tuple[int, ...] = (16, 64, 256, 1024, 4096)
#: How ``K`` coefficients are chosen.
MODES: tuple[str, ...] = ("linear", "best")
#: Reference grid points evaluated at a time (bounds the memory of the basis values).
REFERENCE_BLOCK = 2**24

SphereFunction = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class ComparisonRow:
    """One line of the comparison: an input, a map, a basis, a budget and a mode."""

    input: str
    kind: str  # "function" or "mesh"
    parameterisation: str  # "-" for functions
    basis: str
    basis_size: int
    K: int
    mode: str
    rel_l2: float
    rms: float
    chamfer: float
    encode_s: float
    decode_s: float


def sphere_functions() -> dict[str, SphereFunction]:
    """Analytic test functions on the sphere, of decreasing smoothness.

    * ``smooth``: three Gaussian bumps, ``sum_j exp(-|omega - a_j|^2 / 0.3)`` (analytic);
    * ``kink``: a cone, ``|omega . a|`` (continuous, with a kink along a great circle);
    * ``edge``: the indicator of a spherical cap of angular radius 0.6 (a sharp edge).
    """
    a = np.array([[0.0, 0.0, 1.0], [0.8, 0.6, 0.0], [-0.36, 0.48, -0.8]])
    axis = np.array([0.48, -0.6, 0.64])

    def smooth(p):
        return np.exp(-((p[:, None, :] - a[None]) ** 2).sum(axis=2) / 0.3).sum(axis=1)

    def kink(p):
        return np.abs(p @ axis)

    def edge(p):
        return (p @ axis > math.cos(0.6)).astype(np.float64)

    return {"smooth": smooth, "kink": kink, "edge": edge}


def comparison_bases(registry: Registry, size: int) -> dict[str, Basis]:
    """Every registered basis that can be built with at least ``size`` elements, by name."""
    out = {}
    for name in registry.names("basis"):
        try:
            out[name] = registry.get("basis", name).with_size(size)
        except (NotImplementedError, InvalidParameterError):  # no size parameter, or too large
            continue
    return out


def _mesh_bases(registry: Registry, budgets: Sequence[int], limit: int) -> list[tuple[str, Basis, list[int]]]:
    """``(name, basis, budgets)`` per basis for a mesh: the budgets whose basis has at most ``limit`` elements."""
    out = []
    for name in registry.names("basis"):
        cls = registry.get("basis", name)
        sizes = {}
        for k in budgets:
            try:
                sizes[k] = cls.with_size(k).size
            except (NotImplementedError, InvalidParameterError):
                break
        usable = [k for k in sizes if sizes[k] <= limit]
        if usable:
            out.append((name, cls.with_size(usable[-1]), usable))
    return out


def _masks(coef: np.ndarray, budgets: Sequence[int], per_column: bool) -> list[tuple[int, str, np.ndarray]]:
    """``(K, mode, keep)`` for each budget and mode; ``keep`` is a boolean ``(K_total, m)`` mask.

    ``best`` keeps the largest coefficients of each column (``per_column``) or by energy
    summed over the columns (the three coordinates of a shape).
    """
    n, m = coef.shape
    energy = coef**2 if per_column else np.repeat((coef**2).sum(axis=1, keepdims=True), m, axis=1)
    order = np.argsort(-energy, axis=0, kind="stable")  # (n, m)
    out = []
    for K in budgets:
        linear = np.zeros((n, m), dtype=bool)
        linear[:K] = True
        best = np.zeros((n, m), dtype=bool)
        np.put_along_axis(best, order[:K], True, axis=0)
        out += [(K, "linear", linear), (K, "best", best)]
    return out


def _reference_residuals(basis: Basis, coefficients: np.ndarray, pts, w, values) -> np.ndarray:
    """``sum_q w_q (f - s)^2`` on the reference grid for each column of ``coefficients (K, S m)``."""
    m = values.shape[1]
    step = max(256, REFERENCE_BLOCK // max(basis.size, coefficients.shape[1]))
    out = np.zeros(coefficients.shape[1])
    for a in range(0, len(pts), step):
        b = slice(a, a + step)
        r = np.tile(values[b], coefficients.shape[1] // m) - basis.synthesise(coefficients, pts[b])
        out += w[b] @ r**2
    return out


def _compare_functions(
    functions: Mapping[str, SphereFunction], basis: Basis, budgets: Sequence[int], degree: int
) -> list[ComparisonRow]:
    """Rows for analytic functions in one basis.

    The coefficients estimate the ``L^2`` projection in two ways: the basis' own analysis
    of the function sampled on its quadrature grid (exact for functions in the span, the
    right choice for bases of piecewise-constant functions), and the reference grid's
    quadrature of ``<f, e_k>`` (accurate for smooth bases, whose own grid aliases what
    lies beyond their band). For each function the estimate that reconstructs it better
    on the reference grid, with every coefficient kept, is used.
    """
    pts, w = gauss_legendre_grid(degree)
    values = np.stack([f(pts) for f in functions.values()], axis=1)  # (Q, m)
    m = values.shape[1]
    start = time.perf_counter()
    own_pts, _ = basis.quadrature()
    own = basis.analyse(np.stack([f(own_pts) for f in functions.values()], axis=1))
    step = max(256, REFERENCE_BLOCK // basis.size)
    ref = np.zeros((basis.size, m))
    for a in range(0, len(pts), step):
        ref += basis.evaluate(pts[a : a + step]).T @ (w[a : a + step, None] * values[a : a + step])
    full = _reference_residuals(basis, np.concatenate([own, ref], axis=1), pts, w, values).reshape(2, m)
    coef = np.where(full[0] <= full[1], own, ref)
    encode_s = time.perf_counter() - start
    masks = _masks(coef, budgets, per_column=True)
    start = time.perf_counter()
    kept = np.concatenate([np.where(keep, coef, 0.0) for _, _, keep in masks], axis=1)  # (K_total, S m)
    residual = _reference_residuals(basis, kept, pts, w, values)
    decode_s = (time.perf_counter() - start) / len(masks)
    rel = np.sqrt(residual.reshape(len(masks), m) / (w @ values**2))
    return [
        ComparisonRow(name, "function", "-", basis.name, basis.size, K, mode, float(rel[i, j]),
                      math.nan, math.nan, encode_s, decode_s)
        for i, (K, mode, _) in enumerate(masks)
        for j, name in enumerate(functions)
    ]


def _compare_mesh(
    name: str,
    vertices: np.ndarray,
    faces: np.ndarray,
    mapping: Callable[[], tuple[str, np.ndarray]],
    basis: Basis,
    budgets: Sequence[int],
) -> list[ComparisonRow]:
    """Rows for a mesh in one basis and map; each budget's elements refitted (module docstring)."""
    start = time.perf_counter()
    param_name, points = mapping()
    E = np.asarray(basis.evaluate(points))
    w = vertex_weights(points, faces)
    gram, rhs = normal_equations(E, w, vertices)
    gram[np.diag_indices_from(gram)] += RIDGE
    what = f"{len(vertices)} mapped vertices do not determine the {{}} coefficients of {basis.describe()}"
    coef = solve_normal_equations(gram, rhs, what=what.format(basis.size))
    encode_s = time.perf_counter() - start
    centred = vertices - (w @ vertices) / w.sum()
    norm = float(w @ (centred**2).sum(axis=1))
    rows = []
    for K, mode, keep in _masks(coef, budgets, per_column=False):
        start = time.perf_counter()
        idx = np.flatnonzero(keep[:, 0])
        rebuilt = E[:, idx] @ solve_normal_equations(gram[np.ix_(idx, idx)], rhs[idx], what=what.format(idx.size))
        decode_s = time.perf_counter() - start
        err = reconstruction_error(vertices, faces, rebuilt)
        rel = math.sqrt(float(w @ ((vertices - rebuilt) ** 2).sum(axis=1)) / norm)
        rows.append(
            ComparisonRow(name, "mesh", param_name, basis.name, basis.size, K, mode,
                          rel, err.rms, err.chamfer, encode_s, decode_s)
        )
    return rows


def compare_reconstruction(
    meshes: Mapping[str, tuple[np.ndarray, np.ndarray]] | None = None,
    functions: Mapping[str, SphereFunction] | None = None,
    *,
    budgets: Sequence[int] = BUDGETS,
    registry: Registry | None = None,
    reference_degree: int = 191,
    allow_folds: bool = False,
    progress: bool = False,
) -> list[ComparisonRow]:
    """Compare every registered basis (and parameterisation, for meshes) at each budget.

    Parameters
    ----------
    meshes : ``{name: (vertices, faces)}``; none by default.
    functions : ``{name: f}`` with ``f((n, 3) unit vectors) -> (n,)``; by default
        :func:`sphere_functions`. Give ``{}`` for none.
    budgets : increasing coefficient counts ``K``.
    registry : where the bases and parameterisations come from (the installed plugins
        by default).
    reference_degree : degree of the Gauss–Legendre reference grid for functions.
    allow_folds : also encode meshes through maps that fold triangles (by default such a
        mesh and map are left out, with the fold count in the progress output).
    progress : show a progress bar (tqdm) on standard error.

    Returns
    -------
    One :class:`ComparisonRow` per input x parameterisation x basis x K x mode. A
    parameterisation that rejects a mesh (a :class:`~stochshape.errors.MeshError`, such as
    a conformal map of a genus-1 mesh), or whose map folds (a
    :class:`~stochshape.errors.FoldedMapError`, unless ``allow_folds``), is left out for
    that mesh.
    """
    budgets = sorted({int(k) for k in budgets})
    if not budgets or budgets[0] < 1:
        raise InvalidParameterError(f"budgets must be positive integers, got {budgets!r}")
    int_parameter(reference_degree, "reference_degree", low=1, high=2000)
    reg = registry if registry is not None else Registry()
    funcs = sphere_functions() if functions is None else dict(functions)
    meshes = dict(meshes or {})
    tasks: list[tuple[str, Callable[[], list[ComparisonRow]]]] = []
    params = [reg.create("parameterisation", n) for n in reg.names("parameterisation")]
    if funcs:
        for bname, basis in comparison_bases(reg, budgets[-1]).items():
            tasks.append((f"functions / {bname}", lambda b=basis: _compare_functions(funcs, b, budgets, reference_degree)))
    for mname, (v, f) in meshes.items():
        for p in params:
            mapping = functools.cache(lambda p=p, v=v, f=f: _map_points(p, v, f, allow_folds))  # once per mesh and map
            for bname, basis, mesh_budgets in _mesh_bases(reg, budgets, len(v) // 2):
                tasks.append(
                    (f"{mname} / {p.name} / {bname}",
                     lambda v=v, f=f, m=mapping, b=basis, n=mname, kb=mesh_budgets: _compare_mesh(n, v, f, m, b, kb))
                )
    rows: list[ComparisonRow] = []
    bar = _progress(len(tasks)) if progress else None
    for label, task in tasks:
        if bar is not None:
            bar.set_description(label)
        try:
            rows.extend(task())
        except (MeshError, NumericalError) as exc:
            if bar is not None:
                bar.write(f"skipped {label}: {exc}")
        if bar is not None:
            bar.update()
    if bar is not None:
        bar.close()
    return rows


def _map_points(param, vertices: np.ndarray, faces: np.ndarray, allow_folds: bool) -> tuple[str, np.ndarray]:
    """``(name, points)`` of a mesh's map; a map that folds raises unless ``allow_folds``."""
    smap = param.fit(vertices, faces)
    if smap.folding is not None and not allow_folds:
        raise FoldedMapError(
            f"{smap.folding.replace('the map', f'the {param.name!r} map', 1)}, so the shape cannot be encoded "
            "through it (include it with --allow-folds)"
        )
    return param.name, smap.points


def _progress(total: int):
    from tqdm import tqdm

    return tqdm(total=total, unit="task")


def write_results(rows: Sequence[ComparisonRow], out: str | os.PathLike) -> dict[str, Path]:
    """Write ``results.csv``, ``summary.md`` and ``errors.png`` into the folder ``out``.

    Returns the paths written, by kind. Each file is written atomically.
    """
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    paths = {"csv": folder / "results.csv", "table": folder / "summary.md", "plot": folder / "errors.png"}
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=[f.name for f in fields(ComparisonRow)], lineterminator="\n")
    writer.writeheader()
    writer.writerows(asdict(r) for r in rows)
    with atomic_path(paths["csv"]) as tmp:
        tmp.write_text(buf.getvalue())
    with atomic_path(paths["table"]) as tmp:
        tmp.write_text(markdown_table(rows))
    _plot(rows, paths["plot"])
    return paths


def _series(rows: Iterable[ComparisonRow]) -> dict[tuple[str, str], dict[tuple[str, str], list[tuple[int, float]]]]:
    """{(input, parameterisation): {(basis, mode): [(K, rel_l2), ...]}}."""
    out: dict = {}
    for r in rows:
        out.setdefault((r.input, r.parameterisation), {}).setdefault((r.basis, r.mode), []).append((r.K, r.rel_l2))
    return out


def markdown_table(rows: Sequence[ComparisonRow]) -> str:
    """One Markdown table per input and map: relative L2 error (linear / best) by basis and K."""
    budgets = sorted({r.K for r in rows})
    lines = ["# Reconstruction error at equal coefficient budgets", ""]
    lines.append("Relative L2 error on the sphere, `linear / best` K coefficients; for meshes also the RMS")
    lines.append("vertex distance relative to the bounding-box diagonal (best K).")
    index = {(r.input, r.parameterisation, r.basis, r.K, r.mode): r for r in rows}
    for (inp, param), series in _series(rows).items():
        lines += ["", f"## {inp}" + ("" if param == "-" else f" ({param})"), ""]
        lines.append("| basis | " + " | ".join(f"K = {k}" for k in budgets) + " |")
        lines.append("|---|" + "---|" * len(budgets))
        for basis in sorted({b for b, _ in series}):
            cells = []
            for k in budgets:
                lin, best = index.get((inp, param, basis, k, "linear")), index.get((inp, param, basis, k, "best"))
                if lin is None or best is None:
                    cells.append("")
                    continue
                cell = f"{lin.rel_l2:.3g} / {best.rel_l2:.3g}"
                if not math.isnan(best.rms):
                    cell += f" (rms {best.rms:.2g})"
                cells.append(cell)
            lines.append(f"| {basis} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _plot(rows: Sequence[ComparisonRow], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series = _series(rows)
    n = max(len(series), 1)
    cols = min(3, n)
    nrows = math.ceil(n / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(4.2 * cols, 3.4 * nrows), squeeze=False)
    for ax, ((inp, param), lines) in zip(axes.ravel(), series.items()):
        for (basis, mode), pts in sorted(lines.items()):
            k, e = zip(*sorted(pts))
            ax.loglog(k, np.maximum(e, 1e-16), marker="o", ms=3, ls="-" if mode == "linear" else "--",
                      label=f"{basis} ({mode})")
        ax.set_title(inp + ("" if param == "-" else f" ({param})"), fontsize=9)
        ax.set_xlabel("K")
        ax.set_ylabel("relative L2 error")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=6)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
